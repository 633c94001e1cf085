"""A small textured street for the consistency and check tests, ray-cast analytically.

The scene is the inside of a convex box in the world frame of the first camera (OpenCV axes,
+y down): the road ``y = 1.5``, two facades ``x = -4`` and ``x = +5`` and a far wall
``z = 45``; surface points more than 7 m above the camera are sky (depth 0 = invalid, a flat
colour).
Being convex, no surface hides another. Every surface point carries a solid texture (a sum of
plane waves in 3D, so a point has the same colour in every view) and a smooth 6-dim feature
(slower waves plus which surface it is), standing in for a dense vision-language model.

``street(n)`` gives n frames of a camera driving forward 0.6 m a frame with a slow left turn:
poses (T_world_cam), z-depth, 8-bit RGB, and feature maps at a quarter of the resolution
(rendered at that grid's own pixel centres, docs/design.md section 1).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vlrc_eval.geometry.lifting import FeatureMap, ViewGeometry
from vlrc_eval.geometry.pinhole import GridMap

H, W = 48, 96
K = np.array([[56.0, 0.0, 47.5], [0.0, 56.0, 23.5], [0.0, 0.0, 1.0]])
FEAT_HW = (12, 24)
# planes n . X = o, the inside is n . X <= o
PLANES = [((0.0, 1.0, 0.0), 1.5), ((-1.0, 0.0, 0.0), 4.0), ((1.0, 0.0, 0.0), 5.0),
          ((0.0, 0.0, 1.0), 45.0)]
SKY = np.array([0.55, 0.7, 0.9])
SKY_Y = -7.0  # surface points higher than 7 m above the camera are sky

_rng = np.random.default_rng(0)
_TEX_K = _rng.standard_normal((3, 6, 3))
_TEX_K /= np.linalg.norm(_TEX_K, axis=2, keepdims=True)
_TEX_K *= np.geomspace(1.5, 9.0, 6)[None, :, None]  # wavelengths 0.7 .. 4 m
_TEX_P = _rng.uniform(0, 2 * np.pi, (3, 6))
_FEAT_K = _rng.standard_normal((4, 3))
_FEAT_K /= np.linalg.norm(_FEAT_K, axis=1, keepdims=True)
_FEAT_K *= np.array([0.6, 0.9, 1.3, 2.0])[:, None]
_FEAT_P = _rng.uniform(0, 2 * np.pi, 4)


def pose(x: float = 0.0, y: float = 0.0, z: float = 0.0, yaw_deg: float = 0.0) -> np.ndarray:
    """(4, 4) T_world_cam: camera at (x, y, z) turned by yaw about the (down) y axis
    (positive yaw turns the optical axis towards -x, i.e. to the left)."""
    a = np.deg2rad(-yaw_deg)
    T = np.eye(4)
    T[:3, :3] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
    T[:3, 3] = [x, y, z]
    return T


def street_poses(n: int, step: float = 0.6, yaw_step_deg: float = 1.5) -> np.ndarray:
    """(n, 4, 4) camera-to-world poses driving along +z, turning slowly left."""
    poses, x, z, yaw = [], 0.0, 0.0, 0.0
    for _ in range(n):
        poses.append(pose(x, 0.0, z, yaw))
        a = np.deg2rad(-yaw)
        x, z = x + step * np.sin(a), z + step * np.cos(a)
        yaw += yaw_step_deg
    return np.stack(poses)


def render(T_world_cam: np.ndarray, K_grid: np.ndarray, hw: tuple[int, int]):
    """z-depth (h, w) float64 (0 = sky), world points (h, w, 3) float64 (NaN = sky) and the
    plane index (h, w) int (-1 = sky) seen by each pixel centre of a (h, w) grid."""
    h, w = hw
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    rays_cam = np.stack([(u - K_grid[0, 2]) / K_grid[0, 0], (v - K_grid[1, 2]) / K_grid[1, 1],
                         np.ones_like(u)], axis=-1)
    R, c = T_world_cam[:3, :3], T_world_cam[:3, 3]
    rays = rays_cam @ R.T
    best = np.full((h, w), np.inf)
    which = np.full((h, w), -1)
    for i, (n, o) in enumerate(PLANES):
        n = np.asarray(n)
        denom = rays @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (o - c @ n) / denom
        hit = (denom > 1e-9) & (t > 0) & (t < best)
        best = np.where(hit, t, best)
        which = np.where(hit, i, which)
    sky = (which < 0) | (c[1] + rays[..., 1] * best < SKY_Y)
    which = np.where(sky, -1, which)
    depth = np.where(sky, 0.0, best)  # rays_cam has z = 1, so t is the z-depth
    points = c + rays * np.where(sky, np.nan, best)[..., None]
    return depth, points, which


def texture(points: np.ndarray, which: np.ndarray) -> np.ndarray:
    """(..., 3) float64 RGB in [0.1, 0.9] of world points; sky pixels get the sky colour."""
    p = np.nan_to_num(points)
    arg = np.einsum("...k,cjk->...cj", p, _TEX_K) + _TEX_P + 0.7 * which[..., None, None]
    rgb = 0.5 + 0.4 * np.sin(arg).mean(axis=-1) * 1.6
    rgb = np.clip(rgb, 0.1, 0.9)
    return np.where((which < 0)[..., None], SKY, rgb)


def features(points: np.ndarray, which: np.ndarray) -> np.ndarray:
    """(..., 6) float32: 4 slow waves plus a 2-dim code of the surface; sky is (0, .., 0, 1)."""
    p = np.nan_to_num(points)
    waves = np.sin(p @ _FEAT_K.T + _FEAT_P)
    code = np.stack([np.cos(which * 1.1), np.sin(which * 1.1)], axis=-1) * 1.5
    f = np.concatenate([waves, code], axis=-1)
    sky = np.zeros(6)
    sky[-1] = 1.0
    return np.where((which < 0)[..., None], sky, f).astype(np.float32)


@dataclass
class Street:
    poses: np.ndarray      # (N, 4, 4) float64 T_world_cam
    depths: list           # (H, W) float32 z-depth, 0 = sky
    images: list           # (H, W, 3) uint8 RGB
    feature_maps: list     # (h, w, 6) float32 at FEAT_HW

    def views(self, poses=None, depths=None, K_pred=None) -> list[ViewGeometry]:
        poses = self.poses if poses is None else poses
        depths = self.depths if depths is None else depths
        Kp = K if K_pred is None else K_pred
        return [ViewGeometry(T_world_cam=T, K=Kp, depth=d, image_hw=(H, W))
                for T, d in zip(poses, depths)]

    def feats(self) -> list[FeatureMap]:
        return [FeatureMap.from_dense(f, (H, W)) for f in self.feature_maps]

    def rgb01(self, i: int) -> np.ndarray:
        return self.images[i].astype(np.float64) / 255.0


def street(n: int = 6, step: float = 0.6, yaw_step_deg: float = 1.5) -> Street:
    poses = street_poses(n, step, yaw_step_deg)
    K_feat = GridMap.between((H, W), FEAT_HW).scale_K(K)
    depths, images, fmaps = [], [], []
    for T in poses:
        depth, points, which = render(T, K, (H, W))
        depths.append(depth.astype(np.float32))
        images.append(np.rint(texture(points, which) * 255).astype(np.uint8))
        _, fpoints, fwhich = render(T, K_feat, FEAT_HW)
        fmaps.append(features(fpoints, fwhich))
    return Street(poses=poses, depths=depths, images=images, feature_maps=fmaps)


def conv_feature_model(path, dim: int = 8, seed: int = 0):
    """A tiny dense embeddings ONNX model: 3x3 conv (3 -> dim) + tanh + 4x4 average pool, so
    its (1, dim, H/4, W/4) features are a local function of the image. Writes NAME.json too."""
    import json

    import onnx
    from onnx import TensorProto, helper, numpy_helper

    rng = np.random.default_rng(seed)
    w = rng.standard_normal((dim, 3, 3, 3)).astype(np.float32)
    b = rng.standard_normal(dim).astype(np.float32) * 0.1
    graph = helper.make_graph(
        [helper.make_node("Conv", ["image", "w", "b"], ["c"], pads=[1, 1, 1, 1]),
         helper.make_node("Tanh", ["c"], ["t"]),
         helper.make_node("AveragePool", ["t"], ["features"], kernel_shape=[4, 4],
                          strides=[4, 4])],
        "conv_features",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, "H", "W"])],
        [helper.make_tensor_value_info("features", TensorProto.FLOAT, [1, dim, "h", "w"])],
        initializer=[numpy_helper.from_array(w, "w"), numpy_helper.from_array(b, "b")])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    from pathlib import Path

    path = Path(path)
    path.write_bytes(model.SerializeToString())
    path.with_suffix(".json").write_text(json.dumps(
        {"output": "embeddings", "mean": [0.5, 0.5, 0.5], "std": [0.25, 0.25, 0.25],
         "input_size": None}))
    return path


def write_kitti(root, scene: Street, seq: str = "00"):
    """ROOT/sequences/SS/image_2/%06d.png (+ times.txt) of the scene's images."""
    import cv2
    from pathlib import Path

    folder = Path(root) / "sequences" / seq / "image_2"
    folder.mkdir(parents=True, exist_ok=True)
    for i, rgb in enumerate(scene.images):
        cv2.imwrite(str(folder / f"{i:06d}.png"), rgb[:, :, ::-1])
    (folder.parent / "times.txt").write_text("".join(f"{0.1 * i:.6f}\n"
                                                     for i in range(len(scene.images))))
    return Path(root)


def write_dump(path, depths, poses, K_pred=K, frames=None):
    """A docs/design.md section 2 npz dump."""
    from pathlib import Path

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {"depth": np.stack(depths).astype(np.float32),
              "poses": np.asarray(poses, np.float64), "intrinsics": np.asarray(K_pred)}
    if frames is not None:
        arrays["frames"] = np.asarray(frames, np.int64)
    np.savez(path, **arrays)
    return path
