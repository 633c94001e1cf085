"""kernels.count_kernel: one frame's counts in one compiled pass equal the numpy counting
(a plain bincount confusion and metrics.coverage.add_points) exactly, ranges on every bin edge,
NaN and inf included."""
import numpy as np
import pytest

from vlrc_eval.metrics.coverage import (RANGE_BINS_M, add_counts, add_points, coverage_jsonable,
                                        empty_coverage)
from vlrc_eval.kernels.count_kernel import frame_counts


def _numpy_counts(gt, pred, missing, n_views, target_in, range_m, C, V):
    keep = ~missing
    confusion = np.bincount(gt[keep] * C + pred[keep], minlength=C * C).reshape(C, C)
    unseen = np.bincount(gt[missing], minlength=C)
    cov = empty_coverage(V, C)
    add_points(cov, gt, pred, np.where(missing, 0, n_views), n_views - int(target_in) == 0,
               range_m)
    return confusion, unseen, coverage_jsonable(cov)


@pytest.mark.parametrize("seed", range(6))
def test_counts_equal_numpy(seed):
    rng = np.random.default_rng(seed)
    C, V = (19, 10) if seed % 2 else (5, 3)
    n = int(rng.integers(0, 3000))
    gt = rng.integers(0, C, n)
    pred = rng.integers(0, C, n)
    missing = rng.random(n) < 0.1
    target_in = bool(seed % 3)
    n_views = rng.integers(0 if not target_in else 1, V + 1, n)
    range_m = rng.uniform(-5, 90, n)
    edges = [b[1] for b in RANGE_BINS_M] + [0.0, -0.0, np.nan, np.inf, -np.inf]
    pick = rng.random(n) < 0.2
    range_m[pick] = rng.choice(edges, int(pick.sum()))
    got = frame_counts(gt, pred, missing, n_views, target_in, range_m, C, V)
    confusion, unseen, ref = _numpy_counts(gt, pred, missing, n_views, target_in, range_m, C, V)
    assert np.array_equal(got.confusion, confusion)
    assert np.array_equal(got.unseen, unseen)
    cov = empty_coverage(V, C)
    add_counts(cov, got.views, got.target_only, got.by_range, got.by_views)
    assert coverage_jsonable(cov) == ref
    assert got.confusion.sum() + got.unseen.sum() == n


def test_bad_counts_refused():
    with pytest.raises(ValueError, match="class ids outside 0..2"):
        frame_counts(np.array([0, 3]), np.array([0, 1]), np.zeros(2, bool), np.ones(2),
                     True, np.ones(2), 3, 4)
    with pytest.raises(ValueError, match="pred has 1 entries for 2 points"):
        frame_counts(np.array([0, 1]), np.array([0]), np.zeros(2, bool), np.ones(2), True,
                     np.ones(2), 3, 4)
