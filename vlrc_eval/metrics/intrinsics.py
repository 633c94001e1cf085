"""Focal-length errors (docs/design.md section 6): AFE = |f_pred - f_gt| in pixels, RFE = AFE /
f_gt.
Numpy only, no files.
"""
from __future__ import annotations

import numpy as np

from .._checks import check_shape
from ..geometry.pinhole import GridMap

SUM_KEYS = ("afe_fx_px", "afe_fy_px", "afe_px", "rfe_fx", "rfe_fy", "rfe")


def focal_errors(K_gt: np.ndarray, K_pred: np.ndarray) -> dict[str, np.ndarray]:
    """Per-frame focal errors.

    K_gt: (N, 3, 3) float64, pixels of the ground-truth image. K_pred: (N, 3, 3) float64,
    pixels of the same image size (rescale first with :func:`rescale_intrinsics`).
    Returns (N,) float64 arrays: ``afe_fx_px``, ``afe_fy_px``, ``afe_px`` (mean of the two, px),
    ``rfe_fx``, ``rfe_fy``, ``rfe`` (mean of the two; fractions).
    """
    K_gt = np.asarray(K_gt, dtype=np.float64)
    K_pred = np.asarray(K_pred, dtype=np.float64)
    n = check_shape(K_gt, ("N", 3, 3), "ground-truth intrinsics")["N"]
    check_shape(K_pred, (n, 3, 3), "predicted intrinsics")
    fx, fy = K_gt[:, 0, 0], K_gt[:, 1, 1]
    afe_fx = np.abs(K_pred[:, 0, 0] - fx)
    afe_fy = np.abs(K_pred[:, 1, 1] - fy)
    rfe_fx, rfe_fy = afe_fx / fx, afe_fy / fy
    return {"afe_fx_px": afe_fx, "afe_fy_px": afe_fy, "afe_px": 0.5 * (afe_fx + afe_fy),
            "rfe_fx": rfe_fx, "rfe_fy": rfe_fy, "rfe": 0.5 * (rfe_fx + rfe_fy)}


def rescale_intrinsics(K: np.ndarray, grid_size: tuple[int, int], image_size: tuple[int, int],
                       crop: tuple[float, float, float, float] | None = None) -> np.ndarray:
    """Intrinsics of a (cropped and) resized grid expressed at the original image.

    K: (..., 3, 3) float, pixels of the grid. grid_size: (w, h) of the grid.
    image_size: (W, H) of the image. crop: (x0, y0, cw, ch) in image pixels that the grid was
    resized from (default the whole image).
    Returns (..., 3, 3) float64. Pixel centres at integer coordinates (docs/design.md section 1):
    ``x = (x' + 0.5) cw / w - 0.5 + x0``, so ``fx = fx' cw / w`` and
    ``cx = (cx' + 0.5) cw / w - 0.5 + x0``.
    """
    w, h = grid_size
    W, H = image_size
    return GridMap.between((H, W), (h, w), crop).unscale_K(K)
