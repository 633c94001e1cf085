"""KITTI Odometry layout (DESIGN section 3).

``ROOT/sequences/SS/{image_2/%06d.png, velodyne/%06d.bin, calib.txt, times.txt}`` and
``ROOT/poses/SS.txt``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import FileFormatError


@dataclass(frozen=True)
class KittiCalib:
    """Odometry calibration.

    P: name -> (3, 4) float64 projection matrix of camera P0..P3 (rectified, pixels).
    Tr: (4, 4) float64, T_cam0_velo (maps Velodyne points into camera 0); None when absent.
    """

    P: dict
    Tr: np.ndarray | None
    path: Path

    def projection(self, name: str = "P2") -> np.ndarray:
        if name not in self.P:
            raise FileFormatError(where=self.path, expected=f"a '{name}:' line (12 values)",
                                  found=f"lines {', '.join(sorted(self.P)) or 'none'}",
                                  fix="use the calib.txt of the KITTI odometry sequence")
        return self.P[name]

    def velo_to_cam0(self) -> np.ndarray:
        if self.Tr is None:
            raise FileFormatError(where=self.path, expected="a 'Tr:' line (12 values, "
                                  "Velodyne to camera 0)", found="none",
                                  fix="use the calib.txt of the KITTI odometry sequence")
        return self.Tr

    def K(self, name: str = "P2") -> np.ndarray:
        """(3, 3) float64 intrinsics of camera ``name`` (the left 3x3 of its P)."""
        return self.projection(name)[:, :3].copy()

    def T_cam_cam0(self, name: str = "P2") -> np.ndarray:
        """(4, 4) float64 rectified camera ``name`` from camera 0: a pure translation of
        ``t = K^-1 P[:, 3]`` (P = K [I | t]; camera 2 sits about 6 cm left of camera 0)."""
        P = self.projection(name)
        T = np.eye(4)
        T[:3, 3] = np.linalg.solve(P[:, :3], P[:, 3])
        return T


def read_calib(path: str | Path) -> KittiCalib:
    """Read a KITTI odometry ``calib.txt`` (lines ``P0: ...`` .. ``P3: ...``, ``Tr: ...``)."""
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(where=path, expected="a KITTI calib.txt", found="no such file",
                              fix="check --kitti ROOT and the sequence")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise FileFormatError(where=path, expected="a KITTI calib.txt (text)",
                              found="binary data", fix="use the sequence's calib.txt") from None
    P, Tr = {}, None
    for lineno, line in enumerate(text.splitlines(), 1):
        if ":" not in line:
            continue
        key, _, values = line.partition(":")
        key = key.strip()
        if key not in ("P0", "P1", "P2", "P3", "Tr", "Tr_velo_to_cam"):
            continue
        try:
            nums = np.array([float(x) for x in values.split()], dtype=np.float64)
        except ValueError:
            raise FileFormatError(where=path, line=lineno, expected="12 numbers",
                                  found=repr(values.strip()[:40]), fix="repair the line") from None
        if nums.size != 12:
            raise FileFormatError(where=path, line=lineno, expected=f"12 values after '{key}:'",
                                  found=f"{nums.size}", fix="repair the line")
        M = nums.reshape(3, 4)
        if key.startswith("Tr"):
            Tr = np.eye(4)
            Tr[:3] = M
        else:
            P[key] = M
    return KittiCalib(P=P, Tr=Tr, path=path)
