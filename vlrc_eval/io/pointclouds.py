"""Point clouds as binary little-endian PLY: x y z (float32), red green blue (uchar) and an
optional per-point ``label`` (uchar trainId). Readable by Open3D, MeshLab, CloudCompare.

Written by hand (a header and one structured array) rather than through Open3D, because
Open3D's writer cannot carry the label property and costs a second to import.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..cityscapes import PALETTE
from ..errors import FileFormatError, ShapeError
from .atomic import atomic_path


def palette_colors(labels: np.ndarray) -> np.ndarray:
    """(N,) int trainIds -> (N, 3) uint8 Cityscapes colours (black for 255 / unknown)."""
    lut = np.zeros((256, 3), dtype=np.uint8)
    lut[:len(PALETTE)] = PALETTE
    return lut[np.asarray(labels).astype(np.uint8)]


def write_ply(path: str | Path, points: np.ndarray, colors: np.ndarray | None = None,
              labels: np.ndarray | None = None) -> Path:
    """Atomically write a PLY.

    points: (N, 3) float, metres (any frame; kitti-seg writes the world frame of the dump).
    colors: (N, 3) uint8 RGB, or None for the palette colours of ``labels`` (grey without).
    labels: (N,) int trainIds or None.
    """
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ShapeError(where=path, expected="points of shape (N, 3)",
                         found=f"shape {points.shape}", fix="pass x, y, z per point")
    n = points.shape[0]
    if colors is None:
        colors = palette_colors(labels) if labels is not None else np.full((n, 3), 128, np.uint8)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"),
              ("blue", "u1")]
    if labels is not None:
        fields.append(("label", "u1"))
    data = np.empty(n, dtype=fields)
    data["x"], data["y"], data["z"] = points[:, 0], points[:, 1], points[:, 2]
    colors = np.asarray(colors, dtype=np.uint8)
    data["red"], data["green"], data["blue"] = colors[:, 0], colors[:, 1], colors[:, 2]
    if labels is not None:
        data["label"] = np.asarray(labels).astype(np.uint8)
    types = {"<f4": "float", "u1": "uchar"}
    header = ["ply", "format binary_little_endian 1.0", "comment written by vlrc-eval",
              f"element vertex {n}"] + [f"property {types[t]} {name}" for name, t in fields]
    header.append("end_header")
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as handle:
            handle.write(("\n".join(header) + "\n").encode("ascii"))
            handle.write(data.tobytes())
    return Path(path)


def read_ply(path: str | Path) -> np.ndarray:
    """Read a PLY written by :func:`write_ply`: a structured (N,) array of its properties."""
    path = Path(path)
    raw = path.read_bytes()
    end = raw.find(b"end_header\n")
    if not raw.startswith(b"ply\n") or end < 0:
        raise FileFormatError(where=path, expected="a binary PLY", found="no PLY header",
                              fix="pass a file written by vlrc-eval")
    lines = raw[:end].decode("ascii").splitlines()
    n, fields = 0, []
    for line in lines:
        parts = line.split()
        if parts[:2] == ["element", "vertex"]:
            n = int(parts[2])
        elif parts[:1] == ["property"]:
            fields.append((parts[2], {"float": "<f4", "uchar": "u1"}[parts[1]]))
    return np.frombuffer(raw[end + len(b"end_header\n"):], dtype=fields, count=n)
