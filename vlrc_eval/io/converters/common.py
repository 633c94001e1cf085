"""What every converter returns, and the array checks they share."""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..._checks import check_finite
from ...errors import ConventionError, FileFormatError, ShapeError
from ...geometry.transforms import ROTATION_TOL, poses_from_3x4, rotation_defect
from ..npz_members import load_member, load_npy, npz_keys


@dataclass
class Converted:
    """One sequence read from a model's own output, on the model's grid.

    n: number of frames.
    depth: i -> (Hg, Wg) float32 z-depth of entry i, the model's unit; read lazily.
    grid_size: (Wg, Hg) of the depth maps.
    poses: T_world_cam (N, 4, 4) float64, camera-to-world, OpenCV axes.
    intrinsics: K (N, 3, 3) float64, pixels of the grid, pixel centres at integers.
    frames: (N,) int64 dataset frame index of each entry.
    recipe: the preprocessing the model's loader runs by default (preprocess.RECIPES).
    notes: how the source was read (conventions assumed), for the user and the result JSON.
    """

    n: int
    depth: Callable[[int], np.ndarray]
    grid_size: tuple[int, int]
    poses: np.ndarray
    intrinsics: np.ndarray
    frames: np.ndarray
    recipe: str
    notes: list = field(default_factory=list)


class ArrayStore:
    """Named arrays of an ``.npz`` archive or of a folder of ``<name>.npy`` files.

    Members are memory-mapped where possible (uncompressed npz members, .npy files).
    """

    def __init__(self, path: Path, what: str):
        self.path = Path(path)
        if self.path.is_file():
            self.keys = npz_keys(self.path)
        elif self.path.is_dir():
            self.keys = sorted(p.stem for p in self.path.glob("*.npy"))
        else:
            raise FileFormatError(where=self.path, expected=what, found="no such path",
                                  fix="check the SRC path")

    def has(self, key: str) -> bool:
        return key in self.keys

    def first(self, *names: str) -> str | None:
        return next((n for n in names if n in self.keys), None)

    def load(self, key: str) -> np.ndarray:
        if self.path.is_file():
            return load_member(self.path, key)
        target = self.path / f"{key}.npy"
        return load_npy(target, "a NumPy .npy array", mmap=True)

    def where(self, key: str) -> str:
        return str(self.path) + (f" [{key}]" if self.path.is_file() else f"/{key}.npy")


def strip_batch(array: np.ndarray, ndim: int) -> np.ndarray:
    """Drop leading singleton axes (a batch of 1) until ``array`` has ``ndim`` dimensions."""
    while array.ndim > ndim and array.shape[0] == 1:
        array = array[0]
    return array


def depth_stack(array: np.ndarray, where: str) -> np.ndarray:
    """(N, H, W) from (N, H, W), (N, H, W, 1), (1, N, H, W, 1) or (N, 1, H, W) stacks."""
    if array.ndim == 5 and array.shape[0] == 1:  # (1, N, H, W, 1): a batch of one
        array = array[0]
    if array.ndim == 4 and array.shape[-1] == 1:  # (N, H, W, 1), VGGT's layout
        array = array[..., 0]
    elif array.ndim == 4 and array.shape[1] == 1:  # (N, 1, H, W)
        array = array[:, 0]
    elif array.ndim == 4 and array.shape[0] == 1:  # (1, N, H, W)
        array = array[0]
    if array.ndim != 3:
        raise ShapeError(where=where, expected="depth of shape (N, H, W) or (N, H, W, 1)",
                         found=f"shape {tuple(array.shape)}", fix="save one map per frame")
    if array.dtype.kind not in "biuf":
        raise ShapeError(where=where, expected="numeric depth", found=f"dtype {array.dtype}",
                         fix="save float32 depth")
    return array


def as_float(array: np.ndarray, what: str, where: str) -> np.ndarray:
    """``array`` as float64; ShapeError when it is not numeric (strings, bytes, objects)."""
    array = np.asarray(array)
    if array.dtype.kind not in "biuf":
        raise ShapeError(where=where, expected=f"numeric {what}", found=f"dtype {array.dtype}",
                         fix=f"save the {what} as float")
    return array.astype(np.float64)


