"""Numeric text rows and the camera arrays they hold (poses, K): the readers that prediction
dumps, trajectory files and intrinsics files share. A leaf of ``io``: it imports no other
reader, so every dump-aware module above it (``dumps``, ``trajectories``,
``intrinsics_files``) imports it and nothing imports back.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .._checks import check_finite
from ..errors import ConventionError, FileFormatError, ShapeError
from ..geometry.transforms import ROTATION_TOL, poses_from_3x4, rotation_defect


def read_rows_with_lines(path: str | Path, what: str, widths: tuple[int, ...] | None = None
                         ) -> tuple[np.ndarray, np.ndarray]:
    """(R, width) float64 rows and their (R,) 1-based line numbers of a whitespace- (or
    comma-) separated numeric text file (``#`` comments and blank lines skipped); any width
    unless ``widths`` lists the allowed ones (checked on the first row)."""
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(where=path, expected=what, found="no such file",
                              fix="check the path")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise FileFormatError(where=path, expected=f"{what} as text", found="binary data",
                              fix="pass the text file (or an .npy of (N, 4, 4) poses)") from None
    rows, lines, width = [], [], None
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip().replace(",", " ")
        if not line:
            continue
        parts = line.split()
        if width is None:
            width = len(parts)
            if widths is not None and width not in widths:
                raise FileFormatError(where=path, line=lineno, expected=f"{what}: rows of "
                                      f"{' or '.join(map(str, widths))} values",
                                      found=f"{width} values", fix="check the file's format")
        if len(parts) != width:
            raise FileFormatError(where=path, line=lineno, expected=f"{width} values a row "
                                  "(as on the first row)", found=f"{len(parts)} values",
                                  fix="every row must have the same number of values")
        try:
            rows.append([float(x) for x in parts])
        except ValueError:
            raise FileFormatError(where=path, line=lineno, expected="numbers",
                                  found=repr(line[:40]), fix="remove the non-numeric text") from None
        lines.append(lineno)
    if not rows:
        raise FileFormatError(where=path, expected=what, found="an empty file",
                              fix="write one row per pose")
    return np.asarray(rows, dtype=np.float64), np.asarray(lines, dtype=np.int64)


def read_numeric_rows(path: str | Path, what: str, widths: tuple[int, ...]) -> np.ndarray:
    """Read whitespace-separated numeric rows (``#`` comments and blank lines skipped).

    Returns (R, width) float64; every row must have one width from ``widths``.
    """
    return read_rows_with_lines(path, what, widths)[0]


def rows_to_poses(rows: np.ndarray) -> np.ndarray:
    """(T, 12) KITTI rows -> (T, 4, 4) float64 poses."""
    return poses_from_3x4(rows.reshape(-1, 3, 4))


def read_kitti_poses(path: str | Path) -> np.ndarray:
    """Read a KITTI pose file.

    Returns T_world_cam: (T, 4, 4) float64, SE(3) as written (camera-to-world in KITTI).
    """
    rows = read_numeric_rows(path, "KITTI poses (12 values a row)", (12,))
    return rows_to_poses(rows)


def write_kitti_poses(path: str | Path, poses: np.ndarray) -> None:
    """Write (T, 4, 4) poses as KITTI rows (atomic)."""
    from .atomic import write_text

    poses = np.asarray(poses, dtype=np.float64)
    lines = [" ".join(f"{v:.16e}" for v in p[:3, :4].reshape(-1)) for p in poses]
    write_text(path, "\n".join(lines) + "\n")


def check_rigid_poses(poses: np.ndarray, path: str | Path,
                      lines: np.ndarray | None = None) -> None:
    """ConventionError unless every pose is finite, its rotation block orthonormal with det +1
    to within ROTATION_TOL (one tolerance for every command) and its last row (0, 0, 0, 1).

    poses: (N, 4, 4) float64. lines: (N,) text line of each pose (named in the error), or None.
    """
    def at(i: int) -> str:
        return f"{path}:{lines[i]}" if lines is not None else f"{path} (pose {i})"

    if not np.isfinite(poses).all():
        bad = int(np.argmax(~np.isfinite(poses).reshape(len(poses), -1).all(axis=1)))
        check_finite(poses, "poses", where=at(bad), fix="remove or repair the NaN/inf pose")
    defect = rotation_defect(poses[:, :3, :3])
    if np.any(defect > ROTATION_TOL):
        bad = int(np.argmax(defect > ROTATION_TOL))
        found = ("a reflection or singular matrix (det <= 0)" if not np.isfinite(defect[bad])
                 else f"max |R^T R - I| = {defect[bad]:.2g}")
        raise ConventionError(where=at(bad), expected=f"an orthonormal rotation (max |R^T R - "
                              f"I| <= {ROTATION_TOL:g}, det +1)", found=found,
                              fix="write rigid camera-to-world poses (orthonormalise R, e.g. "
                              "by SVD; a scaled rotation is not a pose)")
    last = np.abs(poses[:, 3] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=1)
    if np.any(last > 1e-9):
        bad = int(np.argmax(last > 1e-9))
        raise ConventionError(where=at(bad), expected="a last row (0, 0, 0, 1)",
                              found=f"{poses[bad, 3].tolist()}",
                              fix="write T_world_cam as [R t; 0 0 0 1]")


def rows_to_K(rows: np.ndarray) -> np.ndarray:
    """(N, 4) ``fx fy cx cy`` or (N, 9) rows -> (N, 3, 3) float64 K."""
    if rows.shape[1] == 4:
        K = np.zeros((rows.shape[0], 3, 3))
        K[:, 0, 0], K[:, 1, 1], K[:, 0, 2], K[:, 1, 2] = rows.T
        K[:, 2, 2] = 1.0
        return K
    return rows.reshape(-1, 3, 3)


def read_K_text(path: str | Path,
                what: str = "intrinsics (fx fy cx cy, or 9 values, a line)",
                widths: tuple[int, ...] = (4, 9)) -> np.ndarray:
    """K from text: ``fx fy cx cy`` or the 9 values of K, one camera a line.

    Returns (N, 3, 3) float64, pixels (unchecked: callers check shape and values).
    """
    return rows_to_K(read_numeric_rows(path, what, widths))


def as_K_stack(K: np.ndarray, where: Path) -> np.ndarray:
    """(3, 3) or (N, 3, 3) -> (N, 3, 3) float64 finite K; ShapeError naming ``where``."""
    K = np.asarray(K, dtype=np.float64)
    if K.shape == (3, 3):
        K = K[None]
    if K.ndim != 3 or K.shape[1:] != (3, 3):
        raise ShapeError(where=where, expected="intrinsics of shape (3, 3) or (N, 3, 3)",
                         found=f"shape {tuple(K.shape)}", fix="write K in pixels")
    check_finite(K, "intrinsics", where=str(where))
    return K
