"""The compiled kernels of ``vlrc-eval consistency`` against the numpy versions they are written
after, on random data and on the synthetic street: kernels.photometric_kernel against
metrics.consistency.photometric_error (bit for bit with box3), kernels.feature_kernel against
metrics.consistency.sampled_cosine_error (the same float32 samples; the cosine in float64, so to
numpy's float32 rounding, and to 1e-12 against a float64 cosine of numpy's samples); and the
protocol's kernels together against the frozen pre-speed-up implementation
(benchmarks/_consistency_reference.py) to 1e-6."""
import sys
from pathlib import Path

import numpy as np
import pytest

from _consistency_scenes import H, K, W, street
from vlrc_eval.errors import ShapeError
from vlrc_eval.geometry.lifting import FeatureMap, ViewGeometry
from vlrc_eval.geometry.pinhole import GridMap
from vlrc_eval.geometry.warping import TargetGrid
from vlrc_eval.metrics import consistency as cm
from vlrc_eval.kernels.feature_kernel import sampled_cosine_error
from vlrc_eval.kernels.threaded import box_filter3, sparse_rows_sum
from vlrc_eval.kernels.photometric_kernel import photometric_error

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import _consistency_reference as reference  # noqa: E402


def random_case(rng, hg, wg, h, w, channels=3):
    """Target (hg, wg[, C]) and its box3 means, a source (h, w[, C]), source pixels that fall
    inside, on and beyond the border, NaN and infinite ones, and holes of invalid depth."""
    shape_t = (hg, wg) if channels is None else (hg, wg, channels)
    shape_s = (h, w) if channels is None else (h, w, channels)
    it = rng.uniform(0, 1, shape_t)
    img = rng.uniform(0, 1, shape_s)
    u = rng.uniform(-3, w + 2, hg * wg)
    v = rng.uniform(-3, h + 2, hg * wg)
    u[rng.random(u.size) < 0.05] = np.nan
    v[rng.random(v.size) < 0.02] = np.inf
    u[:5] = np.arange(5)  # integer pixels, corners: weights 0 and 1
    v[:5] = [0, h - 1, h - 1, 0, h - 1]
    ok = rng.random((hg, wg)) > 0.1
    return it, cm.box3(it), cm.box3(it * it), img, u, v, ok


@pytest.mark.parametrize("hg, wg, h, w, channels", [(37, 53, 29, 61, 3), (3, 3, 5, 4, 3),
                                                     (40, 7, 40, 7, 1), (33, 20, 12, 30, None)])
@pytest.mark.parametrize("threads", [1, 2, 3])
def test_kernel_equals_numpy_bitwise_on_random_data(hg, wg, h, w, channels, threads):
    rng = np.random.default_rng(hg * wg + (channels or 0))
    it, mean, sq, img, u, v, ok = random_case(rng, hg, wg, h, w, channels)
    for alpha in (0.85, 0.0, 1.0):
        plain = cm.photometric_error(it, mean, sq, img, u, v, ok, alpha)
        fast = photometric_error(it, mean, sq, img, u, v, ok, alpha, threads=threads)
        assert fast.shape == (hg, wg) and fast.dtype == np.float64
        assert np.isfinite(fast).all()
        np.testing.assert_array_equal(fast, plain)


def test_kernel_bands_split_many_rows_the_same():
    """Enough rows for several bands of MIN_ROWS_PER_THREAD: every count gives one map."""
    rng = np.random.default_rng(5)
    args = random_case(rng, 200, 31, 150, 40)
    maps = [photometric_error(*args, threads=n) for n in (1, 2, 3, 6)]
    for m in maps[1:]:
        np.testing.assert_array_equal(m, maps[0])
    np.testing.assert_array_equal(maps[0], cm.photometric_error(*args))


