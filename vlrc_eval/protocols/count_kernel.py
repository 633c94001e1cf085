"""What ``kitti-seg`` counts per target frame (``seg_scoring.SegTally.add``) in one compiled
pass over the points (numba): the confusion, the unlabelled points per class and the coverage
counts of ``metrics.coverage.add_points``. Integer counts, so they equal the numpy functions
exactly (``Tally.add`` and ``add_points`` stay the reference; tests/test_count_kernel.py).

numba is imported on the first call only.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np


@dataclass
class FrameCounts:
    """Counts of N points of one frame (C classes, a window of V views).

    confusion: (C, C) int64 ground truth x prediction of the labelled points.
    unseen: (C,) int64 ground-truth points per class without a label.
    views: (V + 1,) int64 points per number of views that counted (0 for unlabelled ones).
    target_only: points no view but the target saw (counted over all points).
    by_range, by_views: (K, C, C) / (L, C, C) int64 confusions per bin of
        ``metrics.coverage.RANGE_BINS_M`` / ``VIEW_BINS`` (labelled points only).
    """

    confusion: np.ndarray
    unseen: np.ndarray
    views: np.ndarray
    target_only: int
    by_range: np.ndarray
    by_views: np.ndarray


@lru_cache(maxsize=1)
def _compiled():
    import numba

    @numba.njit(cache=True, nogil=True, boundscheck=False, error_model="numpy")
    def count(gt, pred, missing, n_views, target_in, range_m, range_lowers, range_upper,
              view_lowers, view_upper, confusion, unseen, views, by_range,
              by_views):  # pragma: no cover (compiled)
        K = range_lowers.shape[0]
        L = view_lowers.shape[0]
        hist = views.shape[0]
        target_only = 0
        for i in range(gt.shape[0]):
            g = gt[i]
            p = pred[i]
            if n_views[i] - target_in == 0:
                target_only += 1
            if missing[i]:
                unseen[g] += 1
                if hist > 0:
                    views[0] += 1
                continue
            confusion[g, p] += 1
            nv = n_views[i]
            if 0 <= nv < hist:
                views[nv] += 1
            if nv <= 0:
                continue
            r = range_m[i]
            if r >= range_lowers[0] and r < range_upper:
                k = 0  # the bin: how many lower edges past the first r reaches (no branches:
                for e in range(1, K):  # the range of neighbouring points jumps between bins)
                    k += np.int64(r >= range_lowers[e])
                by_range[k, g, p] += 1
            if nv >= view_lowers[0] and nv <= view_upper:
                k = 0
                for e in range(1, L):
                    k += np.int64(nv >= view_lowers[e])
                by_views[k, g, p] += 1
        return target_only

    return count


def frame_counts(gt: np.ndarray, pred: np.ndarray, missing: np.ndarray, n_views: np.ndarray,
                 target_in: bool, range_m: np.ndarray, C: int, max_views: int) -> FrameCounts:
    """The counts of one frame's N points: gt, pred (N,) int class ids 0..C-1; missing (N,)
    bool points without a label; n_views (N,) int views that counted; target_in: the target
    view counted; range_m (N,) float metres, the LiDAR depth; max_views: the window size V."""
    from ..metrics.coverage import RANGE_BINS_M, VIEW_BINS

    gt = np.ascontiguousarray(gt, dtype=np.int64)
    pred = np.ascontiguousarray(pred, dtype=np.int64)
    n = len(gt)
    for name, a in (("pred", pred), ("missing", missing), ("n_views", n_views),
                    ("range_m", range_m)):
        if len(a) != n:
            raise ValueError(f"{name} has {len(a)} entries for {n} points")
    if n and (gt.min() < 0 or gt.max() >= C or pred.min() < 0 or pred.max() >= C):
        raise ValueError(f"class ids outside 0..{C - 1}")
    confusion = np.zeros((C, C), np.int64)
    unseen = np.zeros(C, np.int64)
    views = np.zeros(max_views + 1, np.int64)
    by_range = np.zeros((len(RANGE_BINS_M), C, C), np.int64)
    by_views = np.zeros((len(VIEW_BINS), C, C), np.int64)
    target_only = _compiled()(
        gt, pred, np.ascontiguousarray(missing, dtype=np.bool_),
        np.ascontiguousarray(n_views, dtype=np.int64), int(bool(target_in)),
        np.ascontiguousarray(range_m, dtype=np.float64),
        np.array([b[1] for b in RANGE_BINS_M], np.float64), float(RANGE_BINS_M[-1][2]),
        np.array([b[1] for b in VIEW_BINS], np.float64), float(VIEW_BINS[-1][2]),
        confusion, unseen, views, by_range, by_views)
    return FrameCounts(confusion, unseen, views, int(target_only), by_range, by_views)
