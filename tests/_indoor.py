"""Tiny hand-written ScanNet-frames and Replica scenes for the dataset reader tests (seeded):
the files written the plain way (cv2, text), independently of the synthetic room's writer."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def rigid(rng, n: int) -> np.ndarray:
    """(n, 4, 4) float64 random camera-to-world poses."""
    out = np.tile(np.eye(4), (n, 1, 1))
    for k in range(n):
        q, r = np.linalg.qr(rng.normal(size=(3, 3)))
        q *= np.sign(np.diag(r))
        if np.linalg.det(q) < 0:
            q[:, 0] *= -1
        out[k, :3, :3] = q
        out[k, :3, 3] = rng.normal(size=3)
    return out


def K_of(f: float, w: int, h: int) -> np.ndarray:
    return np.array([[f, 0.0, (w - 1) / 2], [0.0, f * 1.01, (h - 1) / 2], [0.0, 0.0, 1.0]])


def write_matrix(path: Path, M: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(" ".join(repr(float(v)) for v in row) + "\n" for row in M))


def scannet_frames(folder: Path, n: int = 4, seed: int = 0, color_hw=(12, 16), depth_hw=(6, 8),
                   invalid=(2,)):
    """``folder`` (a scene folder) with n frames; returns (poses (n, 4, 4) with NaN at
    ``invalid``, K_color, K_depth, depth_mm (n, h, w) uint16)."""
    rng = np.random.default_rng(seed)
    poses = rigid(rng, n)
    Kc, Kd = K_of(20.0, color_hw[1], color_hw[0]), K_of(10.0, depth_hw[1], depth_hw[0])
    depth = rng.integers(0, 9000, size=(n, *depth_hw)).astype(np.uint16)
    for d in ("color", "depth", "pose", "intrinsic"):
        (folder / d).mkdir(parents=True, exist_ok=True)
    for name, K in (("intrinsic_color.txt", Kc), ("intrinsic_depth.txt", Kd)):
        M = np.eye(4)
        M[:3, :3] = K
        write_matrix(folder / "intrinsic" / name, M)
    out = poses.copy()
    for i in range(n):
        cv2.imwrite(str(folder / "color" / f"{i}.jpg"),
                    rng.integers(0, 255, (*color_hw, 3)).astype(np.uint8))
        cv2.imwrite(str(folder / "depth" / f"{i}.png"), depth[i])
        if i in invalid:
            (folder / "pose" / f"{i}.txt").write_text("\n".join(["-inf -inf -inf -inf"] * 4)
                                                       + "\n")
            out[i] = np.nan
        else:
            write_matrix(folder / "pose" / f"{i}.txt", poses[i])
    return out, Kc, Kd, depth


def replica_scene(root: Path, scene: str = "room0", n: int = 3, seed: int = 0, hw=(680, 1200),
                  invalid=(1,)):
    """``root/<scene>/`` with results/ and traj.txt; returns (poses with NaN at ``invalid``,
    depth_raw (n, H, W) uint16)."""
    rng = np.random.default_rng(seed)
    poses = rigid(rng, n)
    folder = root / scene
    (folder / "results").mkdir(parents=True, exist_ok=True)
    raw = rng.integers(0, 60000, size=(n, *hw)).astype(np.uint16)
    lines, out = [], poses.copy()
    for i in range(n):
        cv2.imwrite(str(folder / "results" / f"frame{i:06d}.jpg"), np.zeros((*hw, 3), np.uint8))
        cv2.imwrite(str(folder / "results" / f"depth{i:06d}.png"), raw[i])
        if i in invalid:
            lines.append(" ".join(["nan"] * 16))
            out[i] = np.nan
        else:
            lines.append(" ".join(repr(float(v)) for v in poses[i].ravel()))
    (folder / "traj.txt").write_text("\n".join(lines) + "\n")
    return out, raw
