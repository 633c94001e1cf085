"""Per-frame depth pictures: prediction | ground truth | error map, with colour bars."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .atomic import atomic_path


def save_depth_vis(path: Path, gt: np.ndarray, pred: np.ndarray, scale: float, shift: float,
                   mask: np.ndarray, min_depth: float, max_depth: float) -> Path:
    """Write a three-panel PNG.

    gt: (H, W) metres; pred: (H, W) unaligned depth at the GT grid; mask: (H, W) bool, the
    evaluated pixels. The error panel shows |pred - gt| / gt on evaluated pixels.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    aligned = np.clip(pred * scale + shift, min_depth, max_depth)
    vmax = float(np.percentile(gt[mask], 95)) if mask.any() else max_depth
    err = np.full(gt.shape, np.nan)
    err[mask] = np.abs(aligned[mask] - gt[mask]) / gt[mask]
    gt_show = np.where(mask, gt, np.nan)
    if mask.mean() < 0.2:  # sparse (LiDAR) GT: grow each point to 3x3 so it can be seen
        import cv2

        kernel = np.ones((3, 3), np.uint8)
        grown = cv2.dilate(mask.astype(np.uint8), kernel).astype(bool)
        gt_show = np.where(grown, cv2.dilate(np.nan_to_num(gt_show).astype(np.float32), kernel),
                           np.nan)
        err = np.where(grown, cv2.dilate(np.nan_to_num(err).astype(np.float32), kernel), np.nan)
    h, w = gt.shape
    fig, axes = plt.subplots(3, 1, figsize=(8, 3 * 8 * h / w + 1.2), dpi=100)
    for ax, img, title, cmap, lim in (
            (axes[0], aligned, f"prediction (aligned: x{scale:.3g} + {shift:.3g})", "magma_r",
             (0, vmax)),
            (axes[1], gt_show, "ground truth (evaluated pixels)", "magma_r", (0, vmax)),
            (axes[2], err, "abs rel error |pred - gt| / gt (grey: not evaluated)", "inferno", (0, 0.3))):
        colours = matplotlib.colormaps[cmap].with_extremes(bad="#d9d9d9")  # not evaluated
        im = ax.imshow(img, cmap=colours, vmin=lim[0], vmax=lim[1], interpolation="nearest")
        ax.set_title(title, fontsize=9)
        ax.axis("off")
        fig.colorbar(im, ax=ax, fraction=0.025, pad=0.01,
                     label="m" if cmap == "magma_r" else "")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path
