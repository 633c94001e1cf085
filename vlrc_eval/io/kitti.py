"""KITTI Odometry file formats (docs/design.md section 3): the calibration text (P0..P3, Tr),
the times text, a Velodyne scan's ``.bin`` and the projection of LiDAR points into camera 2.

Where each file lies in a KITTI root is datasets/kitti.py's business, not this module's.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import FileFormatError
from .numeric_rows import read_numeric_rows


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
                                  fix="use the calibration file of the KITTI odometry sequence")
        return self.P[name]

    def velo_to_cam0(self) -> np.ndarray:
        if self.Tr is None:
            raise FileFormatError(where=self.path, expected="a 'Tr:' line (12 values, "
                                  "Velodyne to camera 0)", found="none",
                                  fix="use the calibration file of the KITTI odometry sequence")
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
    """Read a KITTI odometry calibration (lines ``P0: ...`` .. ``P3: ...``, ``Tr: ...``)."""
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(where=path, expected="a KITTI calibration file",
                              found="no such file", fix="check the path (or --kitti ROOT and "
                              "the sequence)")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise FileFormatError(where=path, expected="a KITTI calibration file (text)",
                              found="binary data", fix="use the sequence's calibration "
                              "file") from None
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


def read_times(path: str | Path) -> np.ndarray:
    """(N,) float64 seconds of a KITTI times file (one value a line)."""
    return read_numeric_rows(path, "times (one number a line)", (1,))[:, 0]


def read_velodyne(path: str | Path) -> np.ndarray:
    """(N, 4) float32 Velodyne points (x, y, z in metres, reflectance) of a KITTI ``.bin``."""
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(where=path, expected="a Velodyne scan (.bin)", found="no such file",
                              fix="download the KITTI odometry Velodyne data")
    size = path.stat().st_size
    if size % 16:
        raise FileFormatError(where=path, expected="a size that is a multiple of 16 bytes "
                              "(4 float32 a point)", found=f"{size} bytes",
                              fix="re-download the scan; it is truncated or not a KITTI .bin")
    return np.fromfile(path, dtype="<f4").reshape(-1, 4)


def project_lidar(points_velo: np.ndarray, P2: np.ndarray, Tr: np.ndarray,
                  image_hw: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """LiDAR into camera 2's image (docs/design.md section 3): ``p = P2 @ Tr @ [x y z 1]``, keep z > 0, pixel
    ``(round(u), round(v))`` inside the image (numpy rounding: half to even).

    points_velo: (N, 3+) float, Velodyne frame. P2: (3, 4) float64. Tr: (4, 4) float64,
    T_cam0_velo. Returns uv (M, 2) int64 (u = column, v = row), z (M,) float64 metres
    (camera 2 depth) and index (M,) int64 of the kept points, in scan order.
    """
    pts = np.asarray(points_velo)[:, :3].astype(np.float64)
    M = np.asarray(P2, np.float64) @ np.asarray(Tr, np.float64)  # (3, 4)
    p = pts[:, 0:1] * M[:, 0] + pts[:, 1:2] * M[:, 1] + pts[:, 2:3] * M[:, 2] + M[:, 3]
    z = p[:, 2]
    front = z > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.round(p[:, 0] / z)
        v = np.round(p[:, 1] / z)
    H, W = image_hw
    keep = front & (u >= 0) & (u < W) & (v >= 0) & (v < H)
    index = np.flatnonzero(keep)
    uv = np.stack([u[index], v[index]], axis=1).astype(np.int64)
    return uv, z[index], index
