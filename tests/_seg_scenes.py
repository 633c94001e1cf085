"""Small 3D scenes with known labels for the kitti-seg tests (and anyone building on them).

A scene is a list of planes and boxes, each with a Cityscapes trainId. ``render`` ray-casts
z-depth and labels for a hand-placed pinhole camera (OpenCV axes, ``T_world_cam``); the
``corridor`` (ground, two walls and a far wall seen from inside) is convex, so no surface hides
another and bounds visibility is exact. ``write_kitti_scene`` lays a whole sequence out like
KITTI Odometry (image_2 PNGs coloured with the Cityscapes palette, velodyne .bin, calib.txt,
times.txt), with a prediction dump, a pseudo-label folder and a tiny ONNX "perfect" model (a 1x1
convolution whose logits pick the nearest palette colour) made with ``onnx.helper``.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from vlrc_eval.cityscapes import PALETTE

H, W = 48, 64
K = np.array([[40.0, 0.0, 31.5], [0.0, 40.0, 23.5], [0.0, 0.0, 1.0]])
T2 = np.array([0.06, 0.0, 0.0])  # camera 2 from camera 0 (P2 = K [I | T2])
# Velodyne -> camera 0: x_cam = -y_velo, y_cam = -z_velo, z_cam = x_velo, plus an offset
TR = np.array([[0.0, -1.0, 0.0, 0.02], [0.0, 0.0, -1.0, -0.08], [1.0, 0.0, 0.0, -0.27],
               [0.0, 0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Plane:
    """Points X with normal . X = offset."""
    normal: tuple
    offset: float
    label: int


@dataclass(frozen=True)
class Box:
    lo: tuple
    hi: tuple
    label: int


def corridor(half_width: float = 4.0, height: float = 1.5, far: float = 40.0) -> list:
    """Ground (road 0), left wall (building 2), right wall (vegetation 8), far wall (fence 4)."""
    return [Plane((0, 1, 0), height, 0), Plane((1, 0, 0), -half_width, 2),
            Plane((1, 0, 0), half_width, 8), Plane((0, 0, 1), far, 4)]


def pose(tx: float = 0.0, ty: float = 0.0, tz: float = 0.0, yaw_deg: float = 0.0) -> np.ndarray:
    """(4, 4) T_world_cam: a camera at (tx, ty, tz) turned by yaw about the (down) y axis."""
    a = np.deg2rad(yaw_deg)
    T = np.eye(4)
    T[:3, :3] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
    T[:3, 3] = [tx, ty, tz]
    return T


def street_poses(n: int, step: float = 0.8, seed: int = 0) -> np.ndarray:
    """(n, 4, 4) T_world_cam driving forward (+z) with a small seeded sway and yaw."""
    rng = np.random.default_rng(seed)
    return np.stack([pose(0.3 * np.sin(0.4 * i) + rng.normal(0, 0.02), 0.0, step * i,
                          3.0 * np.sin(0.3 * i)) for i in range(n)])


def render(scene: list, T_world_cam: np.ndarray, K_: np.ndarray = K,
           hw: tuple = (H, W)) -> tuple[np.ndarray, np.ndarray]:
    """Ray-cast z-depth (H, W) float32 (0 where nothing is hit) and labels (H, W) uint8 (255)."""
    h, w = hw
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    rays_cam = np.stack([(u - K_[0, 2]) / K_[0, 0], (v - K_[1, 2]) / K_[1, 1],
                         np.ones_like(u)], axis=-1).reshape(-1, 3)  # z = 1: t is z-depth
    R, o = T_world_cam[:3, :3], T_world_cam[:3, 3]
    d = rays_cam @ R.T
    best = np.full(len(d), np.inf)
    label = np.full(len(d), 255, dtype=np.uint8)
    for prim in scene:
        if isinstance(prim, Plane):
            n = np.asarray(prim.normal, float)
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (prim.offset - n @ o) / (d @ n)
            t = np.where(np.isfinite(t) & (t > 1e-6), t, np.inf)
        else:
            lo, hi = np.asarray(prim.lo, float), np.asarray(prim.hi, float)
            with np.errstate(divide="ignore", invalid="ignore"):
                t1 = (lo - o) / d
                t2 = (hi - o) / d
            tmin = np.nanmax(np.minimum(t1, t2), axis=1)
            tmax = np.nanmin(np.maximum(t1, t2), axis=1)
            t = np.where((tmax >= tmin) & (tmin > 1e-6), tmin, np.inf)
        closer = t < best
        best[closer] = t[closer]
        label[closer] = prim.label
    depth = np.where(np.isfinite(best), best, 0.0).astype(np.float32)
    return depth.reshape(h, w), label.reshape(h, w)


def palette_image(labels: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB: each pixel the palette colour of its label (black for 255)."""
    pal = np.zeros((256, 3), dtype=np.uint8)
    pal[:len(PALETTE)] = PALETTE
    return pal[labels]


