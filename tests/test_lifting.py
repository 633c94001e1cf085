"""geometry.lifting: window, back-projection, visibility, fusion (docs/design.md section 5)."""
import numpy as np
import pytest

from _seg_scenes import (H, W, K, Box, corridor, interior_pixels, perfect_logits, plain_fused_logits,
                         pose, render, street_poses)
from vlrc_eval.errors import ConfigError, ShapeError
from vlrc_eval.geometry.lifting import (FeatureMap, FeatureStack, ViewGeometry, WindowFeatures,
                                        lift_window, window_range)
from vlrc_eval.geometry.pinhole import GridMap


def _views(depths, poses):
    return [ViewGeometry(T_world_cam=T, K=K, depth=d, image_hw=(H, W)) for d, T in zip(depths, poses)]


def _scene(n=7):
    poses = street_poses(n)
    rendered = [render(corridor(), T) for T in poses]
    return poses, [r[0] for r in rendered], [r[1] for r in rendered]


def test_window_clamped_at_both_ends():
    assert window_range(0, 100, 10) == (0, 10)
    assert window_range(4, 100, 10) == (0, 10)
    assert window_range(5, 100, 10) == (0, 10)
    assert window_range(6, 100, 10) == (1, 11)
    assert window_range(50, 100, 10) == (45, 55)
    assert window_range(99, 100, 10) == (90, 100)
    assert window_range(95, 100, 10) == (90, 100)
    assert window_range(3, 5, 10) == (0, 5)  # shorter sequence: the whole of it
    assert window_range(2, 100, 3) == (1, 4)  # odd window: t - 1 .. t + 1
    with pytest.raises(ConfigError, match="at least 1 frame"):
        window_range(0, 10, 0)
    with pytest.raises(ConfigError, match="a target frame in 0..9"):
        window_range(10, 10, 3)


def test_perfect_geometry_perfect_logits_gives_true_labels():
    poses, depths, labels = _scene()
    feats = [FeatureMap.from_dense(perfect_logits(lab), (H, W)) for lab in labels]
    views = _views(depths, poses)
    for t in (0, 3, 6):
        uv = interior_pixels(labels[t], depths[t])
        res = lift_window(uv, t, views, feats)
        assert (res.labels == labels[t][uv[:, 1], uv[:, 0]]).all()
        assert res.n_views.max() == len(views) and res.n_views.min() >= 1
        # the lifted points are the rendered surface points
        assert np.isfinite(res.points_world).all()


def test_mean_logits_matches_plain_loop_low_res_maps():
    rng = np.random.default_rng(0)
    poses, depths, labels = _scene(6)
    depths[2][5:9, 10:20] = 0.0  # holes: invalid depth
    maps = [rng.standard_normal((12, 16, 19)).astype(np.float32) for _ in poses]
    feats = [FeatureMap.from_dense(m, (H, W)) for m in maps]
    uv = np.stack(np.meshgrid(np.arange(0, W, 3), np.arange(0, H, 3)), -1).reshape(-1, 2)
    for vis in ("bounds", "depth"):
        for t in (0, 2, 5):
            res = lift_window(uv, t, _views(depths, poses), feats, visibility_mode=vis)
            for i, (u, v) in enumerate(uv):
                ref, count = plain_fused_logits(int(u), int(v), t, depths, poses, [K] * 6, maps,
                                                (H, W), visibility=vis)
                assert res.n_views[i] == count
                np.testing.assert_allclose(res.scores[i], ref, atol=2e-5, rtol=1e-5)


