"""VGGT (facebookresearch/vggt): the ``predictions.npz`` its demos save.

Source conventions (docs/convert.md cites each):
- ``extrinsic`` (S, 3, 4): world-to-camera ``[R | t]``, OpenCV axes, from
  ``pose_encoding_to_extri_intri``; the world is the first camera's frame.
  -> ``T_world_cam = inverse([R | t])``.
- ``intrinsic`` (S, 3, 3): pixels of the model's grid (``cx = W / 2``, ``cy = H / 2``), used
  by VGGT's own ``unproject_depth_map_to_point_map`` with pixel indices 0..W-1, i.e. with
  pixel centres at integers: taken as is.
- ``depth`` (S, H, W, 1): z-depth on the grid (the 518-px preprocessing of
  ``load_and_preprocess_images``, default ``mode="crop"``), in VGGT's own (arbitrary) scale.
- A leading batch axis of 1 (predictions saved before ``squeeze(0)``) is dropped.
- Without ``extrinsic`` / ``intrinsic``, the raw ``pose_enc`` (S, 9) is decoded as VGGT's
  ``pose_encoding_to_extri_intri`` does (``absT_quaR_FoV``): ``t`` (3), quaternion scalar LAST
  (4, ``quat_to_mat``), ``fov_h``, ``fov_w``; ``fx = (W/2) / tan(fov_w/2)``,
  ``fy = (H/2) / tan(fov_h/2)``, ``cx = W/2``, ``cy = H/2`` with (H, W) the depth grid.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..._checks import check_finite
from ...errors import ConventionError, FileFormatError, ShapeError
from ...geometry.transforms import invert_se3, poses_from_tum
from .common import (ArrayStore, Converted, as_float, as_intrinsics, as_poses, depth_stack,
                     frame_indices, strip_batch)

DESCRIPTION = "VGGT predictions.npz (extrinsic world-to-camera 3x4, intrinsic, depth)"
DEFAULT_RECIPE = "vggt-crop"


def read(src: Path, frame_start: int = 0, frame_step: int = 1, **_) -> Converted:
    src = Path(src)
    if src.is_dir() and (src / "predictions.npz").is_file():
        src = src / "predictions.npz"
    store = ArrayStore(src, "VGGT predictions.npz (or a folder of its arrays as .npy)")
    missing = [k for k in ("depth", "extrinsic", "intrinsic") if not store.has(k)]
    decode = bool(missing) and "depth" not in missing and store.has("pose_enc")
    if missing and not decode:
        raise FileFormatError(where=src, expected="VGGT arrays depth and extrinsic + intrinsic "
                              "(or pose_enc)", found=f"no {', '.join(missing)} (keys: "
                              f"{', '.join(store.keys[:8]) or 'none'})",
                              fix="save the predictions dict of VGGT's demo (np.savez(path, "
                              "**predictions))")
    depth = depth_stack(store.load("depth"), store.where("depth"))
    n = depth.shape[0]
    notes = ["VGGT extrinsic is world-to-camera: inverted to T_world_cam"]
    if decode:
        T_cam_world, K = decode_pose_enc(store.load("pose_enc"), store.where("pose_enc"), n,
                                         (int(depth.shape[1]), int(depth.shape[2])))
        notes.append("no extrinsic/intrinsic saved: decoded pose_enc (absT_quaR_FoV)")
    else:
        T_cam_world = as_poses(store.load("extrinsic"), store.where("extrinsic"), n)
        K = as_intrinsics(store.load("intrinsic"), store.where("intrinsic"), n)
    return Converted(
        n=n, depth=lambda i: np.asarray(depth[i], dtype=np.float32),
        grid_size=(int(depth.shape[2]), int(depth.shape[1])),
        poses=invert_se3(T_cam_world), intrinsics=K,
        frames=frame_indices(n, frame_start, frame_step), recipe=DEFAULT_RECIPE,
        notes=notes)


def decode_pose_enc(pose_enc: np.ndarray, where: str, n: int,
                    grid_hw: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """World-to-camera (N, 4, 4) and K (N, 3, 3) from VGGT's absT_quaR_FoV encoding.

    pose_enc: (N, 9) float: t (3), quaternion xyzw (4), fov_h, fov_w (radians).
    grid_hw: (H, W) of the grid the encoding was decoded for (the depth maps').
    """
    enc = strip_batch(as_float(pose_enc, "pose_enc", where), 2)
    if enc.ndim != 2 or enc.shape != (n, 9):
        raise ShapeError(where=where, expected=f"pose_enc of shape ({n}, 9)",
                         found=f"shape {tuple(enc.shape)}",
                         fix="save VGGT's absT_quaR_FoV encoding, one row per frame")
    check_finite(enc, "pose_enc", where=where)
    fov_h, fov_w = enc[:, 7], enc[:, 8]
    if np.any(np.linalg.norm(enc[:, 3:7], axis=1) < 1e-6) or np.any(
            (fov_h <= 0) | (fov_h >= np.pi) | (fov_w <= 0) | (fov_w >= np.pi)):
        raise ConventionError(where=where, expected="unit quaternions and fields of view in "
                              "(0, pi) radians", found="a zero quaternion or a FoV out of range",
                              fix="save the model's pose_enc unchanged")
    T = poses_from_tum(enc[:, :3], enc[:, 3:7])
    H, W = grid_hw
    K = np.zeros((n, 3, 3))
    K[:, 0, 0] = (W / 2.0) / np.tan(fov_w / 2.0)
    K[:, 1, 1] = (H / 2.0) / np.tan(fov_h / 2.0)
    K[:, 0, 2], K[:, 1, 2], K[:, 2, 2] = W / 2.0, H / 2.0, 1.0
    return T, K
