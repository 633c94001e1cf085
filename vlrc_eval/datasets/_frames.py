"""What the RGB-D scene layouts (ScanNet, Replica) share: a camera-to-world pose read as text
(an invalid one kept as NaN and counted, never used), a 3x3 K checked finite, the frame ids
of a folder, and a content fingerprint of a scene's files."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from .._checks import check_finite
from ..errors import FileFormatError


def frame_ids(folder: Path, pattern: str, what: str, fix: str) -> np.ndarray:
    """(N,) int64 ascending ids of the files of ``folder`` whose name matches ``pattern`` (a
    regular expression with one group of digits); none is an error."""
    rx = re.compile(pattern)
    found = sorted(int(m.group(1)) for p in (folder.iterdir() if folder.is_dir() else ())
                   if (m := rx.match(p.name)))
    if not found:
        raise FileFormatError(where=folder, expected=what,
                              found="no such folder" if not folder.is_dir() else "none",
                              fix=fix)
    return np.asarray(found, dtype=np.int64)


def check_pose(T: np.ndarray, where) -> np.ndarray:
    """(4, 4) float64 ``T_world_cam`` as read, or all NaN when any entry is non-finite
    (ScanNet's ``-inf`` poses: invalid frames, counted by the caller). A finite pose must be
    rigid (one tolerance for every reader: io/numeric_rows.py ``check_rigid_poses``)."""
    from ..io.numeric_rows import check_rigid_poses

    T = np.asarray(T, dtype=np.float64)
    if not np.isfinite(T).all():
        return np.full((4, 4), np.nan)
    check_rigid_poses(T[None], where)
    return T


def check_K(K: np.ndarray, where, fix: str) -> np.ndarray:
    """(3, 3) float64 pixels: finite, positive focal lengths, last row (0, 0, 1)."""
    K = np.asarray(K, dtype=np.float64)
    check_finite(K, "intrinsics", where=str(where), fix=fix)
    if not (K[0, 0] > 0 and K[1, 1] > 0 and np.array_equal(K[2], [0.0, 0.0, 1.0])):
        raise FileFormatError(where=where, expected="a pinhole K (fx, fy > 0, last row 0 0 1)",
                              found=f"fx {K[0, 0]:g}, fy {K[1, 1]:g}, last row "
                              f"{' '.join(f'{v:g}' for v in K[2])}", fix=fix)
    return K


def fingerprint(named_files: list[tuple[str, list[Path | None]]]) -> str:
    """sha256 over (scene, files) pairs: the files' names, sizes and content (io/fingerprints.py
    samples large ones); a missing file is recorded as absent."""
    from ..io.depth_sources import list_digest
    from ..io.fingerprints import files_fingerprint

    return list_digest([f"{name}:{files_fingerprint(files)}" for name, files in named_files])
