"""Small generated depth datasets for tests (seeded)."""
from pathlib import Path

import cv2
import numpy as np


def make_frames(n=4, h=48, w=160, seed=0, sparse=0.3, scale=0.5):
    """Return (gts, preds): lists of (H, W) float32 GT (sparse, metres) and dense predictions
    (half resolution, off by ``scale`` with noise)."""
    rng = np.random.default_rng(seed)
    gts, preds = [], []
    for _ in range(n):
        base = rng.uniform(2.0, 60.0) * np.ones((h, w))
        yy, xx = np.mgrid[0:h, 0:w]
        depth = base + 10 * np.sin(xx / 17.0) + 5 * (yy / h) + rng.uniform(0, 3, (h, w))
        gt = np.where(rng.random((h, w)) < sparse, depth, 0.0).astype(np.float32)
        gt[rng.random((h, w)) < 0.02] = 95.0  # beyond the cap
        pred = depth * scale * np.exp(0.1 * rng.standard_normal((h, w)))
        preds.append(pred.astype(np.float32))
        gts.append(gt)
    return gts, preds


def write_png_gt(folder: Path, gts, scale=256.0):
    folder.mkdir(parents=True, exist_ok=True)
    for i, gt in enumerate(gts):
        cv2.imwrite(str(folder / f"{i:06d}.png"), np.round(gt * scale).astype(np.uint16))
    return folder


def write_npy(folder: Path, arrays):
    folder.mkdir(parents=True, exist_ok=True)
    for i, a in enumerate(arrays):
        np.save(folder / f"{i:06d}.npy", a)
    return folder