def test_exclude_target_and_given_points_match_plain_loop():
    """exclude_target: the mean over the other visible views (none: zeros, n_views 0);
    points_cam: 3D points given instead of the depth, fused like back-projected ones."""
    rng = np.random.default_rng(1)
    poses, depths, labels = _scene(6)
    depths[2][5:9, 10:20] = 0.0
    maps = [rng.standard_normal((12, 16, 19)).astype(np.float32) for _ in poses]
    feats = [FeatureMap.from_dense(m, (H, W)) for m in maps]
    uv = np.stack(np.meshgrid(np.arange(0, W, 3), np.arange(0, H, 3)), -1).reshape(-1, 2)
    views = _views(depths, poses)
    for fusion in ("mean-logits", "vote"):
        res = lift_window(uv, 2, views, feats, fusion=fusion, exclude_target=True)
        assert (res.n_views == 0).any() and (res.n_views > 0).any()
        assert np.all(res.scores[res.n_views == 0] == 0)
        assert np.all(~res.visible[2])
    res = lift_window(uv, 2, views, feats, exclude_target=True)
    for i, (u, v) in enumerate(uv):
        ref, count = plain_fused_logits(int(u), int(v), 2, depths, poses, [K] * 6, maps, (H, W),
                                        exclude_target=True)
        assert res.n_views[i] == count
        np.testing.assert_allclose(res.scores[i], ref, atol=2e-5, rtol=1e-5)
    # the target's own points, given: the same as back-projecting the target's depth
    base = lift_window(uv, 2, views, feats)
    d = depths[2][uv[:, 1], uv[:, 0]].astype(np.float64)
    d = np.where(d > 0, d, np.nan)
    X = np.stack([(uv[:, 0] - K[0, 2]) / K[0, 0] * d, (uv[:, 1] - K[1, 2]) / K[1, 1] * d, d], 1)
    given = lift_window(uv, 2, views, feats, points_cam=X)
    assert np.array_equal(given.n_views, base.n_views)
    np.testing.assert_allclose(given.scores, base.scores, atol=1e-5)
    # shifted points are projected where they are, not where the depth says
    shifted = X + [0.0, 0.0, 5.0]
    moved = lift_window(uv, 2, views, feats, points_cam=shifted)
    i = int(np.flatnonzero(np.isfinite(d))[7])
    ref, count = plain_fused_logits(int(uv[i, 0]), int(uv[i, 1]), 2, depths, poses, [K] * 6, maps,
                                    (H, W), X_cam=shifted[i])
    assert moved.n_views[i] == count
    np.testing.assert_allclose(moved.scores[i], ref, atol=2e-5, rtol=1e-5)
    with pytest.raises(ShapeError, match="points_cam"):
        lift_window(uv, 2, views, feats, points_cam=X[:5])


def test_invalid_depth_uses_target_alone():
    poses, depths, labels = _scene(5)
    depths[2][:] = 0.0
    rng = np.random.default_rng(0)
    feats = [FeatureMap.from_dense(rng.standard_normal((H, W, 4)), (H, W)) for _ in poses]
    uv = np.array([[10, 10], [30, 40]])
    res = lift_window(uv, 2, _views(depths, poses), feats)
    assert res.n_views.tolist() == [1, 1]
    assert not res.depth_valid.any()
    np.testing.assert_allclose(res.scores, feats[2].table[[10 * W + 10, 40 * W + 30]], atol=1e-6)


def test_scaling_depth_and_translation_changes_nothing():
    rng = np.random.default_rng(0)
    poses, depths, labels = _scene(6)
    maps = [FeatureMap.from_dense(rng.standard_normal((24, 32, 19)), (H, W)) for _ in poses]
    uv = interior_pixels(labels[3], depths[3], margin=1)
    for vis in ("bounds", "depth"):
        a = lift_window(uv, 3, _views(depths, poses), maps, visibility_mode=vis)
        scaled = poses.copy()
        scaled[:, :3, 3] *= 3.7
        b = lift_window(uv, 3, _views([d * 3.7 for d in depths], scaled), maps,
                        visibility_mode=vis)
        np.testing.assert_array_equal(a.n_views, b.n_views)
        np.testing.assert_allclose(a.scores, b.scores, atol=1e-5)


