"""protocols.photometric_kernel (compiled) against metrics.consistency.photometric_error (numpy,
the reference it is written after): bit for bit with box3, on random data and on the synthetic
street; and the protocol's kernels against the frozen pre-speed-up implementation
(benchmarks/_consistency_reference.py) to 1e-6."""
import sys
from pathlib import Path

import numpy as np
import pytest

from _consistency_scenes import H, K, W, street
from vlrc_eval.errors import ShapeError
from vlrc_eval.geometry.lifting import ViewGeometry
from vlrc_eval.metrics import consistency as cm
from vlrc_eval.protocols.kernels import box_filter3, sparse_rows_sum
from vlrc_eval.protocols.photometric_kernel import photometric_error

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
                            box=box_filter3, photo_error=photometric_error)
    ref_prepared = reference.prepare_target(views[1], 1, scene.rgb01(1), feats[1])
    for s, out in zip(sources, outs):
        ref = reference.score_pair(views[1], views[s], prepared=ref_prepared,
                                   image_s=scene.rgb01(s), features_s=feats[s])
        assert out["n_valid"] == ref["n_valid"] and out["photo_n"] == ref["photo_n"] > 0
        got, want = cm.scores_from_sums(out), reference.scores_from_sums(ref)
        for key in ("vlrc", "photometric"):
            assert got[key] == pytest.approx(want[key], abs=1e-6), (s, key)
