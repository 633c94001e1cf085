"""KITTI Odometry layout (docs/design.md section 3).

``ROOT/sequences/SS/{image_2/%06d.png, velodyne/%06d.bin, calib.txt, times.txt}`` and
``ROOT/poses/SS.txt``.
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


# --- sequences, times, images, LiDAR (added for kitti-seg) --------------------------------
def sequence_dir(root: str | Path, seq: str) -> Path:
    """``ROOT/sequences/SS``; FileFormatError when it is absent."""
    path = Path(root) / "sequences" / seq
    if not path.is_dir():
        raise FileFormatError(where=path, expected=f"a KITTI odometry sequence folder "
                              f"(ROOT/sequences/{seq})", found="no such folder",
                              fix="check --kitti ROOT and --sequences")
    return path


def list_kitti_sequences(root: str | Path) -> list[str]:
    """Names of the sequence folders under ``ROOT/sequences`` (sorted)."""
    folder = Path(root) / "sequences"
    if not folder.is_dir():
        raise FileFormatError(where=folder, expected="ROOT/sequences/SS folders",
                              found="no such folder", fix="pass the KITTI odometry root")
    return sorted(p.name for p in folder.iterdir() if p.is_dir())


def read_times(path: str | Path) -> np.ndarray:
    """(N,) float64 seconds of ``times.txt`` (one value a line)."""
    return read_numeric_rows(path, "times (one number a line)", (1,))[:, 0]


def image_paths(root: str | Path, seq: str, camera: str = "image_2") -> dict[int, Path]:
    """Frame index -> ``ROOT/sequences/SS/image_2/%06d.png``."""
    folder = sequence_dir(root, seq) / camera
    if not folder.is_dir():
        raise FileFormatError(where=folder, expected=f"a {camera} folder of %06d.png images",
                              found="no such folder", fix="download the KITTI colour images")
    return {int(p.stem): p for p in sorted(folder.iterdir())
            if p.suffix.lower() in (".png", ".jpg") and p.stem.isdigit()}


def sequence_length(root: str | Path, seq: str) -> int:
    """N frames of a sequence: the lines of ``times.txt``, else the number of image_2 files."""
    times = sequence_dir(root, seq) / "times.txt"
    if times.is_file():
        return int(read_times(times).shape[0])
    return len(image_paths(root, seq))


def read_velodyne(path: str | Path) -> np.ndarray:
    """(N, 4) float32 Velodyne points (x, y, z in metres, reflectance) of a KITTI ``.bin``."""
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(where=path, expected="a Velodyne scan (.bin)", found="no such file",
                              fix="download the KITTI odometry velodyne data")
    size = path.stat().st_size
    if size % 16:
        raise FileFormatError(where=path, expected="a size that is a multiple of 16 bytes "
                              "(4 float32 a point)", found=f"{size} bytes",
                              fix="re-download the scan; it is truncated or not a KITTI .bin")
    return np.fromfile(path, dtype="<f4").reshape(-1, 4)


def project_lidar(points_velo: np.ndarray, P2: np.ndarray, Tr: np.ndarray,
                  image_hw: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """LiDAR into image_2 (docs/design.md section 3): ``p = P2 @ Tr @ [x y z 1]``, keep z > 0, pixel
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


def dataset_fingerprint(root: str | Path, sequences, evalset: str | Path | None = None) -> str:
    """Fingerprint (io/fingerprints.py) of the KITTI sequences an evaluation reads: per
    sequence its calib.txt and times.txt, the first and last image_2 frames and Velodyne
    scans, and the evalset's manifest when one is given. Every shard computes the same."""
    from .fingerprints import files_fingerprint

    paths: list = []
    for seq in sequences:
        folder = Path(root) / "sequences" / seq
        paths += [folder / "calib.txt", folder / "times.txt"]
        for sub, suffix in (("image_2", ".png"), ("velodyne", ".bin")):
            files = sorted((folder / sub).glob(f"*{suffix}")) if (folder / sub).is_dir() else []
            paths += [files[0], files[-1]] if files else [None]
    if evalset is not None:
        paths.append(Path(evalset) / "manifest.json")
    return files_fingerprint(paths)
