"""metrics.consistency and geometry.warping against plain loops, scikit-image and golden warps."""
import numpy as np
import pytest

from _consistency_scenes import H, K, W, pose, street
from vlrc_eval.errors import ShapeError
from vlrc_eval.geometry.lifting import FeatureMap, ViewGeometry
from vlrc_eval.geometry.pinhole import GridMap
from vlrc_eval.geometry.warping import TargetGrid, relative_pose, warp_pixels
from vlrc_eval.metrics.consistency import (add_sums, cosine_error, photometric_map, score_pair,
                                           scores_from_sums, ssim_map)


# --- plain reference implementation, written out pixel by pixel ------------------------------
def ref_bilinear(grid, x, y):
    """grid (h, w, C); x, y map pixels; border clamp."""
    h, w = grid.shape[:2]
    x = min(max(x, 0.0), w - 1.0)
    y = min(max(y, 0.0), h - 1.0)
    x0, y0 = int(np.floor(x)), int(np.floor(y))
    x1, y1 = min(x0 + 1, w - 1), min(y0 + 1, h - 1)
    fx, fy = x - x0, y - y0
    return ((1 - fx) * (1 - fy) * grid[y0, x0] + fx * (1 - fy) * grid[y0, x1]
            + (1 - fx) * fy * grid[y1, x0] + fx * fy * grid[y1, x1])


def ref_ssim(a, b):
    """3x3 windows, symmetric padding, population covariance; per channel."""
    Hh, Ww, C = a.shape
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    out = np.zeros_like(a)

    def idx(i, n):
        return -i - 1 if i < 0 else (2 * n - i - 1 if i >= n else i)

    for r in range(Hh):
        for c in range(Ww):
            pa = np.array([[a[idx(r + dr, Hh), idx(c + dc, Ww)] for dc in (-1, 0, 1)]
                           for dr in (-1, 0, 1)]).reshape(9, C)
            pb = np.array([[b[idx(r + dr, Hh), idx(c + dc, Ww)] for dc in (-1, 0, 1)]
                           for dr in (-1, 0, 1)]).reshape(9, C)
            ma, mb = pa.mean(0), pb.mean(0)
            va, vb = pa.var(0), pb.var(0)
            cov = ((pa - ma) * (pb - mb)).mean(0)
            out[r, c] = ((2 * ma * mb + c1) * (2 * cov + c2)) / (
                (ma ** 2 + mb ** 2 + c1) * (va + vb + c2))
    return out


def ref_depth(depth, x, y):
    """Bilinear depth with border clamp; None unless every tap of weight > 0 is valid."""
    h, w = depth.shape
    x = min(max(x, 0.0), w - 1.0)
    y = min(max(y, 0.0), h - 1.0)
    x0, y0 = int(np.floor(x)), int(np.floor(y))
    x1, y1 = min(x0 + 1, w - 1), min(y0 + 1, h - 1)
    fx, fy = x - x0, y - y0
    total = 0.0
    for (r, c), wgt in (((y0, x0), (1 - fx) * (1 - fy)), ((y0, x1), fx * (1 - fy)),
                        ((y1, x0), (1 - fx) * fy), ((y1, x1), fx * fy)):
        if wgt > 0:
            if not (np.isfinite(depth[r, c]) and depth[r, c] > 0):
                return None
            total += wgt * depth[r, c]
    return total


