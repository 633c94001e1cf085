"""Depth metrics (docs/design.md section 6), as sums that merge exactly.

Formulas follow monodepth2's ``compute_errors`` (abs_rel, sq_rel, rmse, rmse_log, delta1..3)
plus log10 and the scale-invariant log error ``silog = sqrt(mean(d^2) - mean(d)^2)`` with
``d = log(pred) - log(gt)`` (the KITTI benchmark's SILog divided by 100, a plain number like
the others).

Arrays (all 1-D after masking):
gt: (M,) float64, metres, z-depth, only valid pixels (min < gt < max).
pred: (M,) float64, metres, z-depth after alignment and clipping, same pixels as gt.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

METRICS = ("abs_rel", "sq_rel", "rmse", "rmse_log", "log10", "silog",
           "delta1", "delta2", "delta3")
# lower is better for the errors, higher for the threshold accuracies
HIGHER_IS_BETTER = {"delta1", "delta2", "delta3"}
SUM_KEYS = ("n", "abs_rel", "sq_rel", "sq", "log_sq", "log10", "log_d", "delta1", "delta2",
            "delta3")


def error_sums(gt: np.ndarray, pred: np.ndarray) -> dict[str, float]:
    """Sums over pixels from which every metric follows.

    gt, pred: (M,) float, metres, both strictly positive.
    Returns a dict with keys SUM_KEYS: ``n`` pixel count, and sums of |g-p|/g, (g-p)^2/g,
    (g-p)^2, d^2, |log10 p - log10 g|, d, and counts of max(g/p, p/g) below 1.25^k.
    """
    gt = np.asarray(gt, dtype=np.float64)
    pred = np.asarray(pred, dtype=np.float64)
    diff = gt - pred
    log_d = np.log(pred) - np.log(gt)
    ratio = np.maximum(gt / pred, pred / gt)
    return {
        "n": float(gt.size),
        "abs_rel": float(np.sum(np.abs(diff) / gt)),
        "sq_rel": float(np.sum(diff * diff / gt)),
        "sq": float(np.sum(diff * diff)),
        "log_sq": float(np.sum(log_d * log_d)),
        "log10": float(np.sum(np.abs(log_d)) / math.log(10.0)),
        "log_d": float(np.sum(log_d)),
        "delta1": float(np.count_nonzero(ratio < 1.25)),
        "delta2": float(np.count_nonzero(ratio < 1.25 ** 2)),
        "delta3": float(np.count_nonzero(ratio < 1.25 ** 3)),
    }


def add_sums(sums: list[dict[str, float]]) -> dict[str, float]:
    """Elementwise sum of error_sums dicts, in the order given."""
    out = {k: 0.0 for k in SUM_KEYS}
    for s in sums:
        for k in SUM_KEYS:
            out[k] += s[k]
    return out


def metrics_from_sums(s: dict[str, float]) -> dict[str, float | None]:
    """The nine metrics from sums; every value None when there is no pixel."""
    n = s["n"]
    if n <= 0:
        return {k: None for k in METRICS}
    mean_d = s["log_d"] / n
    return {
        "abs_rel": s["abs_rel"] / n,
        "sq_rel": s["sq_rel"] / n,
        "rmse": math.sqrt(s["sq"] / n),
        "rmse_log": math.sqrt(s["log_sq"] / n),
        "log10": s["log10"] / n,
        "silog": math.sqrt(max(s["log_sq"] / n - mean_d * mean_d, 0.0)),
        "delta1": s["delta1"] / n,
        "delta2": s["delta2"] / n,
        "delta3": s["delta3"] / n,
    }


def mean_metrics(rows: list[dict[str, float | None]],
                 weights: list[float] | None = None) -> dict[str, float | None]:
    """(Weighted) mean of metric dicts, key by key, over the rows where the key is defined."""
    out: dict[str, float | None] = {}
    for key in METRICS:
        vals = [(r[key], 1.0 if weights is None else w)
                for r, w in zip(rows, weights or [1.0] * len(rows)) if r.get(key) is not None]
        total = sum(w for _, w in vals)
        out[key] = sum(v * w for v, w in vals) / total if vals and total > 0 else None
    return out


# --- alignment -------------------------------------------------------------------------

def median_scale(gt: np.ndarray, pred: np.ndarray) -> float:
    """monodepth2's per-image ratio median(gt) / median(pred). gt, pred: (M,) metres."""
    med_pred = float(np.median(pred))
    return float(np.median(gt)) / med_pred if med_pred > 0 else 1.0


def lsq_scale_stats(gt: np.ndarray, pred: np.ndarray) -> dict[str, float]:
    """Sufficient statistics of least squares ``s * pred + t ~ gt`` (add over frames)."""
    gt = np.asarray(gt, dtype=np.float64)
    pred = np.asarray(pred, dtype=np.float64)
    return {"n": float(gt.size), "p": float(pred.sum()), "g": float(gt.sum()),
            "pp": float(np.dot(pred, pred)), "pg": float(np.dot(pred, gt))}


def lsq_solve(stats: dict[str, float], shift: bool) -> tuple[float, float]:
    """Least-squares (scale, shift); shift 0 when ``shift`` is False. Degenerate -> (1, 0)."""
    if not shift:
        return (stats["pg"] / stats["pp"], 0.0) if stats["pp"] > 0 else (1.0, 0.0)
    n, p, g, pp, pg = stats["n"], stats["p"], stats["g"], stats["pp"], stats["pg"]
    det = n * pp - p * p
    if n < 2 or abs(det) <= 1e-12 * max(n * pp, 1e-300):
        return 1.0, 0.0
    scale = (n * pg - p * g) / det
    return scale, (g - scale * p) / n


# --- crops ---------------------------------------------------------------------------

@lru_cache(maxsize=16)
def crop_mask(height: int, width: int, crop: str) -> np.ndarray:
    """Boolean (H, W) mask of the evaluation crop.

    garg: monodepth2's KITTI crop, rows 0.40810811 H .. 0.99189189 H, cols 0.03594771 W ..
    0.96405229 W (int32 truncation, as in monodepth2).
    eigen: rows 0.3324324 H .. 0.91351351 H, same columns (KITTI Eigen crop).
    nyu: rows 45:471, cols 41:601 on the 480x640 NYUv2 grid (scaled to other sizes).
    none: everything.
    """
    mask = np.zeros((height, width), dtype=bool)
    if crop == "none":
        mask[:] = True
    elif crop in ("garg", "eigen"):
        rows = (0.40810811, 0.99189189) if crop == "garg" else (0.3324324, 0.91351351)
        box = np.array([rows[0] * height, rows[1] * height, 0.03594771 * width,
                        0.96405229 * width]).astype(np.int32)
        mask[box[0]:box[1], box[2]:box[3]] = True
    elif crop == "nyu":
        r0, r1 = round(45 * height / 480), round(471 * height / 480)
        c0, c1 = round(41 * width / 640), round(601 * width / 640)
        mask[r0:r1, c0:c1] = True
    else:
        raise ValueError(f"unknown crop {crop!r}")
    mask.flags.writeable = False  # cached: shared between calls
    return mask
