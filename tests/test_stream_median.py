"""metrics.median.StreamMedian against np.median of the concatenated parts (bit for bit), and
depth --align-scope sequence through it."""
import numpy as np
import pytest

from _depth_data import make_frames, write_npy
from vlrc_eval.metrics import median as median_mod
from vlrc_eval.metrics.median import StreamMedian, key_value, order_key


def stream_median(parts, budget):
    m = StreamMedian(budget)
    while not m.done:
        m.start_pass()
        for p in parts[::-1] if m.passes % 2 else parts:  # any order, every pass
            m.add(p)
        m.finish_pass()
    return m.median, m.passes


def test_order_key_orders_like_floats():
    v = np.array([-np.inf, -3.5, -1e-300, -0.0, 0.0, 1e-300, 2.0, 2.0000000000000004, np.inf])
    keys = order_key(v)
    assert np.all(keys[1:] > keys[:-1])
    assert [key_value(k) for k in keys] == v.tolist()


@pytest.mark.parametrize("kind", range(5))
def test_equals_np_median_exactly(kind):
    rng = np.random.default_rng(kind)
    for trial in range(15):
        parts = []
        for _ in range(int(rng.integers(1, 6))):
            n = int(rng.integers(0, 300))
            if kind == 0:
                p = rng.lognormal(2, 1, n)
            elif kind == 1:  # KITTI-like PNG depths: few distinct values, many copies
                p = np.round(rng.uniform(1, 80, n) * 256) / 256
            elif kind == 2:
                p = rng.choice([1.5, 2.0, 2.0, 7.25], n)
            elif kind == 3:
                p = rng.normal(0, 1, n)
                p[: n // 5] = 0.0
            else:
                p = rng.normal(0, 1e-300, n)
                p[:3] = np.inf
            parts.append(p)
        values = np.concatenate(parts)
        for budget in (2, 9, 100, 10 ** 6):
            got, passes = stream_median(parts, budget)
            if values.size == 0:
                assert got is None
                continue
            assert got == float(np.median(values)), (trial, budget)
            assert passes <= 5
            if values.size <= budget:
                assert passes == 1


def test_nan_gives_nan_like_np_median():
    got, _ = stream_median([np.array([1.0, np.nan, 3.0]), np.arange(100.0)], 4)
    assert np.isnan(got)


def test_many_passes_hold_little():
    rng = np.random.default_rng(3)
    parts = [rng.lognormal(1, 0.5, 20_000) for _ in range(10)]
    got, passes = stream_median(parts, 1000)
    assert got == float(np.median(np.concatenate(parts)))
    assert 2 <= passes <= 5


def test_start_pass_after_done_is_refused():
    m = StreamMedian(10)
    m.start_pass()
    m.add(np.ones(3))
    m.finish_pass()
    with pytest.raises(RuntimeError, match="no pass is needed"):
        m.start_pass()


def test_depth_sequence_scope_median_is_exact_with_a_small_budget(tmp_path, monkeypatch):
    from vlrc_eval.protocols.depth import DepthConfig, DepthJob, _valid_mask, run

    for s in range(2):
        gts, preds = make_frames(n=4, seed=40 + s, sparse=0.6)
        write_npy(tmp_path / "gt" / f"s{s}", gts)
        write_npy(tmp_path / "pred" / f"s{s}", preds)
    cfg = DepthConfig.from_preset("kitti", align_scope="sequence")
    whole = run(DepthJob(tmp_path / "gt", tmp_path / "pred", cfg))
    monkeypatch.setattr(median_mod, "DEFAULT_BUDGET", 64)  # forces the histogram passes
    small = run(DepthJob(tmp_path / "gt", tmp_path / "pred", cfg))
    assert small.metrics == whole.metrics
    for s in range(2):  # the plain rule: np.median of every valid pixel, concatenated
        gts, preds = make_frames(n=4, seed=40 + s, sparse=0.6)
        masks = [_valid_mask(gt, cfg) for gt in gts]
        g = np.concatenate([gt[m].astype(np.float64) for gt, m in zip(gts, masks)])
        p = np.concatenate([pr.astype(np.float64)[m] for pr, m in zip(preds, masks)])
        assert g.size > 64
        assert small.state["sequences"][f"s{s}"]["scale"] == float(np.median(g)) / float(
            np.median(p))