def test_kernel_error_map_against_a_pixel_loop():
    """An independent check of the kernel's formula: bilinear sample, SSIM on 3x3 windows
    (edge repeated), monodepth2's error, written pixel by pixel."""
    rng = np.random.default_rng(2)
    it, mean, sq, img, u, v, ok = random_case(rng, 6, 7, 5, 9)
    fast = photometric_error(it, mean, sq, img, u, v, ok, 0.85)
    h, w = img.shape[:2]
    b = np.zeros_like(it)
    for k in range(u.size):
        y, x = divmod(k, 7)
        if not ok[y, x]:
            b[y, x] = it[y, x]
        elif np.isfinite(u[k] + v[k]):
            xc, yc = min(max(u[k], 0), w - 1), min(max(v[k], 0), h - 1)
            x0, y0 = int(np.floor(xc)), int(np.floor(yc))
            x1, y1 = min(x0 + 1, w - 1), min(y0 + 1, h - 1)
            fx, fy = xc - x0, yc - y0
            b[y, x] = ((1 - fx) * (1 - fy) * img[y0, x0] + fx * (1 - fy) * img[y0, x1]
                       + (1 - fx) * fy * img[y1, x0] + fx * fy * img[y1, x1])
    for y in range(6):
        for x in range(7):
            rows = [min(max(r, 0), 5) for r in (y - 1, y, y + 1)]
            cols = [min(max(c, 0), 6) for c in (x - 1, x, x + 1)]
            pa = it[np.ix_(rows, cols)].reshape(9, 3)
            pb = b[np.ix_(rows, cols)].reshape(9, 3)
            ma, mb = pa.mean(0), pb.mean(0)
            cov = ((pa - ma) * (pb - mb)).mean(0)
            ssim = ((2 * ma * mb + 1e-4) * (2 * cov + 9e-4)) / (
                (ma ** 2 + mb ** 2 + 1e-4) * (pa.var(0) + pb.var(0) + 9e-4))
            err = 0.85 * np.clip((1 - ssim) / 2, 0, 1) + 0.15 * np.abs(it[y, x] - b[y, x])
            assert fast[y, x] == pytest.approx(err.mean(), abs=1e-12)


def test_kernel_refuses_shapes_that_do_not_fit():
    rng = np.random.default_rng(0)
    it, mean, sq, img, u, v, ok = random_case(rng, 8, 9, 10, 11)
    with pytest.raises(ShapeError, match="a target image, its box means and ok_depth"):
        photometric_error(it, mean, sq, img, u[:-1], v, ok)
    with pytest.raises(ShapeError, match="a source image of as many channels"):
        photometric_error(it, mean, sq, img[..., :2], u, v, ok)
    with pytest.raises(ShapeError, match="Hg, Wg >= 3"):
        photometric_error(it[:2], mean[:2], sq[:2], img, u[:18], v[:18], ok[:2])


@pytest.fixture(scope="module")
def scene():
    return street(4)


def noisy_pair(scene, t, s, seed=0):
    rng = np.random.default_rng(seed)
    depth = scene.depths[t].copy()
    depth[10:14, 20:30] = 0.0
    depth[30, 5] = np.nan
    T_s = scene.poses[s].copy()
    T_s[:3, 3] += rng.normal(0, 0.05, 3)
    return (ViewGeometry(T_world_cam=scene.poses[t], K=K, depth=depth, image_hw=(H, W)),
            ViewGeometry(T_world_cam=T_s, K=K, depth=scene.depths[s], image_hw=(H, W)))


@pytest.mark.parametrize("stride", [1, 2])
def test_kernel_in_score_pair_gives_the_numpy_sums(scene, stride):
    """On the street scene: with box3 the sums are bit for bit numpy's; with the protocol's
    kernels (OpenCV's box filter for the target's half) they agree to float rounding."""
    target, source = noisy_pair(scene, 1, 3)
    kw = dict(stride=stride, image_t=scene.rgb01(1), image_s=scene.rgb01(3))
    plain = cm.score_pair(target, source, **kw)
    fast = cm.score_pair(target, source, photo_error=photometric_error, **kw)
    assert fast == plain
    assert plain["photo_n"] > 0
    opencv = cm.score_pair(target, source, box=box_filter3, photo_error=photometric_error, **kw)
    assert opencv["photo_sum"] == pytest.approx(plain["photo_sum"], rel=1e-12)
    assert opencv["photo_n"] == plain["photo_n"]


