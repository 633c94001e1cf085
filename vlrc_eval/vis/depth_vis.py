"""Per-frame depth pictures: prediction | ground truth | error map, with colour bars.

Invalid is one colour everywhere (:data:`~vlrc_eval.vis.render_png.INVALID_RGB`, light grey,
named in the legend): predicted depth that is 0, negative or non-finite (sky in most dumps),
ground truth outside the evaluated mask, and pixels with no error. It never reads as a depth.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .render_png import INVALID_HEX, pyplot, save_figure


def save_depth_vis(path: Path, gt: np.ndarray, pred: np.ndarray, scale: float, shift: float,
                   mask: np.ndarray, min_depth: float, max_depth: float,
                   title: str = "", metrics: dict | None = None) -> Path:
    """Write a three-panel PNG.

    gt: (H, W) metres; pred: (H, W) unaligned depth at the GT grid (0, negative or
    non-finite = invalid, drawn grey); mask: (H, W) bool, the evaluated pixels. The error
    panel shows |pred - gt| / gt on evaluated pixels. title: e.g. "sequence 00, frame 12";
    metrics: that frame's {"abs_rel", "delta1"} (fractions), added to the title.
    """
    import matplotlib
    from matplotlib.patches import Patch

    plt = pyplot()
    pred = np.asarray(pred, dtype=np.float64)
    valid_pred = np.isfinite(pred) & (pred > 0)
    aligned = np.where(valid_pred, np.clip(pred * scale + shift, min_depth, max_depth), np.nan)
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
    fig, axes = plt.subplots(3, 1, figsize=(8, 3 * 8 * h / w + 1.8), dpi=100)
    n_invalid = int(np.count_nonzero(~valid_pred))
    for ax, img, name, cmap, lim in (
            (axes[0], aligned, f"prediction (aligned: x{scale:.3g} + {shift:.3g}; "
             f"{n_invalid} invalid pixels)", "magma_r", (0, vmax)),
            (axes[1], gt_show, "ground truth (evaluated pixels)", "magma_r", (0, vmax)),
            (axes[2], err, "abs rel error |pred - gt| / gt", "inferno", (0, 0.3))):
        colours = matplotlib.colormaps[cmap].with_extremes(bad=INVALID_HEX)
        im = ax.imshow(img, cmap=colours, vmin=lim[0], vmax=lim[1], interpolation="nearest")
        ax.set_title(name, fontsize=9)
        ax.axis("off")
        fig.colorbar(im, ax=ax, fraction=0.025, pad=0.01,
                     label="depth (m)" if cmap == "magma_r" else "abs rel")
    numbers = []
    if metrics:
        if metrics.get("abs_rel") is not None:
            numbers.append(f"AbsRel {metrics['abs_rel']:.4f}")
        if metrics.get("delta1") is not None:
            numbers.append(f"δ1 {100 * metrics['delta1']:.1f} %")
    heading = ", ".join([t for t in (title,) if t] + numbers)
    fig.suptitle(heading or "depth", fontsize=10)
    fig.legend(handles=[Patch(facecolor=INVALID_HEX, edgecolor="0.5",
                              label="invalid / not evaluated")],
               loc="lower center", fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return save_figure(fig, path)