def interior_pixels(labels: np.ndarray, depth: np.ndarray, margin: int = 2,
                    stride: int = 1) -> np.ndarray:
    """(N, 2) int64 (u, v) pixels whose (2 margin + 1)^2 neighbourhood has one label, valid
    depth, and that are at least ``margin`` from the border."""
    h, w = labels.shape
    ok = np.zeros_like(labels, dtype=bool)
    ok[margin:h - margin, margin:w - margin] = True
    for dy in range(-margin, margin + 1):
        for dx in range(-margin, margin + 1):
            shifted = np.roll(np.roll(labels, dy, 0), dx, 1)
            ok &= shifted == labels
    ok &= (depth > 0) & (labels != 255)
    v, u = np.nonzero(ok)
    sel = slice(None, None, stride)
    return np.stack([u[sel], v[sel]], axis=1)


def velodyne_from_pixels(uv: np.ndarray, depth: np.ndarray, K_: np.ndarray = K) -> np.ndarray:
    """(N, 4) float32 Velodyne points (x, y, z, reflectance) that project onto the camera-2
    pixels ``uv`` at the rendered depth through ``P2 @ TR``."""
    z = depth[uv[:, 1], uv[:, 0]].astype(np.float64)
    x_c2 = np.stack([(uv[:, 0] - K_[0, 2]) / K_[0, 0] * z, (uv[:, 1] - K_[1, 2]) / K_[1, 1] * z,
                     z], axis=1)
    x_c0 = x_c2 - T2
    hom = np.concatenate([x_c0, np.ones((len(z), 1))], axis=1) @ np.linalg.inv(TR).T
    out = np.zeros((len(z), 4), dtype=np.float32)
    out[:, :3] = hom[:, :3]
    out[:, 3] = 0.5
    return out


def calib_text(with_p2: bool = True, with_tr: bool = True, K_: np.ndarray = K) -> str:
    P0 = np.concatenate([K_, np.zeros((3, 1))], axis=1)
    P2 = np.concatenate([K_, (K_ @ T2)[:, None]], axis=1)
    lines = [f"P0: {' '.join(f'{x:.12e}' for x in P0.ravel())}",
             f"P1: {' '.join(f'{x:.12e}' for x in P0.ravel())}"]
    if with_p2:
        lines.append(f"P2: {' '.join(f'{x:.12e}' for x in P2.ravel())}")
    lines.append(f"P3: {' '.join(f'{x:.12e}' for x in P0.ravel())}")
    if with_tr:
        lines.append(f"Tr: {' '.join(f'{x:.12e}' for x in TR[:3].ravel())}")
    return "\n".join(lines) + "\n"


def perfect_logits(labels: np.ndarray, num_classes: int = 19, scale: float = 10.0) -> np.ndarray:
    """(H, W, C) float32 one-hot logits (scale at the label, 0 elsewhere; 255 -> all 0)."""
    out = np.zeros(labels.shape + (num_classes,), dtype=np.float32)
    v, u = np.nonzero(labels != 255)
    out[v, u, labels[v, u]] = scale
    return out


def make_conv_model(path: Path, out_channels: int = 19, weights: np.ndarray | None = None,
                    bias: np.ndarray | None = None, pool: int = 1, flatten: bool = False,
                    sidecar: dict | None = None, fixed_hw: tuple | None = None) -> Path:
    """Write a tiny ONNX model: [AveragePool(pool)] -> 1x1 Conv (out_channels) [-> Flatten].

    Default weights make the palette classifier: logits_k = 20 (2 x . q_k - |q_k|^2) with
    q_k the palette colour / 255, so argmax = the nearest palette colour (x = rgb / 255 when the
    sidecar's mean is 0 and std 1).
    """
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    if weights is None:
        q = np.asarray(PALETTE, dtype=np.float64)[:out_channels] / 255.0
        weights = 20.0 * 2.0 * q
        bias = -20.0 * (q ** 2).sum(axis=1)
    weights = np.asarray(weights, np.float32).reshape(out_channels, 3, 1, 1)
    bias = np.zeros(out_channels, np.float32) if bias is None else np.asarray(bias, np.float32)
    hw = list(fixed_hw) if fixed_hw else ["H", "W"]
    nodes, src = [], "image"
    if pool > 1:
        nodes.append(helper.make_node("AveragePool", [src], ["pooled"], kernel_shape=[pool, pool],
                                      strides=[pool, pool]))
        src = "pooled"
    nodes.append(helper.make_node("Conv", [src, "w", "b"], ["conv" if flatten else "out"]))
    if flatten:
        nodes.append(helper.make_node("Flatten", ["conv"], ["out"], axis=1))
    out_shape = [1, None] if flatten else [1, out_channels, None, None]
    graph = helper.make_graph(
        nodes, "tiny", [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3] + hw)],
        [helper.make_tensor_value_info("out", TensorProto.FLOAT, out_shape)],
        initializer=[numpy_helper.from_array(weights, "w"), numpy_helper.from_array(bias, "b")])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(model, str(path))
    if sidecar is not None:
        path.with_suffix(".json").write_text(json.dumps(sidecar))
    return path


