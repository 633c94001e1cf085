"""ATE / RPE / KITTI segment metrics and the rotation helpers they use: plain references,
scipy/evo oracles and properties (alignment invariance, frame-order reversal)."""
from __future__ import annotations

import numpy as np
import pytest

from vlrc_eval.geometry.alignment import align_poses
from vlrc_eval.geometry.transforms import (invert_se3, matrix_to_quat_xyzw, nearest_rotation,
                                           poses_from_3x4, poses_from_tum, quat_xyzw_to_matrix,
                                           so3_angle, so3_angle_trace)
from vlrc_eval.metrics import trajectory as tm
from test_alignment import apply_sim3, random_rotation, random_trajectory

Rotation = pytest.importorskip("scipy.spatial.transform").Rotation


def test_quaternion_convention_is_xyzw_like_tum():
    # 90 degrees about z: TUM writes qx qy qz qw = 0 0 sin45 cos45
    q = np.array([[0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)]])
    R = quat_xyzw_to_matrix(q)[0]
    np.testing.assert_allclose(R @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-15)
    rng = np.random.default_rng(0)
    qs = rng.normal(size=(100, 4))
    np.testing.assert_allclose(quat_xyzw_to_matrix(qs), Rotation.from_quat(qs).as_matrix(),
                               atol=1e-12)
    back = matrix_to_quat_xyzw(quat_xyzw_to_matrix(qs))
    ref = Rotation.from_quat(qs).as_quat(canonical=True)
    np.testing.assert_allclose(back, ref, atol=1e-12)