def ref_score(depth_t, K_t, T_t, K_s, T_s, img_t, img_s, feat_t, feat_s, stride=1,
              depth_s=None):
    """(vlrc mean, photometric mean, n, geometric mean) by loops; images (H, W, 3) in [0, 1],
    feats (h, w, D)."""
    h, w = feat_t.shape[:2]
    Kinv = np.linalg.inv(K_t)
    T_s_inv = np.linalg.inv(T_s)
    rows = list(range(0, depth_t.shape[0], stride))
    cols = list(range(0, depth_t.shape[1], stride))
    warped = np.zeros((len(rows), len(cols), 3))
    target = np.zeros((len(rows), len(cols), 3))
    valid = np.zeros((len(rows), len(cols)), bool)
    cos_err = np.zeros((len(rows), len(cols)))
    geo = []
    for i, r in enumerate(rows):
        for j, c in enumerate(cols):
            target[i, j] = img_t[r, c]
            d = float(depth_t[r, c])
            X = d * (Kinv @ np.array([c, r, 1.0]))
            Xw = T_t[:3, :3] @ X + T_t[:3, 3]
            Xs = T_s_inv[:3, :3] @ Xw + T_s_inv[:3, 3]
            z = Xs[2]
            with np.errstate(divide="ignore", invalid="ignore"):
                u = (K_s[0, 0] * Xs[0] + K_s[0, 1] * Xs[1]) / z + K_s[0, 2]
                v = K_s[1, 1] * Xs[1] / z + K_s[1, 2]
            if not (np.isfinite(d) and d > 0):
                warped[i, j] = img_t[r, c]  # no depth: the target's own value
            elif np.isfinite(u) and np.isfinite(v):
                warped[i, j] = ref_bilinear(img_s, u, v)
            ok = np.isfinite(d) and d > 0 and z > 0 and 0 <= u <= W - 1 and 0 <= v <= H - 1
            if not ok:
                continue
            valid[i, j] = True
            ft = ref_bilinear(feat_t, (c + 0.5) * w / W - 0.5, (r + 0.5) * h / H - 0.5)
            fs = ref_bilinear(feat_s, (u + 0.5) * w / W - 0.5, (v + 0.5) * h / H - 0.5)
            cos_err[i, j] = 1 - ft @ fs / (np.linalg.norm(ft) * np.linalg.norm(fs))
            if depth_s is not None:
                ds = ref_depth(depth_s, u, v)
                if ds is not None:
                    geo.append(min(abs(z - ds) / ds, 1.0))
    dssim = np.clip((1 - ref_ssim(target, warped)) / 2, 0, 1)
    photo = (0.85 * dssim + 0.15 * np.abs(target - warped)).mean(axis=2)
    return (cos_err[valid].mean(), photo[valid].mean(), int(valid.sum()),
            np.mean(geo) if geo else None)


# --- tests --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def scene():
    return street(4)


def test_ssim_equals_scikit_image():
    from skimage.metrics import structural_similarity

    rng = np.random.default_rng(0)
    a = rng.uniform(0, 1, (13, 17, 3))
    b = np.clip(a + rng.normal(0, 0.1, a.shape), 0, 1)
    ours = ssim_map(a, b)
    _, theirs = structural_similarity(a, b, win_size=3, gaussian_weights=False,
                                      use_sample_covariance=False, data_range=1.0,
                                      channel_axis=-1, full=True)
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12)
    _, grey = structural_similarity(a[..., 0], b[..., 0], win_size=3, gaussian_weights=False,
                                    use_sample_covariance=False, data_range=1.0, full=True)
    np.testing.assert_allclose(ssim_map(a[..., 0], b[..., 0]), grey, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours, ref_ssim(a, b), rtol=0, atol=1e-12)


def test_ssim_and_photometric_identity_and_shapes():
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 1, (6, 7, 3))
    np.testing.assert_allclose(ssim_map(a, a), 1.0, atol=1e-12)
    assert photometric_map(a, a).shape == (6, 7)
    np.testing.assert_allclose(photometric_map(a, a), 0.0, atol=1e-12)
    # L1 part alone: a constant offset on flat images leaves SSIM's structure term at 1
    flat = np.full((5, 5, 3), 0.5)
    err = photometric_map(flat, flat + 0.1, alpha=0.0)
    np.testing.assert_allclose(err, 0.1, atol=1e-12)
    with pytest.raises(ShapeError, match="two images of one shape"):
        ssim_map(a, a[:, :5])
    with pytest.raises(ShapeError, match="H, W >= 3"):
        ssim_map(a[:2], a[:2])