def test_depth_visibility_drops_occluded_views():
    # a box hides the far wall from the second camera only
    scene = corridor(far=12.0) + [Box((-0.5, -3.0, 5.0), (0.5, 1.5, 6.0), 13)]
    poses = np.stack([pose(0, 0, 0), pose(1.5, 0, 0)])
    rendered = [render(scene, T) for T in poses]
    depths = [r[0] for r in rendered]
    feats = [FeatureMap.from_dense(perfect_logits(r[1]), (H, W)) for r in rendered]
    views = _views(depths, poses)
    # target pixel on the far wall seen past the box's left edge from camera 0
    labels0 = rendered[0][1]
    uv = interior_pixels(labels0, depths[0], margin=1)
    far = uv[labels0[uv[:, 1], uv[:, 0]] == 4]
    bounds = lift_window(far, 0, views, feats, visibility_mode="bounds")
    depth = lift_window(far, 0, views, feats, visibility_mode="depth")
    hidden = bounds.visible[1] & ~depth.visible[1]
    assert hidden.any()  # some far-wall points are behind the box in view 1
    assert (depth.labels == 4).mean() >= (bounds.labels == 4).mean()


def test_feature_stack_equals_list():
    rng = np.random.default_rng(0)
    poses, depths, labels = _scene(7)
    maps = [FeatureMap.from_dense(rng.standard_normal((12, 16, 5)), (H, W)) for _ in poses]
    stack = FeatureStack(3)
    uv = interior_pixels(labels[3], depths[3])
    views = _views(depths, poses)
    for t in range(7):
        lo, hi = window_range(t, 7, 3)
        for f in range(lo, hi):
            if f not in stack:
                stack.put(f, maps[f])
        a = lift_window(uv, t - lo, views[lo:hi], stack.window(range(lo, hi)))
        b = lift_window(uv, t - lo, views[lo:hi], maps[lo:hi])
        np.testing.assert_array_equal(a.scores, b.scores)
    with pytest.raises(ShapeError, match="5 channels like the other frames"):
        stack.put(9, FeatureMap.from_dense(np.zeros((2, 2, 4)), (H, W)))


@pytest.mark.parametrize("fusion", ["mean-probs", "confidence", "vote"])
def test_other_fusions_against_plain_formula(fusion):
    rng = np.random.default_rng(0)
    poses, depths, labels = _scene(4)
    maps = [rng.standard_normal((H, W, 6)) for _ in poses]
    feats = [FeatureMap.from_dense(m, (H, W)) for m in maps]
    uv = interior_pixels(labels[1], depths[1], margin=1)[::7]
    res = lift_window(uv, 1, _views(depths, poses), feats, fusion=fusion)
    for i in range(len(uv)):
        samples = []
        for s in range(4):
            if not res.visible[s, i]:
                continue
            if s == 1:
                x, y = uv[i]
            else:
                Xw = res.points_world[i]
                Xs = np.linalg.inv(poses[s]) @ np.append(Xw, 1)
                q = K @ Xs[:3]
                x, y = q[0] / q[2], q[1] / q[2]
            samples.append(feats[s].sample(np.array([x]), np.array([y]))[0].astype(np.float64))
        L = np.array(samples)
        P = np.exp(L - L.max(1, keepdims=True))
        P /= P.sum(1, keepdims=True)
        if fusion == "mean-probs":
            ref = P.mean(0)
        elif fusion == "confidence":
            c = P.max(1)
            ref = (c[:, None] * L).sum(0) / c.sum()
        else:
            ref = np.bincount(L.argmax(1), minlength=6).astype(float)
        np.testing.assert_allclose(res.scores[i], ref, atol=1e-4)


