"""A small depth example the package generates itself (used by ``vlrc-eval demo`` and tests).

A KITTI-sized camera (1242 x 375, fx = 721.5) looks down a street: a ground plane 1.65 m below
the camera and building facades on both sides. GT is stored like KITTI's: sparse 16-bit PNGs
(metres * 256) with about 5 % of the pixels. The prediction is what a self-supervised monocular
model gives: dense depth at half resolution, off by an unknown scale, with noise.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...io.atomic import atomic_path

WIDTH, HEIGHT = 1242, 375
FX, CX, CY, CAM_HEIGHT = 721.5377, 609.5593, 172.854, 1.65


def street_depth(width: int = WIDTH, height: int = HEIGHT, street_half_width: float = 7.0,
                 far: float = 120.0, shift: float = 0.0) -> np.ndarray:
    """(H, W) float64 z-depth in metres of a straight street seen from its middle."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    x = (u - CX) / FX
    y = (v - CY) / FX
    with np.errstate(divide="ignore", invalid="ignore"):
        z_ground = np.where(y > 1e-6, CAM_HEIGHT / y, np.inf)
        z_wall = np.where(np.abs(x) > 1e-6, (street_half_width + shift * np.sign(x)) / np.abs(x),
                          np.inf)
    return np.minimum(np.minimum(z_ground, z_wall), far)


def write_example(out: str | Path, n_frames: int = 8, seed: int = 0) -> tuple[Path, Path]:
    """Write ``out/gt/%06d.png`` and ``out/pred/%06d.npy``; return (gt_dir, pred_dir)."""
    import cv2

    out = Path(out)
    rng = np.random.default_rng(seed)
    gt_dir, pred_dir = out / "gt", out / "pred"
    gt_dir.mkdir(parents=True, exist_ok=True)
    pred_dir.mkdir(parents=True, exist_ok=True)
    for i in range(n_frames):
        depth = street_depth(shift=0.5 * np.sin(i))
        sparse = np.zeros_like(depth)
        keep = (rng.random(depth.shape) < 0.05) & (depth < 80.0)
        keep[: int(0.35 * HEIGHT)] = False  # the LiDAR sees nothing above the horizon band
        sparse[keep] = depth[keep] * (1.0 + 0.01 * rng.standard_normal(keep.sum()))
        png = np.clip(np.round(sparse * 256.0), 0, 65535).astype(np.uint16)
        with atomic_path(gt_dir / f"{i:06d}.png") as tmp:
            cv2.imwrite(str(tmp), png)
        pred = street_depth(WIDTH // 2 * 2, HEIGHT)
        pred = cv2.resize(pred.astype(np.float32), (WIDTH // 2, HEIGHT // 2),
                          interpolation=cv2.INTER_AREA)
        pred = pred * 0.31 * np.exp(0.08 * rng.standard_normal(pred.shape)).astype(np.float32)
        with atomic_path(pred_dir / f"{i:06d}.npy") as tmp:
            np.save(tmp, pred.astype(np.float32))
    return gt_dir, pred_dir
