"""``check``'s convention search on a small textured street: compound mistakes, a depth/pose
scale mismatch and intrinsics given for the image instead of a resized depth grid."""
from __future__ import annotations

import numpy as np
import pytest

from _consistency_scenes import H, K, W, render, street, write_dump, write_kitti
from vlrc_eval.geometry.pinhole import GridMap
from vlrc_eval.geometry.transforms import invert_se3
from vlrc_eval.protocols.check import CheckConfig, CheckJob, findings_of, run
from vlrc_eval.protocols.check.conventions import apply_steps
from vlrc_eval.geometry.lifting import ViewGeometry


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("check_conv")
    s = street(8, step=0.8, yaw_step_deg=3.0)
    write_kitti(root / "kitti", s)
    return root, s


def _check(root, name, depths, poses, Kp):
    write_dump(root / name / "00.npz", depths, poses, Kp)
    result = run(CheckJob(pred=root / name, kitti=root / "kitti",
                          config=CheckConfig(test_pairs=4)))
    return result, findings_of(result)


def test_two_mistakes_at_once(scene):
    root, s = scene
    disparity = [np.where(d > 0, 20.0 / np.where(d > 0, d, 1), 0) for d in s.depths]
    result, found = _check(root, "inv_disp", disparity, invert_se3(s.poses), K)
    assert sorted(f.code for f in found if f.severity == "error") == ["depth-is-disparity",
                                                                      "poses-inverted"]
    assert not result.metrics["usable"]
    steps = result.per_sequence["00"]["hypotheses"]
    assert any(set(h["steps"]) == {"invert-poses", "inverse-depth"} for h in steps.values())


def test_depth_scale_mismatch_is_a_warning(scene):
    root, s = scene
    result, found = _check(root, "scaled", [d * 4.0 for d in s.depths], s.poses, K)
    codes = {f.severity + ":" + f.code for f in found}
    assert "warning:depth-scale" in codes and result.metrics["usable"], codes
    finding = next(f for f in found if f.code == "depth-scale")
    assert "0.25" in finding.fix  # multiply the translations by ~1/4


def test_intrinsics_of_the_image_for_a_resized_grid(scene):
    root, s = scene
    grid = (32, 64)
    K_grid = GridMap.between((H, W), grid).scale_K(K)
    depths = [render(T, K_grid, grid)[0].astype(np.float32) for T in s.poses]
    _, found = _check(root, "grid_ok", depths, s.poses, K_grid)
    assert not [f for f in found if f.severity == "error"]
    result, found = _check(root, "grid_image_K", depths, s.poses, K)
    assert [f.code for f in found if f.severity == "error"] == ["intrinsics-image-grid"]


def test_normalised_intrinsics_confirmed_by_the_scores(scene):
    root, s = scene
    K_norm = np.diag([1.0 / W, 1.0 / H, 1.0]) @ K
    result, found = _check(root, "normalised", s.depths, s.poses, K_norm)
    errors = [f for f in found if f.severity == "error"]
    assert [f.code for f in errors] == ["intrinsics-normalised"]
    assert "K de-normalised" in errors[0].message  # the scores confirm the structural finding
    assert "K-pixels" in result.per_sequence["00"]["hypotheses"]


def test_apply_steps_are_the_fixes():
    depth = np.full((4, 6), 2.0, np.float32)
    T = np.eye(4)
    T[:3, 3] = [1.0, 2.0, 3.0]
    view = ViewGeometry(T_world_cam=T, K=K, depth=depth, image_hw=(H, W))
    inv = apply_steps(view, ["invert-poses"], 1.0)
    np.testing.assert_allclose(inv.T_world_cam @ T, np.eye(4), atol=1e-12)
    gl = apply_steps(view, ["opengl"], 1.0)
    np.testing.assert_allclose(gl.T_world_cam[:3, :3], np.diag([1.0, -1.0, -1.0]))
    np.testing.assert_allclose(apply_steps(view, ["inverse-depth"], 3.0).depth, 1.5)
    np.testing.assert_allclose(apply_steps(view, ["K*2"], 1.0).K[0], [2 * K[0, 0], 0,
                                                                     2 * K[0, 2] + 0.5])
    np.testing.assert_allclose(apply_steps(view, ["K-pixels"], 1.0).K[0], 6 * K[0])