def test_grid_map_depth_at_other_resolution():
    # a half-resolution depth grid with its own K gives the same lifted points on a plane
    poses, depths, labels = _scene(3)
    gm = GridMap.between((H, W), (H // 2, W // 2))
    K_half = gm.scale_K(K)
    half = [render(corridor(), T, K_half, (H // 2, W // 2))[0] for T in poses]
    views = [ViewGeometry(T, K_half, d, (H, W), gm) for d, T in zip(half, poses)]
    uv = interior_pixels(labels[1], depths[1], margin=3)
    feats = [FeatureMap.from_dense(perfect_logits(lab), (H, W)) for lab in labels]
    res = lift_window(uv, 1, views, feats)
    full = lift_window(uv, 1, _views(depths, poses), feats)
    # bilinear depth on planes is close to the truth: same labels nearly everywhere
    assert (res.labels == full.labels).mean() > 0.98


def test_bad_options_rejected():
    poses, depths, labels = _scene(2)
    feats = [FeatureMap.from_dense(np.zeros((4, 4, 3)), (H, W))] * 2
    with pytest.raises(ConfigError, match="--fusion: expected one of"):
        lift_window(np.zeros((1, 2)), 0, _views(depths, poses), feats, fusion="max")
    with pytest.raises(ConfigError, match="--visibility: expected one of"):
        lift_window(np.zeros((1, 2)), 0, _views(depths, poses), feats, visibility_mode="x")
    with pytest.raises(ShapeError, match="2 feature maps"):
        lift_window(np.zeros((1, 2)), 0, _views(depths, poses), feats[:1])
    with pytest.raises(ShapeError, match=r"shape \(h, w, C\)"):
        FeatureMap.from_dense(np.zeros((4, 4)), (H, W))
    with pytest.raises(ShapeError, match="one channel count"):
        WindowFeatures.of([feats[0], FeatureMap.from_dense(np.zeros((4, 4, 2)), (H, W))])


def test_hand_computed_three_frame_case():
    """Wall at z = 10, cameras at x = -0.5, 0, +0.5: a point at target pixel u is seen at
    u + 2 (frame 0 seen from frame 1), u - 2, ... Class 1 logits are +3, -1, -1 in frames 0, 1,
    2 (class 0: 0), so the fused class-1 logit is the mean over the views where u_s lies in
    0..63. Worked out by hand:
    target 1: all three views -> +1/3 (class 1) for u <= 61; u >= 62 leaves frame 0 -> -1 (0).
    target 0: u_1 = u - 2, u_2 = u - 4; every mix includes +3 -> class 1 everywhere.
    target 2: u_0 = u + 4, u_1 = u + 2; class 1 iff u <= 59 (frame 0 in bounds).
    A pixel with invalid depth in target 1 keeps its own -1 -> class 0."""
    scene_depth = np.full((H, W), 10.0, np.float32)
    poses = np.stack([pose(-0.5), pose(0.0), pose(0.5)])
    maps = []
    for c in (3.0, -1.0, -1.0):
        m = np.zeros((H, W, 2), np.float32)
        m[:, :, 1] = c
        maps.append(FeatureMap.from_dense(m, (H, W)))
    depths = [scene_depth.copy() for _ in range(3)]
    depths[1][10, 5] = 0.0
    views = _views(depths, poses)
    uv = np.stack(np.meshgrid(np.arange(W), [10, 30]), -1).reshape(-1, 2)
    u = uv[:, 0]
    lab = {t: lift_window(uv, t, views, maps).labels for t in range(3)}
    expect1 = (u <= 61).astype(int)
    expect1[(uv[:, 1] == 10) & (u == 5)] = 0
    np.testing.assert_array_equal(lab[1], expect1)
    np.testing.assert_array_equal(lab[0], np.ones_like(u))
    np.testing.assert_array_equal(lab[2], (u <= 59).astype(int))
    res = lift_window(uv, 1, views, maps)
    np.testing.assert_allclose(res.scores[(uv[:, 1] == 30) & (u == 20), 1], [1.0 / 3.0], rtol=1e-6)
    assert res.n_views[(uv[:, 1] == 30) & (u == 63)].tolist() == [2]


def test_threaded_kernel_equals_numpy_kernel():
    from vlrc_eval.geometry.lifting import weighted_rows_sum
    from vlrc_eval.kernels.threaded import threaded_rows_sum
    rng = np.random.default_rng(0)
    table = rng.standard_normal((5000, 19)).astype(np.float32)
    rows = rng.integers(0, 5000, (20000, 40))
    weights = rng.random((20000, 40)).astype(np.float32)
    a = weighted_rows_sum(table, rows, weights)
    b = threaded_rows_sum(table, rows, weights)
    ref = np.einsum("nk,nkc->nc", weights.astype(np.float64), table[rows].astype(np.float64))
    np.testing.assert_allclose(a, ref, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(b, ref, rtol=1e-4, atol=1e-4)
    assert threaded_rows_sum(table, rows[:0], weights[:0]).shape == (0, 19)


def test_parallel_lift_equals_one_call(monkeypatch):
    from vlrc_eval.kernels import threaded as kernels
    monkeypatch.setenv("VLRC_EVAL_THREADS", "3")
    rng = np.random.default_rng(0)
    poses, depths, labels = _scene(5)
    feats = [FeatureMap.from_dense(rng.standard_normal((12, 16, 7)), (H, W)) for _ in poses]
    uv = np.stack([rng.integers(0, W, 13000), rng.integers(0, H, 13000)], 1)
    for fusion in ("mean-logits", "vote"):
        a = kernels.parallel_lift(uv, 2, _views(depths, poses), feats, fusion=fusion)
        b = lift_window(uv, 2, _views(depths, poses), feats, fusion=fusion)
        np.testing.assert_allclose(a.scores, b.scores, atol=1e-5)
        np.testing.assert_array_equal(a.visible, b.visible)
        np.testing.assert_array_equal(a.n_views, b.n_views)
    X = rng.uniform(-3, 3, (13000, 3)) + [0, 0, 8]
    a = kernels.parallel_lift(uv, 2, _views(depths, poses), feats, points_cam=X,
                              exclude_target=True)
    b = lift_window(uv, 2, _views(depths, poses), feats, points_cam=X, exclude_target=True)
    np.testing.assert_allclose(a.scores, b.scores, atol=1e-5)
    np.testing.assert_array_equal(a.n_views, b.n_views)


def test_a_rigid_change_of_world_frame_changes_nothing():
    rng = np.random.default_rng(0)
    poses, depths, labels = _scene(6)
    feats = [FeatureMap.from_dense(rng.standard_normal((24, 32, 5)), (H, W)) for _ in poses]
    uv = interior_pixels(labels[2], depths[2], margin=1)
    G = pose(3.0, -1.0, 7.0, 40.0) @ pose(0, 0, 0, 0)
    G[:3, :3] = G[:3, :3] @ np.array([[1, 0, 0], [0, np.cos(0.3), -np.sin(0.3)],
                                      [0, np.sin(0.3), np.cos(0.3)]])
    a = lift_window(uv, 2, _views(depths, poses), feats, visibility_mode="depth")
    b = lift_window(uv, 2, _views(depths, G @ poses), feats, visibility_mode="depth")
    np.testing.assert_array_equal(a.n_views, b.n_views)
    np.testing.assert_allclose(a.scores, b.scores, atol=1e-5)
    np.testing.assert_allclose(b.points_world, a.points_world @ G[:3, :3].T + G[:3, 3],
                               atol=1e-9)


def test_tune_allocator_opt_out(monkeypatch):
    from vlrc_eval.kernels.threaded import tune_allocator
    tune_allocator.cache_clear()
    monkeypatch.setenv("VLRC_EVAL_MALLOC_TUNING", "0")
    assert tune_allocator() is False
    tune_allocator.cache_clear()
    monkeypatch.delenv("VLRC_EVAL_MALLOC_TUNING")
    import platform
    import sys
    glibc = sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"
    assert tune_allocator() is glibc