def test_so3_angle_matches_scipy_even_for_non_orthonormal_matrices():
    rng = np.random.default_rng(1)
    R = Rotation.random(200, random_state=1).as_matrix()
    small = Rotation.from_rotvec(rng.normal(scale=1e-5, size=(50, 3))).as_matrix()
    M = np.concatenate([R, small]) + rng.normal(scale=1e-7, size=(250, 3, 3))
    ref = np.linalg.norm(Rotation.from_matrix(M).as_rotvec(), axis=1)
    np.testing.assert_allclose(so3_angle(M), ref, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(so3_angle(R, degrees=True),
                               np.rad2deg(Rotation.from_matrix(R).magnitude()), rtol=1e-10)
    np.testing.assert_allclose(so3_angle_trace(R), Rotation.from_matrix(R).magnitude(),
                               atol=1e-7)
    np.testing.assert_allclose(nearest_rotation(R), R)


def test_error_stats_plain():
    e = np.array([3.0, 4.0, 0.0, 1.0])
    s = tm.error_stats(e)
    assert s["rmse"] == pytest.approx(np.sqrt((9 + 16 + 0 + 1) / 4))
    assert (s["mean"], s["median"], s["min"], s["max"], s["n"]) == (2.0, 2.0, 0.0, 4.0, 4)
    assert s["std"] == pytest.approx(np.sqrt(np.mean((e - 2.0) ** 2)))
    assert s["sse"] == 26.0 and s["sum"] == 8.0


def test_rpe_against_plain_loop():
    rng = np.random.default_rng(2)
    Q, P = random_trajectory(rng, 30), random_trajectory(rng, 30)
    pairs = tm.rpe_pairs(P, 2, "frames", all_pairs=True)
    t, r = tm.rpe_errors(Q, P, pairs)
    for k, (i, j) in enumerate(pairs):
        E = np.linalg.inv(np.linalg.inv(Q[i]) @ Q[j]) @ (np.linalg.inv(P[i]) @ P[j])
        assert t[k] == pytest.approx(np.linalg.norm(E[:3, 3]), rel=1e-10)
        angle = np.degrees(np.arccos(np.clip((np.trace(E[:3, :3]) - 1) / 2, -1, 1)))
        assert r[k] == pytest.approx(angle, rel=1e-6, abs=1e-6)


def test_rpe_pairs_match_evo_filters():
    filters = pytest.importorskip("evo.core.filters")
    rng = np.random.default_rng(3)
    P = random_trajectory(rng, 120)
    for delta in (1, 3, 7):
        for all_pairs in (False, True):
            ours = tm.rpe_pairs(P, delta, "frames", all_pairs).tolist()
            assert [tuple(p) for p in ours] == filters.filter_pairs_by_index(list(P), delta,
                                                                             all_pairs)
    for delta in (0.5, 2.0, 5.0):
        assert [tuple(p) for p in tm.rpe_pairs(P, delta, "m", False).tolist()] == \
            filters.filter_pairs_by_path(list(P), delta, 0.0, False)
        assert [tuple(p) for p in tm.rpe_pairs(P, delta, "m", True).tolist()] == \
            filters.filter_pairs_by_path(list(P), delta, 0.1 * delta, True)


@pytest.mark.parametrize("method", ["sim3", "se3", "scale", "origin", "none"])
def test_rpe_rotation_is_unchanged_by_any_global_alignment(method):
    rng = np.random.default_rng(4)
    Q = random_trajectory(rng, 60)
    P = apply_sim3(random_trajectory(rng, 60), random_rotation(rng), rng.normal(size=3), 2.5)
    pairs = tm.rpe_pairs(P, 1, "frames", all_pairs=True)
    _, r_raw = tm.rpe_errors(Q, P, pairs)
    P_al, _ = align_poses(Q, P, method)
    _, r_al = tm.rpe_errors(Q, P_al, pairs)
    np.testing.assert_allclose(r_al, r_raw, atol=1e-9)


def test_reversing_frame_order_keeps_ate_and_rpe_rotation():
    rng = np.random.default_rng(5)
    Q, P = random_trajectory(rng, 80), random_trajectory(rng, 80)
    out = {}
    for name, (q, p) in {"fwd": (Q, P), "rev": (Q[::-1], P[::-1])}.items():
        p_al, al = align_poses(q, p, "sim3")
        pairs = tm.rpe_pairs(p_al, 1, "frames", all_pairs=True)
        t, r = tm.rpe_errors(q, p_al, pairs)
        out[name] = (tm.error_stats(tm.ate_errors(q, p_al)), tm.error_stats(r), al.s, len(pairs))
    for k in ("rmse", "mean", "median", "std", "min", "max"):
        assert out["rev"][0][k] == pytest.approx(out["fwd"][0][k], rel=1e-9)
        assert out["rev"][1][k] == pytest.approx(out["fwd"][1][k], rel=1e-9)
    assert out["rev"][2] == pytest.approx(out["fwd"][2], rel=1e-12)
    assert out["rev"][3] == out["fwd"][3]


def _plain_kitti(T_gt, T_est, valid):
    """The devkit's loops, written out."""
    dist = [0.0]
    for i in range(1, len(T_gt)):
        dist.append(dist[-1] + float(np.linalg.norm(T_gt[i - 1][:3, 3] - T_gt[i][:3, 3])))
    out = []
    for f in range(0, len(T_gt), 10):
        for length in (100, 200, 300, 400, 500, 600, 700, 800):
            last = next((i for i in range(f, len(dist)) if dist[i] > dist[f] + length), -1)
            if last < 0 or not (valid[f] and valid[last]):
                continue
            E = np.linalg.inv(np.linalg.inv(T_est[f]) @ T_est[last]) @ (
                np.linalg.inv(T_gt[f]) @ T_gt[last])
            r = np.arccos(np.clip((np.trace(E[:3, :3]) - 1) / 2, -1, 1))
            out.append((f, length, np.linalg.norm(E[:3, 3]) / length, r / length))
    return out


def test_kitti_segments_against_plain_devkit_loop():
    rng = np.random.default_rng(6)
    n = 400
    steps = np.column_stack([rng.normal(0, 0.1, n), np.zeros(n), np.full(n, 1.5)]).cumsum(0)
    yaw = rng.normal(0, 0.01, n).cumsum()
    q = np.column_stack([np.zeros(n), np.sin(yaw / 2), np.zeros(n), np.cos(yaw / 2)])
    T_gt = poses_from_tum(steps, q)
    T_est = T_gt.copy()
    T_est[:, :3, 3] += rng.normal(0, 0.3, (n, 3)).cumsum(0) * 0.05
    valid = np.ones(n, dtype=bool)
    valid[rng.choice(n, 40, replace=False)] = False
    seg = tm.kitti_segment_errors(T_gt, T_est, valid)
    ref = _plain_kitti(T_gt, T_est, valid)
    assert len(ref) > 50 and len(seg["t_err"]) == len(ref)
    np.testing.assert_array_equal(seg["first"], [r[0] for r in ref])
    np.testing.assert_array_equal(seg["length"], [r[1] for r in ref])
    np.testing.assert_allclose(seg["t_err"], [r[2] for r in ref], rtol=1e-9)
    np.testing.assert_allclose(seg["r_err"], [r[3] for r in ref], rtol=1e-6, atol=1e-12)
    s = tm.kitti_summary(len(ref), seg["t_err"].sum(), seg["r_err"].sum())
    assert s["kitti_t_err_pct"] == pytest.approx(100 * np.mean([r[2] for r in ref]))
    assert s["kitti_r_err_deg_per_100m"] == pytest.approx(
        np.degrees(np.mean([r[3] for r in ref])) * 100)
    assert tm.kitti_summary(0, 0.0, 0.0)["kitti_t_err_pct"] is None
    empty = tm.kitti_segment_errors(T_gt[:20], T_est[:20])
    assert empty["t_err"].size == 0


def test_ate_plain_and_inverse_convention():
    rng = np.random.default_rng(7)
    Q, P = random_trajectory(rng, 10), random_trajectory(rng, 10)
    np.testing.assert_allclose(tm.ate_errors(Q, P),
                               [np.linalg.norm(P[i][:3, 3] - Q[i][:3, 3]) for i in range(10)])
    np.testing.assert_allclose(invert_se3(Q) @ Q, np.tile(np.eye(4), (10, 1, 1)), atol=1e-12)


def test_poses_from_3x4_appends_the_bottom_row():
    rng = np.random.default_rng(3)
    M = rng.standard_normal((5, 3, 4)).astype(np.float32)
    T = poses_from_3x4(M)
    assert T.shape == (5, 4, 4) and T.dtype == np.float64
    np.testing.assert_array_equal(T[:, :3], M.astype(np.float64))
    np.testing.assert_array_equal(T[:, 3], np.tile([0.0, 0.0, 0.0, 1.0], (5, 1)))
    assert poses_from_3x4(np.zeros((0, 3, 4))).shape == (0, 4, 4)
