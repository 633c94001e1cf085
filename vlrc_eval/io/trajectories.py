"""Trajectory text files. KITTI: 12 values a row, the 3x4 row-major top of T_world_cam."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import FileFormatError


def read_numeric_rows(path: str | Path, what: str, widths: tuple[int, ...]) -> np.ndarray:
    """Read whitespace-separated numeric rows (``#`` comments and blank lines skipped).

    Returns (R, width) float64; every row must have one width from ``widths``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(where=path, expected=what, found="no such file",
                              fix="check the path")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise FileFormatError(where=path, expected=f"{what} as text",
                              found="binary data", fix="pass the text file") from None
    rows, width = [], None
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip().replace(",", " ")
        if not line:
            continue
        parts = line.split()
        if width is None:
            width = len(parts)
            if width not in widths:
                raise FileFormatError(where=path, line=lineno, expected=f"{what}: rows of "
                                      f"{' or '.join(map(str, widths))} values",
                                      found=f"{width} values",
                                      fix="check the file's format")
        if len(parts) != width:
            raise FileFormatError(where=path, line=lineno, expected=f"{width} values a row",
                                  found=f"{len(parts)} values",
                                  fix="every row must have the same number of values")
        try:
            rows.append([float(x) for x in parts])
        except ValueError:
            raise FileFormatError(where=path, line=lineno, expected="numbers",
                                  found=repr(line[:40]), fix="remove the non-numeric text") from None
    if not rows:
        raise FileFormatError(where=path, expected=what, found="an empty file",
                              fix="write one row per frame")
    return np.asarray(rows, dtype=np.float64)


def rows_to_poses(rows: np.ndarray) -> np.ndarray:
    """(T, 12) KITTI rows -> (T, 4, 4) float64 poses."""
    poses = np.tile(np.eye(4), (rows.shape[0], 1, 1))
    poses[:, :3, :4] = rows.reshape(-1, 3, 4)
    return poses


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
    lines = [" ".join(f"{v:.9e}" for v in p[:3, :4].reshape(-1)) for p in poses]
    write_text(path, "\n".join(lines) + "\n")