def test_protocol_kernels_equal_the_frozen_reference(scene):
    """The kernels ``vlrc-eval consistency`` passes against the implementation before the
    speed-ups (benchmarks/_consistency_reference.py): scores equal to 1e-6, on a window."""
    feats = scene.feats()
    views = scene.views()
    prepared = cm.prepare_target(views[1], 1, scene.rgb01(1), feats[1], box=box_filter3)
    sources = [0, 2, 3]
    outs = cm.score_sources(views[1], [views[s] for s in sources], prepared=prepared,
                            images_s=[scene.rgb01(s) for s in sources],
                            features_s=[feats[s] for s in sources], rows_sum=sparse_rows_sum,
                            box=box_filter3, photo_error=photometric_error,
                            feature_error=sampled_cosine_error)
    ref_prepared = reference.prepare_target(views[1], 1, scene.rgb01(1), feats[1])
    for s, out in zip(sources, outs):
        ref = reference.score_pair(views[1], views[s], prepared=ref_prepared,
                                   image_s=scene.rgb01(s), features_s=feats[s])
        assert out["n_valid"] == ref["n_valid"] and out["photo_n"] == ref["photo_n"] > 0
        assert out["vlrc_n"] == ref["vlrc_n"] > 0
        got, want = cm.scores_from_sums(out), reference.scores_from_sums(ref)
        for key in ("vlrc", "photometric"):
            assert got[key] == pytest.approx(want[key], abs=1e-6), (s, key)