PERFECT_SIDECAR = {"output": "logits", "mean": [0.0, 0.0, 0.0], "std": [1.0, 1.0, 1.0],
                   "input_size": None}


def write_png(path: Path, array: np.ndarray) -> None:
    import cv2

    path.parent.mkdir(parents=True, exist_ok=True)
    if array.ndim == 3:
        array = array[:, :, ::-1]
    assert cv2.imwrite(str(path), np.ascontiguousarray(array))


def write_kitti_scene(root: Path, seq: str = "00", n_frames: int = 6, scene: list | None = None,
                      poses: np.ndarray | None = None, margin: int = 2, stride: int = 1,
                      dump_depth_scale: float = 1.0, dump_translation_scale: float = 1.0,
                      invert_poses: bool = False, model: bool = True) -> SimpleNamespace:
    """Write a KITTI-layout sequence, a perfect prediction dump, labels and a model.

    Returns paths: kitti (ROOT), pred (PRED folder with ``<seq>.npz``), labels (LABELS), model
    (the ONNX palette classifier) and the rendered arrays (depth, labels, poses, uv per frame).
    """
    root = Path(root)
    scene = corridor() if scene is None else scene
    poses = street_poses(n_frames) if poses is None else poses
    seq_dir = root / "kitti" / "sequences" / seq
    depths, labels_all, uvs = [], [], []
    for i, T in enumerate(poses):
        depth, labels = render(scene, T)
        depths.append(depth)
        labels_all.append(labels)
        write_png(seq_dir / "image_2" / f"{i:06d}.png", palette_image(labels))
        write_png(root / "labels" / seq / f"{i:06d}.png", labels)
        uv = interior_pixels(labels, depth, margin=margin, stride=stride)
        uvs.append(uv)
        velo = seq_dir / "velodyne" / f"{i:06d}.bin"
        velo.parent.mkdir(parents=True, exist_ok=True)
        velodyne_from_pixels(uv, depth).tofile(velo)
    (seq_dir / "calib.txt").write_text(calib_text())
    (seq_dir / "times.txt").write_text("".join(f"{0.1 * i:.6e}\n" for i in range(len(poses))))
    dump_poses = poses.copy()
    dump_poses[:, :3, 3] *= dump_translation_scale
    if invert_poses:
        dump_poses = np.linalg.inv(dump_poses)
    pred = root / "pred"
    pred.mkdir(parents=True, exist_ok=True)
    np.savez(pred / f"{seq}.npz", depth=np.stack(depths) * np.float32(dump_depth_scale),
             poses=dump_poses, intrinsics=K)
    model_path = None
    if model:
        model_path = make_conv_model(root / "models" / "perfect.onnx", sidecar=PERFECT_SIDECAR)
    return SimpleNamespace(kitti=root / "kitti", pred=pred, labels=root / "labels",
                           model=model_path, depth=np.stack(depths), label_maps=labels_all,
                           poses=poses, uv=uvs, seq=seq, root=root)


# --- an independent, plainly written reference of docs/design.md section 5 (one point, one view) --
def _plain_bilinear(grid: np.ndarray, x: float, y: float, image_hw: tuple) -> np.ndarray:
    """Read a (h, w, C) map made for an image of ``image_hw`` at image point (x, y)."""
    h, w = grid.shape[:2]
    xm = (x + 0.5) * w / image_hw[1] - 0.5
    ym = (y + 0.5) * h / image_hw[0] - 0.5
    xm = min(max(xm, 0.0), w - 1.0)
    ym = min(max(ym, 0.0), h - 1.0)
    x0, y0 = int(np.floor(xm)), int(np.floor(ym))
    x1, y1 = min(x0 + 1, w - 1), min(y0 + 1, h - 1)
    ax, ay = xm - x0, ym - y0
    return ((1 - ax) * (1 - ay) * grid[y0, x0].astype(np.float64)
            + ax * (1 - ay) * grid[y0, x1] + (1 - ax) * ay * grid[y1, x0] + ax * ay * grid[y1, x1])