def test_cosine_error():
    a = np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 0.0], [2.0, 0.0]])
    b = np.array([[0.0, 3.0], [2.0, 2.0], [1.0, 0.0], [-1.0, 0.0]])
    err, ok = cosine_error(a, b)
    np.testing.assert_allclose(err, [1.0, 0.0, 0.0, 2.0], atol=1e-12)
    assert ok.tolist() == [True, True, False, True]
    rng = np.random.default_rng(0)
    x, y = rng.standard_normal((50, 16)), rng.standard_normal((50, 16))
    e64, _ = cosine_error(x, y)
    e32, _ = cosine_error(x.astype(np.float32), y.astype(np.float32))
    assert e32.dtype == np.float64
    np.testing.assert_allclose(e32, e64, atol=1e-6)
    with pytest.raises(ShapeError, match="f_s of shape"):
        cosine_error(a, b[:, :1])


def test_warp_golden_pure_translation():
    # a camera 1 m to the right of t sees a point at depth 10 m shifted by f * 1 / 10 pixels
    xy = np.array([[40.0, 20.0], [10.0, 5.0]])
    T_s_t = relative_pose(np.eye(4), pose(x=1.0))
    xy_s, z = warp_pixels(xy, np.array([10.0, 10.0]), K, K, T_s_t)
    np.testing.assert_allclose(xy_s, [[40.0 - 5.6, 20.0], [10.0 - 5.6, 5.0]], atol=1e-12)
    np.testing.assert_allclose(z, [10.0, 10.0])
    # moving 2 m forward: a point on the axis stays, depth drops by 2
    xy_s, z = warp_pixels(np.array([[47.5, 23.5]]), np.array([10.0]), K, K,
                          relative_pose(np.eye(4), pose(z=2.0)))
    np.testing.assert_allclose(xy_s, [[47.5, 23.5]], atol=1e-12)
    np.testing.assert_allclose(z, [8.0])


def test_target_grid_stride_and_resize():
    g = TargetGrid.of((6, 8), GridMap.between((12, 16), (6, 8)), stride=2)
    assert g.shape == (3, 4)
    np.testing.assert_allclose(g.xd[0], [0, 2, 4, 6])
    np.testing.assert_allclose(g.x[0], [0.5, 4.5, 8.5, 12.5])  # (x' + 0.5) * 2 - 0.5
    assert g.take(np.arange(48.0).reshape(6, 8)).shape == (3, 4)


@pytest.mark.parametrize("stride", [1, 3])
def test_score_pair_matches_plain_loop(scene, stride):
    rng = np.random.default_rng(0)
    depth = scene.depths[1].copy()
    depth[10:14, 20:30] = 0.0  # a hole of invalid depth
    depth[30, 5] = np.nan
    T_s = scene.poses[3].copy()
    T_s[:3, 3] += rng.normal(0, 0.05, 3)  # noisy geometry, so the numbers are not trivial
    target = ViewGeometry(T_world_cam=scene.poses[1], K=K, depth=depth, image_hw=(H, W))
    depth_s = scene.depths[3].copy()
    depth_s[20:26, 40:50] = 0.0  # holes in the source's depth too
    source = ViewGeometry(T_world_cam=T_s, K=K, depth=depth_s, image_hw=(H, W))
    ft, fs = scene.feature_maps[1], scene.feature_maps[3]
    out = score_pair(target, source, stride=stride, image_t=scene.rgb01(1),
                     image_s=scene.rgb01(3), features_t=FeatureMap.from_dense(ft, (H, W)),
                     features_s=FeatureMap.from_dense(fs, (H, W)), geometric=True)
    vlrc, photo, n, geo = ref_score(depth, K, scene.poses[1], K, T_s, scene.rgb01(1),
                                    scene.rgb01(3), ft.astype(np.float64),
                                    fs.astype(np.float64), stride, depth_s)
    assert out["n_valid"] == n == out["vlrc_n"] == out["photo_n"]
    assert out["n_depth"] < out["n_grid"]
    scores = scores_from_sums(out)
    assert scores["vlrc"] == pytest.approx(vlrc, rel=1e-5)  # features sampled in float32
    assert scores["photometric"] == pytest.approx(photo, rel=1e-10)
    assert scores["geometric"] == pytest.approx(geo, rel=1e-10)
    assert 0 < out["geo_n"] < out["n_valid"]


