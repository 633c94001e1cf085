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
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...errors import FileFormatError
from ...geometry.transforms import invert_se3
from .common import ArrayStore, Converted, as_intrinsics, as_poses, depth_stack, frame_indices

DESCRIPTION = "VGGT predictions.npz (extrinsic world-to-camera 3x4, intrinsic, depth)"
DEFAULT_RECIPE = "vggt-crop"


def read(src: Path, frame_start: int = 0, frame_step: int = 1, **_) -> Converted:
    src = Path(src)
    if src.is_dir() and (src / "predictions.npz").is_file():
        src = src / "predictions.npz"
    store = ArrayStore(src, "VGGT predictions.npz (or a folder of its arrays as .npy)")
    missing = [k for k in ("depth", "extrinsic", "intrinsic") if not store.has(k)]
    if missing:
        hint = ("decode 'pose_enc' with vggt.utils.pose_enc.pose_encoding_to_extri_intri and "
                "save predictions['extrinsic'] and ['intrinsic'] too, as VGGT's demos do"
                if "pose_enc" in store.keys else "save the predictions dict of VGGT's demo")
        raise FileFormatError(where=src, expected="VGGT arrays depth, extrinsic, intrinsic",
                              found=f"no {', '.join(missing)} (keys: "
                              f"{', '.join(store.keys[:8]) or 'none'})", fix=hint)
    depth = depth_stack(store.load("depth"), store.where("depth"))
    n = depth.shape[0]
    T_cam_world = as_poses(store.load("extrinsic"), store.where("extrinsic"), n)
    K = as_intrinsics(store.load("intrinsic"), store.where("intrinsic"), n)
    return Converted(
        n=n, depth=lambda i: np.asarray(depth[i], dtype=np.float32),
        grid_size=(int(depth.shape[2]), int(depth.shape[1])),
        poses=invert_se3(T_cam_world), intrinsics=K,
        frames=frame_indices(n, frame_start, frame_step), recipe=DEFAULT_RECIPE,
        notes=["VGGT extrinsic is world-to-camera: inverted to T_world_cam"])