def _plain_valid_depth(depth: np.ndarray, x: float, y: float) -> float | None:
    """Bilinear depth at depth-grid point (x, y) (clamped to the border), None unless every
    tap with a weight > 0 is a valid depth (> 0, finite)."""
    h, w = depth.shape
    xc, yc = min(max(x, 0.0), w - 1.0), min(max(y, 0.0), h - 1.0)
    x0, y0 = int(np.floor(xc)), int(np.floor(yc))
    x1, y1 = min(x0 + 1, w - 1), min(y0 + 1, h - 1)
    ax, ay = xc - x0, yc - y0
    total = 0.0
    for (yy, xx), wt in (((y0, x0), (1 - ax) * (1 - ay)), ((y0, x1), ax * (1 - ay)),
                         ((y1, x0), (1 - ax) * ay), ((y1, x1), ax * ay)):
        if wt > 0:
            value = float(depth[yy, xx])
            if not (np.isfinite(value) and value > 0):
                return None
            total += wt * value
    return total


def plain_fused_logits(u: int, v: int, t: int, depths, poses, Ks, logit_maps, image_hw,
                       window: int = 10, visibility: str = "bounds",
                       ratio: float = 0.25, inv_poses=None, exclude_target: bool = False,
                       X_cam=None, crop=None) -> tuple[np.ndarray, int]:
    """Mean-logits of one target pixel by loops. Returns the fused (C,) float64 logits and the
    number of views that counted. ``inv_poses``: the inverses of ``poses`` computed once by the
    caller (else per call). ``exclude_target``: the target view does not count (no view:
    zeros, 0). ``X_cam``: (3,) the point in the target camera instead of the back-projected
    depth.

    Depth grids: ``depths[i]`` (h, w) with ``Ks[i]`` in pixels of that grid, made from the
    image crop ``crop = (x0, y0, cw, ch)`` (None: the whole image) resized to (h, w), by the
    half-pixel rule written out here: grid x' = (x - x0 + 0.5) * w / cw - 0.5 (same for y).
    With the grid equal to the image this is the pixel's own depth.
    """
    n = len(depths)
    lo = 0 if n <= window else min(max(t - window // 2, 0), n - window)
    hi = min(lo + window, n)
    H, W = image_hw
    x0, y0, cw, ch = crop if crop is not None else (0.0, 0.0, float(W), float(H))

    def to_grid(x, y, depth):
        h, w = depth.shape
        return (x - x0 + 0.5) * w / cw - 0.5, (y - y0 + 0.5) * h / ch - 0.5

    def to_image(xg, yg, depth):
        h, w = depth.shape
        return (xg + 0.5) * cw / w - 0.5 + x0, (yg + 0.5) * ch / h - 0.5 + y0

    total = _plain_bilinear(logit_maps[t], u, v, image_hw)
    count = 1
    if exclude_target:
        total, count = np.zeros_like(total), 0
    if X_cam is not None:
        X = np.asarray(X_cam, float)
        if not (np.isfinite(X[2]) and X[2] > 0):
            return total, count
    else:
        xg, yg = to_grid(float(u), float(v), depths[t])
        hd, wd = depths[t].shape
        inside = -0.5 <= xg <= wd - 0.5 and -0.5 <= yg <= hd - 0.5
        d = _plain_valid_depth(depths[t], xg, yg) if inside else None
        if d is None:
            return total, count
        X = d * (np.linalg.inv(Ks[t]) @ np.array([xg, yg, 1.0]))
    Xw = poses[t] @ np.append(X, 1.0)
    for s in range(lo, hi):
        if s == t:
            continue
        Xs = (np.linalg.inv(poses[s]) if inv_poses is None else inv_poses[s]) @ Xw
        z = Xs[2]
        if z <= 0:
            continue
        q = Ks[s] @ Xs[:3]
        xs, ys = q[0] / z, q[1] / z
        us, vs = to_image(xs, ys, depths[s])
        if not (0 <= us <= W - 1 and 0 <= vs <= H - 1):
            continue
        if visibility == "depth":
            ds = _plain_valid_depth(depths[s], xs, ys)
            if ds is None or not abs(ds - z) <= ratio * ds:
                continue
        total = total + _plain_bilinear(logit_maps[s], us, vs, image_hw)
        count += 1
    return (total / count if count else total), count
