"""Coverage of a fused segmentation: how many views saw each scored point, and the confusion
by LiDAR range and by view count (docs/kitti-seg.md, "Coverage"). Numpy only.

Everything is a count, so shards merge by adding (:func:`merge_coverage`):

- ``views``: (V + 1,) int64 histogram, entry k = scored points that k views counted for;
- ``target_only``: points no view but the target saw (no other window view counted);
- ``by_range``: bin name -> (C, C) int64 confusion of the points whose LiDAR depth falls in the
  bin (:data:`RANGE_BINS_M`, metres, lower edge inclusive);
- ``by_views``: bin name -> (C, C) int64 confusion by the number of views that counted
  (:data:`VIEW_BINS`). Points no view counted (possible when the target is left out) are in
  ``views[0]`` and in no confusion matrix.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from .confusion import add_confusions, segmentation_scores

# (name, lower, upper) in metres: lower <= range < upper
RANGE_BINS_M = (("0-10 m", 0.0, 10.0), ("10-20 m", 10.0, 20.0), ("20-40 m", 20.0, 40.0),
                (">40 m", 40.0, np.inf))
# (name, lowest, highest) number of views that counted
VIEW_BINS = (("1", 1, 1), ("2-4", 2, 4), ("5-9", 5, 9), ("10+", 10, np.inf))


def empty_coverage(max_views: int, num_classes: int) -> dict:
    """Zero counts for windows of up to ``max_views`` views and C = ``num_classes``."""
    zero = np.zeros((num_classes, num_classes), np.int64)
    return {"views": np.zeros(max_views + 1, np.int64), "target_only": 0,
            "by_range": {name: zero.copy() for name, _, _ in RANGE_BINS_M},
            "by_views": {name: zero.copy() for name, _, _ in VIEW_BINS}}


def _confusion(gt: np.ndarray, pred: np.ndarray, C: int) -> np.ndarray:
    return np.bincount(gt * C + pred, minlength=C * C).reshape(C, C).astype(np.int64)


def add_points(cov: dict, gt: np.ndarray, pred: np.ndarray, n_views: np.ndarray,
               target_only: np.ndarray, range_m: np.ndarray) -> None:
    """Count N scored points into ``cov`` (in place).

    gt, pred: (N,) int64 class ids 0..C-1. n_views: (N,) int views that counted (0 = none).
    target_only: (N,) bool, no view but the target saw the point. range_m: (N,) float, metres,
    the LiDAR depth of the point.
    """
    C = next(iter(cov["by_range"].values())).shape[0]
    add_counts(cov, *point_counts(gt, pred, n_views, target_only, range_m, C,
                                  len(cov["views"])))


def point_counts(gt: np.ndarray, pred: np.ndarray, n_views: np.ndarray,
                 target_only: np.ndarray, range_m: np.ndarray, C: int, width: int):
    """The counts :func:`add_points` adds (arguments as there; ``width`` = V + 1 entries of
    the view histogram): views (width,) int64, target_only int, by_range (K, C, C) and
    by_views (L, C, C) int64 confusions per bin of :data:`RANGE_BINS_M` / :data:`VIEW_BINS`.
    The plain per-bin reference of ``kernels/count_kernel.py``, which ``kitti-seg`` runs."""
    gt = np.asarray(gt, np.int64)
    pred = np.asarray(pred, np.int64)
    n_views = np.asarray(n_views, np.int64)
    views = np.bincount(n_views, minlength=width)[:width].astype(np.int64)
    seen = n_views > 0
    with np.errstate(invalid="ignore"):
        by_range = [_confusion(gt[m], pred[m], C) for m in
                    (seen & (range_m >= lo) & (range_m < hi) for _, lo, hi in RANGE_BINS_M)]
    by_views = [_confusion(gt[m], pred[m], C) for m in
                ((n_views >= lo) & (n_views <= hi) for _, lo, hi in VIEW_BINS)]
    return (views, int(np.count_nonzero(target_only)), np.stack(by_range), np.stack(by_views))


def add_counts(cov: dict, views: np.ndarray, target_only: int, by_range: np.ndarray,
               by_views: np.ndarray) -> None:
    """Add the counts of :func:`point_counts` (or their compiled twin) to ``cov`` in place."""
    cov["views"] += views
    cov["target_only"] += int(target_only)
    for (name, _, _), cm in zip(RANGE_BINS_M, by_range):
        cov["by_range"][name] += cm
    for (name, _, _), cm in zip(VIEW_BINS, by_views):
        cov["by_views"][name] += cm


def coverage_jsonable(cov: dict) -> dict:
    return {"views": np.asarray(cov["views"]).astype(int).tolist(),
            "target_only": int(cov["target_only"]),
            "by_range": {k: np.asarray(v).tolist() for k, v in cov["by_range"].items()},
            "by_views": {k: np.asarray(v).tolist() for k, v in cov["by_views"].items()}}


def merge_coverage(parts: Sequence[dict]) -> dict:
    """The sum of coverage counts (JSON form in, JSON form out)."""
    views = [np.asarray(p["views"], np.int64) for p in parts]
    width = max(len(v) for v in views)
    total = np.zeros(width, np.int64)
    for v in views:
        total[:len(v)] += v
    return {"views": total.tolist(), "target_only": int(sum(int(p["target_only"]) for p in parts)),
            "by_range": {k: add_confusions([p["by_range"][k] for p in parts]).tolist()
                         for k in parts[0]["by_range"]},
            "by_views": {k: add_confusions([p["by_views"][k] for p in parts]).tolist()
                         for k in parts[0]["by_views"]}}


def coverage_metrics(cov: dict, scored: Sequence[int] | None = None) -> dict:
    """What a result reports: the histogram, the share seen by the target alone, and mIoU /
    mAcc / overall accuracy / points per range bin and per view-count bin."""
    views = np.asarray(cov["views"], np.int64)
    total = int(views.sum())
    return {"views_histogram": views.tolist(),
            "target_only": int(cov["target_only"]),
            "target_only_share": float(cov["target_only"] / total) if total else None,
            "unseen": int(views[0]) if len(views) else 0,
            "by_range": {k: segmentation_scores(np.asarray(v, np.int64), scored)
                         for k, v in cov["by_range"].items()},
            "by_views": {k: segmentation_scores(np.asarray(v, np.int64), scored)
                         for k, v in cov["by_views"].items()}}
