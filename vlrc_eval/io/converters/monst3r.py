"""MonST3R (Junyi42/monst3r) and CUT3R (CUT3R/CUT3R) output folders.

Layout ``pred``: what MonST3R's demo and evaluation (and CUT3R's evaluation) write per
sequence (docs/convert.md cites each):
- ``pred_traj.txt``: ``t x y z qw qx qy qz`` per frame: camera-to-world position and rotation,
  the quaternion SCALAR FIRST (``c2w_to_tumpose`` writes ``[qw, qx, qy, qz]``), ``t`` = 0, 1, ...
  This is not the TUM order (``qx qy qz qw``); ``--quat-order xyzw`` reads a real TUM file.
- ``pred_intrinsics.txt``: K row-major, 9 values per frame (``save_intrinsics``), pixels of the
  model's grid (``load_images(size=512)``), principal point default (W/2, H/2).
- ``frame_%04d.npy``: z-depth on the grid (``save_depth_maps``), one per frame.
Layout ``camera``: CUT3R's ``demo.py``: ``depth/%06d.npy`` and ``camera/%06d.npz`` with
``pose`` (camera-to-world 4x4) and ``intrinsics`` (3x3).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...errors import ConfigError, FileFormatError, ShapeError
from ...geometry.transforms import poses_from_tum
from ..npz_members import load_member
from ..numeric_rows import read_K_text, read_numeric_rows
from .common import (Converted, as_intrinsics, as_poses, frame_indices, load_npy_map,
                     numbered_files)

DESCRIPTION = "MonST3R / CUT3R folder (pred_traj.txt, pred_intrinsics.txt, frame_%04d.npy)"
DEFAULT_RECIPE = "dust3r-512"
QUAT_ORDERS = ("wxyz", "xyzw")


def read_traj(path: Path, quat_order: str) -> tuple[np.ndarray, np.ndarray]:
    """(stamps (N,), T_world_cam (N, 4, 4)) from a MonST3R ``pred_traj.txt``."""
    if quat_order not in QUAT_ORDERS:
        raise ConfigError(where="--quat-order", expected=f"one of {', '.join(QUAT_ORDERS)}",
                          found=repr(quat_order), fix="wxyz for MonST3R/CUT3R, xyzw for TUM")
    rows = read_numeric_rows(path, "MonST3R poses (t x y z qw qx qy qz)", (8,))
    q = rows[:, 4:8]
    if quat_order == "wxyz":
        q = q[:, [1, 2, 3, 0]]
    norms = np.linalg.norm(q, axis=1)
    if np.any(~np.isfinite(rows)) or np.any(norms < 1e-6):
        bad = int(np.argmax(~np.isfinite(rows).all(axis=1) | (norms < 1e-6)))
        raise ShapeError(where=path, line=bad + 1, expected="finite poses with a unit quaternion",
                         found="NaN, inf or a zero quaternion", fix="re-export the trajectory")
    return rows[:, 0], poses_from_tum(rows[:, 1:4], q)


def read_intrinsics(path: Path, n: int) -> np.ndarray:
    K = read_K_text(path, "intrinsics (9 values of K, or fx fy cx cy, a line)", (9, 4))
    return as_intrinsics(K, str(path), n)


def read(src: Path, quat_order: str = "wxyz", frame_start: int = 0, frame_step: int = 1,
         **_) -> Converted:
    src = Path(src)
    if not src.is_dir():
        raise FileFormatError(where=src, expected="a MonST3R / CUT3R output folder",
                              found="no such folder" if not src.exists() else "a file",
                              fix="pass the folder holding pred_traj.txt (or depth/ and camera/)")
    if (src / "pred_traj.txt").is_file():
        return _read_pred(src, quat_order, frame_start, frame_step)
    if (src / "camera").is_dir() and (src / "depth").is_dir():
        return _read_camera(src, frame_start, frame_step)
    raise FileFormatError(where=src, expected="pred_traj.txt, pred_intrinsics.txt and "
                          "frame_%04d.npy (MonST3R / CUT3R eval) or depth/ and camera/ "
                          "(CUT3R demo)", found="neither layout",
                          fix="pass the folder the model wrote")


def _read_pred(src: Path, quat_order: str, start: int, step: int) -> Converted:
    depth_files = numbered_files(src, r"frame_(\d+)\.npy")
    if not depth_files:
        raise FileFormatError(where=src, expected="depth maps frame_0000.npy, frame_0001.npy, ..",
                              found="none", fix="save them with scene.save_depth_maps")
    _, poses = read_traj(src / "pred_traj.txt", quat_order)
    n = len(depth_files)
    if len(poses) != n:
        raise ShapeError(where=src / "pred_traj.txt", expected=f"{n} poses (one per "
                         "frame_*.npy)", found=f"{len(poses)}",
                         fix="export the trajectory and depth of the same run")
    indices = list(depth_files)
    if indices != list(range(n)):
        raise FileFormatError(where=src, expected=f"frame_0000.npy .. frame_{n - 1:04d}.npy",
                              found=f"indices {indices[:3]} ..", fix="export every frame")
    K_path = src / "pred_intrinsics.txt"
    if not K_path.is_file():
        raise FileFormatError(where=K_path, expected="the intrinsics MonST3R saves",
                              found="no such file", fix="save them with scene.save_intrinsics")
    K = read_intrinsics(K_path, n)
    first = load_npy_map(depth_files[0])
    files = [depth_files[i] for i in indices]
    return Converted(
        n=n, depth=lambda i: load_npy_map(files[i]),
        grid_size=(int(first.shape[1]), int(first.shape[0])), poses=as_poses(poses, str(
            src / "pred_traj.txt"), n), intrinsics=K,
        frames=frame_indices(n, start, step), recipe=DEFAULT_RECIPE,
        notes=[f"pred_traj.txt read as camera-to-world, quaternion {quat_order}"])


def _read_camera(src: Path, start: int, step: int) -> Converted:
    depth_files = numbered_files(src / "depth", r"(\d+)\.npy")
    cam_files = numbered_files(src / "camera", r"(\d+)\.npz")
    if not depth_files or list(depth_files) != list(cam_files):
        raise FileFormatError(where=src, expected="depth/%06d.npy and camera/%06d.npz for the "
                              "same frames", found=f"{len(depth_files)} depth and "
                              f"{len(cam_files)} camera files", fix="pass CUT3R's demo output")
    poses, Ks = [], []
    for path in cam_files.values():
        poses.append(as_poses(load_member(path, "pose"), f"{path} [pose]")[0])
        Ks.append(as_intrinsics(load_member(path, "intrinsics"), f"{path} [intrinsics]", 1)[0])
    files = list(depth_files.values())
    first = load_npy_map(files[0])
    n = len(files)
    return Converted(
        n=n, depth=lambda i: load_npy_map(files[i]),
        grid_size=(int(first.shape[1]), int(first.shape[0])), poses=np.stack(poses),
        intrinsics=np.stack(Ks), frames=frame_indices(n, start, step), recipe=DEFAULT_RECIPE,
        notes=["CUT3R camera/*.npz 'pose' read as camera-to-world"])
