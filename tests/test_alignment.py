"""Umeyama alignment (vlrc_eval.geometry.alignment): smoke, shapes, exceptions, properties, and
evo's ``umeyama_alignment`` as the oracle."""
from __future__ import annotations

import numpy as np
import pytest

from vlrc_eval.errors import ConfigError, ShapeError
from vlrc_eval.geometry.alignment import Alignment, align_poses, umeyama
from vlrc_eval.geometry.transforms import poses_from_tum
from vlrc_eval.metrics.trajectory import ate_errors


def random_rotation(rng) -> np.ndarray:
    q = rng.normal(size=4)
    return poses_from_tum(np.zeros((1, 3)), q[None])[0, :3, :3]


def random_trajectory(rng, n=50) -> np.ndarray:
    """(n, 4, 4) camera-to-world poses along a smooth random walk (metres)."""
    steps = rng.normal(scale=0.3, size=(n, 3)).cumsum(axis=0)
    quats = rng.normal(scale=0.05, size=(n, 4)).cumsum(axis=0) + np.array([0, 0, 0, 1.0])
    return poses_from_tum(steps, quats)


def apply_sim3(T: np.ndarray, R: np.ndarray, t: np.ndarray, s: float) -> np.ndarray:
    out = T.copy()
    out[:, :3, :3] = R @ T[:, :3, :3]
    out[:, :3, 3] = s * T[:, :3, 3] @ R.T + t
    return out


def test_smoke_shapes():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(20, 3))
    R, t, s = umeyama(x, x, with_scale=True)
    assert R.shape == (3, 3) and t.shape == (3,) and isinstance(s, float)
    np.testing.assert_allclose(R, np.eye(3), atol=1e-12)
    assert s == pytest.approx(1.0)
    al = Alignment(R, t, s, "sim3")
    assert al.matrix.shape == (4, 4)


@pytest.mark.parametrize("seed", range(5))
def test_random_sim3_gives_zero_ate_after_sim3_alignment(seed):
    rng = np.random.default_rng(seed)
    T_ref = random_trajectory(rng)
    R, t, s = random_rotation(rng), rng.normal(size=3) * 10, float(rng.uniform(0.1, 5.0))
    T_est = apply_sim3(T_ref, R, t, s)
    T_al, al = align_poses(T_ref, T_est, "sim3")
    assert ate_errors(T_ref, T_al).max() < 1e-9
    assert al.s == pytest.approx(1.0 / s, rel=1e-10)
    # rotations come back too
    np.testing.assert_allclose(T_al[:, :3, :3], T_ref[:, :3, :3], atol=1e-9)


def test_se3_recovers_rigid_motion_and_scale_only_scales():
    rng = np.random.default_rng(1)
    T_ref = random_trajectory(rng)
    R, t = random_rotation(rng), rng.normal(size=3)
    T_al, al = align_poses(T_ref, apply_sim3(T_ref, R, t, 1.0), "se3")
    assert al.s == 1.0
    assert ate_errors(T_ref, T_al).max() < 1e-9
    T_scaled = T_ref.copy()
    T_scaled[:, :3, 3] *= 3.0
    T_al, al = align_poses(T_ref, T_scaled, "scale")
    assert al.s == pytest.approx(1 / 3.0, rel=1e-10)
    np.testing.assert_allclose(T_al[:, :3, :3], T_scaled[:, :3, :3])  # nothing rotated
    assert ate_errors(T_ref, T_al).max() < 1e-9


def test_origin_makes_first_poses_equal_and_none_copies():
    rng = np.random.default_rng(2)
    T_ref, T_est = random_trajectory(rng), random_trajectory(rng)
    T_al, _ = align_poses(T_ref, T_est, "origin")
    np.testing.assert_allclose(T_al[0], T_ref[0], atol=1e-12)
    T_none, al = align_poses(T_ref, T_est, "none")
    np.testing.assert_array_equal(T_none, T_est)
    assert T_none is not T_est and al.s == 1.0


def test_against_evo_umeyama():
    geometry = pytest.importorskip("evo.core.geometry")
    rng = np.random.default_rng(3)
    x = rng.normal(size=(40, 3))
    y = 2.0 * x @ random_rotation(rng).T + rng.normal(scale=0.05, size=(40, 3)) + 1.0
    for with_scale in (False, True):
        R, t, s = umeyama(x, y, with_scale)
        r_e, t_e, s_e = geometry.umeyama_alignment(x.T, y.T, with_scale)
        np.testing.assert_allclose(R, r_e, atol=1e-12)
        np.testing.assert_allclose(t, t_e, atol=1e-12)
        assert s == pytest.approx(s_e, rel=1e-12)


def test_exceptions():
    with pytest.raises(ShapeError, match="at least 3 positions"):
        umeyama(np.zeros((2, 3)), np.zeros((2, 3)), True)
    with pytest.raises(ShapeError, match="degenerate point set"):
        umeyama(np.zeros((5, 3)), np.ones((5, 3)), True)
    with pytest.raises(ShapeError, match="reference positions of shape"):
        umeyama(np.zeros((5, 3)), np.zeros((4, 3)), True)
    with pytest.raises(ConfigError, match="one of sim3"):
        align_poses(np.tile(np.eye(4), (3, 1, 1)), np.tile(np.eye(4), (3, 1, 1)), "affine")
