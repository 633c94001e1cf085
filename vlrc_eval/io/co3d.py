"""CO3D-style per-frame camera extrinsics a user exports (CO3D's ``viewpoint.R`` /
``viewpoint.T``, PyTorch3D convention), as camera-to-world OpenCV poses.

Files:

- ``.npz`` with ``R`` (N, 3, 3) and ``T`` (N, 3), optional ``frames`` (N,) int;
- ``.json``: ``{"R": [...], "T": [...], "frames": [...]}`` (``frames`` optional), or a list of
  per-frame objects ``{"R": 3x3, "T": 3, "frame": i}`` (CO3D's annotation records; VGGT's
  ``preprocess_co3d.py`` writes such lists, ``frame`` optional, other keys ignored).

Convention: PyTorch3D maps world points to the camera with row vectors,
``X_cam = X_world @ R + T``, axes +X left, +Y up, +Z forward. OpenCV's world-to-camera is
``R_cv = (R * [-1, -1, 1] on its columns)^T`` and ``t_cv = T * [-1, -1, 1]`` (VGGT
``evaluation/test_co3d.py`` ``convert_pt3d_RT_to_opencv``), and ``T_world_cam`` its inverse.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .._checks import check_finite
from ..errors import FileFormatError, ShapeError
from .npz_members import load_member, npz_keys


def pytorch3d_to_T_world_cam(R: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(N, 3, 3) R and (N, 3) T in PyTorch3D's convention -> (N, 4, 4) float64 T_world_cam
    (OpenCV axes)."""
    R = np.asarray(R, dtype=np.float64).copy()
    T = np.asarray(T, dtype=np.float64).copy()
    T[:, :2] *= -1.0
    R[:, :, :2] *= -1.0
    R_cw = np.swapaxes(R, 1, 2)  # world-to-camera rotation, OpenCV
    out = np.tile(np.eye(4), (len(R), 1, 1))
    out[:, :3, :3] = np.swapaxes(R_cw, 1, 2)
    out[:, :3, 3] = -np.einsum("nji,nj->ni", R_cw, T)
    return out


def T_world_cam_to_pytorch3d(T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of :func:`pytorch3d_to_T_world_cam`: (N, 3, 3) R, (N, 3) T."""
    P = np.asarray(T_world_cam, dtype=np.float64)
    R_cw = np.swapaxes(P[:, :3, :3], 1, 2)
    t_cw = -np.einsum("nij,nj->ni", R_cw, P[:, :3, 3])
    R = np.swapaxes(R_cw, 1, 2).copy()
    R[:, :, :2] *= -1.0
    T = t_cw.copy()
    T[:, :2] *= -1.0
    return R, T


def is_co3d_npz(path: Path) -> bool:
    keys = set(npz_keys(path)) if path.is_file() and path.suffix == ".npz" else set()
    return {"R", "T"} <= keys and "poses" not in keys


def read_co3d_extrinsics(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4, 4) float64 T_world_cam and (N,) int64 frames (0 .. N-1 when not given)."""
    path = Path(path)
    fix = "write R (N, 3, 3) and T (N, 3) in CO3D's (PyTorch3D) convention"
    frames = None
    try:
        if path.suffix == ".json":
            data = json.loads(path.read_text(encoding="utf-8"))
            if isinstance(data, list):
                R = [d["R"] for d in data]
                T = [d["T"] for d in data]
                if any("frame" in d for d in data):
                    frames = [d["frame"] for d in data]
            else:
                R, T, frames = data["R"], data["T"], data.get("frames")
        else:
            if not is_co3d_npz(path):
                raise KeyError("R")
            R, T = load_member(path, "R"), load_member(path, "T")
            if "frames" in npz_keys(path):
                frames = load_member(path, "frames")
        R = np.asarray(R, dtype=np.float64)
        T = np.asarray(T, dtype=np.float64)
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(where=path, expected="CO3D-style extrinsics (R and T per frame)",
                              found=f"no readable {exc}" if isinstance(exc, KeyError)
                              else "malformed arrays", fix=fix) from None
    if R.ndim != 3 or R.shape[1:] != (3, 3) or T.shape != (len(R), 3):
        raise ShapeError(where=path, expected="R (N, 3, 3) and T (N, 3)",
                         found=f"R {tuple(R.shape)}, T {tuple(T.shape)}", fix=fix)
    check_finite(R, "R", where=str(path), fix=fix)
    check_finite(T, "T", where=str(path), fix=fix)
    if frames is None:
        frames = np.arange(len(R), dtype=np.int64)
    frames = np.asarray(frames)
    if frames.shape != (len(R),) or frames.dtype.kind not in "iu" or np.any(np.diff(frames) <= 0):
        raise FileFormatError(where=path, expected=f"{len(R)} increasing integer frames",
                              found=f"frames {frames[:5].tolist()}...", fix="write one "
                              "integer frame index per pose, increasing")
    return pytorch3d_to_T_world_cam(R, T), frames.astype(np.int64)
