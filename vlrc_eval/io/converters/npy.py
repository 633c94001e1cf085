"""A plain folder of NumPy arrays: the form most glue scripts already write.

- depth: ``depth.npy`` | ``depths.npy`` (N, H, W) (or (N, H, W, 1)), or a folder ``depth/``
  of per-frame ``.npy`` maps (frame index = the digits of the file name, natural order);
- poses: ``poses.npy`` | ``cam2world.npy`` | ``c2w.npy`` (N, 4, 4) or (N, 3, 4),
  camera-to-world unless ``--poses-are world-to-camera`` (then inverted);
  ``extrinsics.npy`` | ``w2c.npy`` are read as world-to-camera;
- intrinsics: ``intrinsics.npy`` | ``K.npy`` (3, 3) or (N, 3, 3), pixels of the depth grid;
- optional ``frames.npy`` (N,) int dataset frame indices.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ...errors import ConfigError, FileFormatError, ShapeError
from ...geometry.transforms import invert_se3
from .common import (ArrayStore, Converted, as_intrinsics, as_poses, depth_stack,
                     frame_indices, load_npy_map)

DESCRIPTION = "a folder of .npy: depth.npy or depth/*.npy, poses.npy, intrinsics.npy"
DEFAULT_RECIPE = "none"
POSE_CONVENTIONS = ("camera-to-world", "world-to-camera")
C2W_KEYS, W2C_KEYS = ("poses", "cam2world", "c2w"), ("extrinsics", "w2c")


def _depth_folder(folder: Path) -> list[tuple[int, Path]]:
    files = []
    for path in folder.glob("*.npy"):
        digits = re.findall(r"\d+", path.stem)
        if not digits:
            raise FileFormatError(where=path, expected="a frame number in the file name",
                                  found=repr(path.name), fix="name them 000000.npy, 000001.npy, ..")
        files.append((int(digits[-1]), path))
    files.sort()
    if len({i for i, _ in files}) != len(files):
        raise FileFormatError(where=folder, expected="one file per frame number",
                              found="repeated frame numbers", fix="keep one map per frame")
    return files


def read(src: Path, poses_are: str | None = None, frame_start: int = 0, frame_step: int = 1,
         **_) -> Converted:
    src = Path(src)
    if not src.is_dir():
        raise FileFormatError(where=src, expected="a folder of .npy arrays",
                              found="no such folder" if not src.exists() else "a file",
                              fix="pass the folder holding depth.npy, poses.npy, intrinsics.npy")
    if poses_are is not None and poses_are not in POSE_CONVENTIONS:
        raise ConfigError(where="--poses-are", expected=f"one of {', '.join(POSE_CONVENTIONS)}",
                          found=repr(poses_are), fix="say which way your poses map points")
    store = ArrayStore(src, "a folder of .npy arrays")
    notes = []
    stack_key = store.first("depth", "depths")
    if stack_key is not None:
        stack = depth_stack(store.load(stack_key), store.where(stack_key))
        n, H, W = stack.shape
        depth = lambda i: np.asarray(stack[i], dtype=np.float32)  # noqa: E731
        file_frames = None
    elif (src / "depth").is_dir() and _depth_folder(src / "depth"):
        files = _depth_folder(src / "depth")
        n = len(files)
        H, W = load_npy_map(files[0][1]).shape
        depth = lambda i: load_npy_map(files[i][1])  # noqa: E731
        file_frames = np.array([i for i, _ in files], dtype=np.int64)
    else:
        raise FileFormatError(where=src, expected="depth.npy (N, H, W) or depth/*.npy",
                              found="neither", fix="save the depth maps")
    c2w_key, w2c_key = store.first(*C2W_KEYS), store.first(*W2C_KEYS)
    key = c2w_key or w2c_key
    if key is None:
        raise FileFormatError(where=src, expected="poses.npy (camera-to-world) or "
                              "extrinsics.npy (world-to-camera)", found="neither",
                              fix="save one (4, 4) pose per frame")
    convention = poses_are or ("camera-to-world" if c2w_key else "world-to-camera")
    poses = as_poses(store.load(key), store.where(key), n)
    if convention == "world-to-camera":
        poses = invert_se3(poses)
        notes.append(f"{key}.npy read as world-to-camera: inverted to T_world_cam")
    else:
        notes.append(f"{key}.npy read as camera-to-world")
    k_key = store.first("intrinsics", "K")
    if k_key is None:
        raise FileFormatError(where=src, expected="intrinsics.npy (3, 3) or (N, 3, 3)",
                              found="no such file", fix="save K in pixels of the depth grid")
    K = as_intrinsics(store.load(k_key), store.where(k_key), n)
    if store.has("frames"):
        frames = np.asarray(store.load("frames")).reshape(-1)
        if len(frames) != n or frames.dtype.kind not in "iu":
            raise ShapeError(where=store.where("frames"), expected=f"({n},) integer frame "
                             "indices", found=f"shape {frames.shape}, dtype {frames.dtype}",
                             fix="save one integer index per frame")
        frames = frames.astype(np.int64)
    elif file_frames is not None and frame_start == 0 and frame_step == 1:
        frames = file_frames
    else:
        frames = frame_indices(n, frame_start, frame_step)
    return Converted(n=n, depth=depth, grid_size=(int(W), int(H)), poses=poses, intrinsics=K,
                     frames=frames, recipe=DEFAULT_RECIPE, notes=notes)
