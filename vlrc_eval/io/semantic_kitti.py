"""SemanticKITTI ``.label`` files (Behley et al., ICCV 2019): the format.

One little-endian uint32 per point of the frame's Velodyne scan, in scan order; the semantic id
is the lower 16 bits, the instance id the upper 16. A file whose point count differs from its
scan's is an error naming the file. Where the files lie and how their ids map to Cityscapes
trainIds is datasets/semantic_kitti.py.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import FileFormatError


def read_label_file(path: str | Path, n_points: int) -> np.ndarray:
    """(N,) uint32 raw labels of one scan (semantic id = lower 16 bits).

    n_points: the number of points of the scan's ``velodyne/%06d.bin``; a file with another
    count is an error naming the file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(where=path, expected="a SemanticKITTI .label file (one uint32 "
                              "per Velodyne point)", found="no such file",
                              fix="download the SemanticKITTI labels into ROOT/sequences/SS/"
                              "labels, or point --lidar-labels at their root")
    size = path.stat().st_size
    if size % 4 or size // 4 != n_points:
        raise FileFormatError(where=path, expected=f"{n_points} labels ({4 * n_points} bytes, "
                              "one uint32 per point of the Velodyne scan)",
                              found=f"{size} bytes" + ("" if size % 4 else
                                                       f" ({size // 4} labels)"),
                              fix="use the .label file of this very scan (same sequence and "
                              "frame, SemanticKITTI's release for KITTI odometry)")
    return np.fromfile(path, dtype="<u4")


def semantic_ids(raw: np.ndarray) -> np.ndarray:
    """(N,) uint32 raw labels -> (N,) uint16 semantic ids (lower 16 bits)."""
    return (np.asarray(raw, dtype=np.uint32) & 0xFFFF).astype(np.uint16)


def instance_ids(raw: np.ndarray) -> np.ndarray:
    """(N,) uint32 raw labels -> (N,) uint16 instance ids (upper 16 bits)."""
    return (np.asarray(raw, dtype=np.uint32) >> 16).astype(np.uint16)