# --- the feature score ------------------------------------------------------------------------
def feature_case(rng, labels: bool, dim=6):
    """A target map on a (7, 11) grid for a 30 x 45 image and a source map on (9, 13) (dense,
    with a zero and a non-finite vector, or label maps with zero rows), the taps of a stride-2 grid of a 20 x 33 depth map, pixels and source
    image pixels inside, on and beyond the border and NaN."""
    image_hw = (30, 45)
    dense = rng.standard_normal((7, 11, dim)).astype(np.float32)
    dense[0, 0] = 0.0  # a zero-norm target vector
    dense[3, 4, 0] = np.nan  # a non-finite one
    fmap_t = FeatureMap.from_dense(dense, image_hw)
    if labels:  # maps with a cell -> row lookup; ids >= dim abstain: zero rows
        fmap_t = FeatureMap.from_labels(rng.integers(0, dim + 2, (7, 11)), dim, image_hw)
        fmap_s = FeatureMap.from_labels(rng.integers(0, dim + 2, (9, 13)), dim, image_hw)
    else:
        fmap_s = FeatureMap.from_dense(rng.standard_normal((9, 13, dim)).astype(np.float32),
                                       image_hw)
    grid = TargetGrid.of((20, 33), GridMap.between(image_hw, (20, 33)), stride=2)
    taps = cm.GridTaps.of(fmap_t, grid)
    n_grid = grid.shape[0] * grid.shape[1]
    idx = np.sort(rng.choice(n_grid, n_grid * 2 // 3, replace=False))
    u = rng.uniform(-3, 47, idx.size)
    v = rng.uniform(-3, 32, idx.size)
    u[:4] = [0, 44, 0, 44]  # corners: weights 0 and 1
    v[:4] = [0, 0, 29, 29]
    u[rng.random(idx.size) < 0.05] = np.nan
    return fmap_t, taps, fmap_s, idx, u, v


def float64_cosine(fmap_t, taps, fmap_s, idx, u, v):
    """1 - cos in float64 of numpy's float32 samples (the sparse product of the taps)."""
    f_t = sparse_rows_sum(fmap_t.table, *taps.at(idx)).astype(np.float64)
    f_s = sparse_rows_sum(fmap_s.table, *cm.feature_taps(fmap_s, u, v)).astype(np.float64)
    with np.errstate(invalid="ignore"):
        na, nb = np.sqrt((f_t * f_t).sum(1)), np.sqrt((f_s * f_s).sum(1))
        ok = (na > 0) & (nb > 0) & np.isfinite(na) & np.isfinite(nb)
        cos = (f_t * f_s).sum(1) / np.where(ok, na * nb, 1.0)
    return np.where(ok, 1 - np.clip(cos, -1, 1), 0.0), ok


@pytest.mark.parametrize("labels", [False, True])
@pytest.mark.parametrize("dim", [6, 64, 3])
def test_feature_kernel_against_numpy_on_random_maps(labels, dim):
    rng = np.random.default_rng(dim + labels)
    case = feature_case(rng, labels, dim)
    err, ok = sampled_cosine_error(*case)
    assert err.dtype == np.float64 and ok.dtype == bool and err.shape == ok.shape == (
        case[3].size,)
    plain_err, plain_ok = cm.sampled_cosine_error(*case, rows_sum=sparse_rows_sum)
    ref_err, ref_ok = float64_cosine(*case)
    np.testing.assert_array_equal(ok, plain_ok)
    np.testing.assert_array_equal(ok, ref_ok)
    assert 0 < ok.sum() < ok.size  # zero-norm and non-finite vectors are refused
    assert np.all(err[~ok] == 0)
    np.testing.assert_allclose(err, ref_err, rtol=0, atol=1e-12)
    np.testing.assert_allclose(err, plain_err, rtol=0, atol=2e-6)  # numpy's float32 cosine
    # numpy's default gather kernel gives the same samples
    np.testing.assert_allclose(cm.sampled_cosine_error(*case)[0], plain_err, rtol=0, atol=2e-6)
    for threads in (2, 3):
        many = sampled_cosine_error(*case, threads=threads)
        np.testing.assert_array_equal(many[0], err)
        np.testing.assert_array_equal(many[1], ok)


def test_feature_kernel_threads_split_many_pixels_the_same():
    rng = np.random.default_rng(3)
    fmap_t, taps, fmap_s, _, _, _ = feature_case(rng, False, 8)
    n = 3 * 4096 + 17  # several parts of MIN_PIXELS_PER_THREAD
    idx = rng.integers(0, 10 * 17, n)
    u, v = rng.uniform(0, 44, n), rng.uniform(0, 29, n)
    one = sampled_cosine_error(fmap_t, taps, fmap_s, idx, u, v, threads=1)
    for threads in (2, 4):
        many = sampled_cosine_error(fmap_t, taps, fmap_s, idx, u, v, threads=threads)
        np.testing.assert_array_equal(many[0], one[0])
    np.testing.assert_allclose(one[0], float64_cosine(fmap_t, taps, fmap_s, idx, u, v)[0],
                               rtol=0, atol=1e-12)
    empty = sampled_cosine_error(fmap_t, taps, fmap_s, idx[:0], u[:0], v[:0])
    assert empty[0].shape == empty[1].shape == (0,)


def test_feature_inputs_that_do_not_fit_are_refused():
    rng = np.random.default_rng(1)
    fmap_t, taps, fmap_s, idx, u, v = feature_case(rng, False)
    for kernel in (sampled_cosine_error, cm.sampled_cosine_error):
        with pytest.raises(ShapeError, match="pixel indices 0..170 on a grid of 170"):
            kernel(fmap_t, taps, fmap_s, np.r_[0, 170], u[:2], v[:2])
        with pytest.raises(ShapeError, match="2 pixels, 3 u and 2 v"):
            kernel(fmap_t, taps, fmap_s, idx[:2], u[:3], v[:2])
        narrow = FeatureMap.from_dense(np.zeros((9, 13, 5), np.float32), (30, 45))
        with pytest.raises(ShapeError, match="tables"):
            kernel(fmap_t, taps, narrow, idx, u, v)
        short = FeatureMap(table=fmap_s.table[:-1], grid_hw=fmap_s.grid_hw,
                           to_grid=fmap_s.to_grid)
        with pytest.raises(ShapeError, match="reading rows of a table of 116"):
            kernel(fmap_t, taps, short, idx, u, v)


@pytest.mark.parametrize("stride", [1, 3])
def test_feature_kernel_in_score_pair_gives_the_numpy_sums(scene, stride):
    """On the street scene, one pair and a window: the kernel's sums against the numpy path's
    (target samples shared across sources, chunk by chunk): the same pixel counts, sums to
    float32 rounding."""
    feats = scene.feats()
    target, source = noisy_pair(scene, 1, 3)
    kw = dict(stride=stride, features_t=feats[1], features_s=feats[3])
    plain = cm.score_pair(target, source, rows_sum=sparse_rows_sum, **kw)
    fast = cm.score_pair(target, source, feature_error=sampled_cosine_error, **kw)
    assert fast["vlrc_n"] == plain["vlrc_n"] > 0
    assert fast["vlrc_sum"] == pytest.approx(plain["vlrc_sum"], rel=1e-6)
    views = scene.views()
    prepared = cm.prepare_target(views[2], stride, features_t=feats[2])
    many = [cm.score_sources(views[2], [views[s] for s in (0, 1, 3)], prepared=prepared,
                             features_s=[feats[s] for s in (0, 1, 3)], feature_error=kernel)
            for kernel in (None, sampled_cosine_error)]
    for a, b in zip(*many):
        assert b["vlrc_n"] == a["vlrc_n"] > 0
        assert b["vlrc_sum"] == pytest.approx(a["vlrc_sum"], rel=1e-6)