def test_same_frame_scores_zero_and_masks(scene):
    views, feats = scene.views(), scene.feats()
    out = score_pair(views[2], views[2], image_t=scene.rgb01(2), image_s=scene.rgb01(2),
                     features_t=feats[2], features_s=feats[2])
    assert scores_from_sums(out)["vlrc"] == pytest.approx(0.0, abs=1e-6)
    assert scores_from_sums(out)["photometric"] == pytest.approx(0.0, abs=1e-12)
    assert out["n_valid"] == out["n_depth"]
    mask = np.ones((H, W), bool)
    mask[:, : W // 2] = False
    half = score_pair(views[2], views[2], image_t=scene.rgb01(2), image_s=scene.rgb01(2),
                      mask_t=mask)
    assert 0 < half["n_valid"] < out["n_valid"]
    assert half["vlrc_n"] == 0 and half["photo_n"] == half["n_valid"]
    none = score_pair(views[2], views[3], mask_s=np.zeros((H, W), bool))
    assert none["n_valid"] == 0 and scores_from_sums(none)["photometric"] is None
    with pytest.raises(ShapeError, match="the target frame's depth"):
        score_pair(ViewGeometry(np.eye(4), K, None, (H, W)), views[0])


def test_exact_geometry_beats_pose_noise_monotonically(scene):
    feats = scene.feats()
    results = []
    for sigma in (0.0, 0.03, 0.1, 0.3):
        rng = np.random.default_rng(1)
        poses = scene.poses.copy()
        poses[1:, :3, 3] += rng.normal(0, 1, (len(poses) - 1, 3)) * sigma
        views = scene.views(poses=poses)
        sums = add_sums(score_pair(views[t], views[s], image_t=scene.rgb01(t),
                                   image_s=scene.rgb01(s), features_t=feats[t],
                                   features_s=feats[s], geometric=True)
                        for t in range(4) for s in range(4) if s != t)
        results.append(scores_from_sums(sums))
    assert results[0]["geometric"] < 5e-3  # convex: exact depth agrees but at plane edges
    for key in ("vlrc", "photometric", "geometric"):
        values = [r[key] for r in results]
        assert all(a < b for a, b in zip(values, values[1:])), (key, values)



def test_scaling_depth_and_translations_together_changes_nothing(scene):
    feats = scene.feats()
    views = scene.views()
    base = score_pair(views[0], views[2], image_t=scene.rgb01(0), image_s=scene.rgb01(2),
                      features_t=feats[0], features_s=feats[2])
    poses = scene.poses.copy()
    poses[:, :3, 3] *= 3.7
    scaled = scene.views(poses=poses, depths=[d * 3.7 for d in scene.depths])
    out = score_pair(scaled[0], scaled[2], image_t=scene.rgb01(0), image_s=scene.rgb01(2),
                     features_t=feats[0], features_s=feats[2])
    assert out["n_valid"] == base["n_valid"]
    for key in ("vlrc", "photometric"):
        assert scores_from_sums(out)[key] == pytest.approx(scores_from_sums(base)[key],
                                                           rel=1e-6)


def test_opencv_box_filter_and_sparse_kernel_give_the_same_sums(scene):
    """The protocol's kernels (OpenCV's box filter for SSIM, the sparse gather-and-weight
    product) against the numpy defaults: the same sums to float rounding (float64 for the
    photometric and geometric sums, float32 feature samples for the feature sum)."""
    from vlrc_eval.metrics.consistency import box3
    from vlrc_eval.kernels.threaded import box_filter3, sparse_rows_sum

    x = np.random.default_rng(0).uniform(0, 1, (9, 13, 3))
    np.testing.assert_allclose(box_filter3(x), box3(x), rtol=0, atol=1e-15)
    np.testing.assert_allclose(box_filter3(x[..., 0]), box3(x[..., 0]), rtol=0, atol=1e-15)
    views, feats = scene.views(), scene.feats()
    kw = dict(image_t=scene.rgb01(1), image_s=scene.rgb01(3), features_t=feats[1],
              features_s=feats[3], geometric=True)
    plain = score_pair(views[1], views[3], **kw)
    fast = score_pair(views[1], views[3], rows_sum=sparse_rows_sum, box=box_filter3, **kw)
    for key, value in plain.items():  # features are float32: sums in another order
        rel = 1e-6 if key == "vlrc_sum" else 1e-9
        assert fast[key] == pytest.approx(value, rel=rel, abs=1e-12), key