def as_poses(array: np.ndarray, where: str, n: int | None = None) -> np.ndarray:
    """(N, 4, 4) float64 from (N, 4, 4) or (N, 3, 4); rotations and finiteness checked."""
    poses = strip_batch(as_float(array, "poses", where), 3)
    if poses.ndim == 2 and poses.shape in ((4, 4), (3, 4)):
        poses = poses[None]
    if poses.ndim != 3 or poses.shape[1:] not in ((4, 4), (3, 4)):
        raise ShapeError(where=where, expected="poses of shape (N, 4, 4) or (N, 3, 4)",
                         found=f"shape {tuple(poses.shape)}", fix="save one pose per frame")
    if poses.shape[1] == 3:
        poses = poses_from_3x4(poses)
    check_finite(poses, "poses", where=where)
    if n is not None and poses.shape[0] != n:
        raise ShapeError(where=where, expected=f"{n} poses (one per depth map)",
                         found=f"{poses.shape[0]}", fix="save one pose per frame")
    defect = rotation_defect(poses[:, :3, :3])
    if np.any(defect > ROTATION_TOL):
        bad = int(np.argmax(defect))
        raise ConventionError(where=where, expected="rotation matrices in the poses",
                              found=f"entry {bad} with |R^T R - I| = {defect[bad]:.3g}",
                              fix="save rigid camera poses (R orthonormal, det +1)")
    return poses


def as_intrinsics(array: np.ndarray, where: str, n: int) -> np.ndarray:
    """(N, 3, 3) float64 from (3, 3) or (N, 3, 3), finite, positive focal lengths."""
    K = strip_batch(as_float(array, "intrinsics", where), 3)
    if K.shape == (3, 3):
        K = np.repeat(K[None], n, axis=0)
    if K.ndim != 3 or K.shape[1:] != (3, 3) or K.shape[0] not in (1, n):
        raise ShapeError(where=where, expected=f"intrinsics of shape (3, 3) or ({n}, 3, 3)",
                         found=f"shape {tuple(K.shape)}", fix="save K in pixels, one per frame")
    if K.shape[0] == 1:
        K = np.repeat(K, n, axis=0)
    check_finite(K, "intrinsics", where=where)
    if np.any(K[:, 0, 0] <= 0) or np.any(K[:, 1, 1] <= 0):
        raise ConventionError(where=where, expected="positive focal lengths in pixels",
                              found=f"fx min {K[:, 0, 0].min():.4g}, fy min "
                              f"{K[:, 1, 1].min():.4g}", fix="save K in pixels")
    return K


def numbered_files(folder: Path, pattern: str) -> dict[int, Path]:
    """{index: path} of the files in ``folder`` whose name matches ``pattern`` (one group of
    digits), e.g. ``frame_(\\d+)\\.npy``."""
    regex = re.compile(pattern)
    out = {}
    for path in folder.iterdir() if folder.is_dir() else ():
        match = regex.fullmatch(path.name)
        if match and path.is_file():
            out[int(match.group(1))] = path
    return dict(sorted(out.items()))


def load_npy_map(path: Path) -> np.ndarray:
    """(H, W) float32 from a per-frame .npy ((H, W), (1, H, W) or (H, W, 1))."""
    array = load_npy(path, "a NumPy .npy depth map", mmap=True)
    if array.ndim == 3 and 1 in (array.shape[0], array.shape[-1]):
        array = array.reshape(array.shape[1:] if array.shape[0] == 1 else array.shape[:-1])
    if array.ndim != 2 or array.dtype.kind not in "biuf":
        raise ShapeError(where=path, expected="a depth map of shape (H, W)",
                         found=f"shape {tuple(array.shape)}, dtype {array.dtype}",
                         fix="save one (H, W) float map per frame")
    return np.asarray(array, dtype=np.float32)


def frame_indices(n: int, start: int, step: int) -> np.ndarray:
    """(N,) int64 dataset frame indices start, start + step, ..."""
    return start + step * np.arange(n, dtype=np.int64)
