"""Conformance matrix, pose rows (docs/conformance.md): every trajectory form x every preset on
the synthetic street. The exact trajectory scores ATE = RPE = 0; a random Sim(3) leaves the
sim3-aligned score at 0; a known offset without alignment gives exactly that ATE; a
MonST3R ``pred_traj.txt`` whose quaternion order is not stated is refused, never scored.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from _conformance import gt_arrays, ok, refused, street
from _convert_scene import tum_rows
from vlrc_eval.errors import ConventionError
from vlrc_eval.io.trajectories import write_kitti_poses

PRESETS = ("none", "monst3r", "kitti-odometry")
ZERO = 1e-9


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return street(tmp_path_factory)


def cam0_poses(root):
    from vlrc_eval.io.trajectories import read_trajectory

    return read_trajectory(root / "poses" / "00.txt").poses


def write_tum(path, poses, scalar_first=False):
    np.savetxt(path, tum_rows(poses, scalar_first=scalar_first), fmt="%.12f")
    return path


def pred_forms(root, out):
    """form name -> (pred path, extra options): each the exact trajectory in its own format."""
    _, T_cam2, K = gt_arrays(root)
    T_cam0 = cam0_poses(root)
    out.mkdir(parents=True, exist_ok=True)
    forms = {}
    forms["tum"] = (write_tum(out / "tum.txt", T_cam0), [])
    write_kitti_poses(out / "kitti.txt", T_cam0)
    forms["kitti"] = (out / "kitti.txt", [])
    rows = np.hstack([np.arange(len(T_cam0))[:, None], T_cam0[:, :3, :4].reshape(-1, 12)])
    np.savetxt(out / "indexed.txt", rows, fmt="%.17g")  # kitti-odom-eval: frame + 12 values
    forms["kitti-indexed"] = (out / "indexed.txt", [])
    np.save(out / "cam0.npy", T_cam0)
    forms["npy"] = (out / "cam0.npy", [])
    forms["dump-folder"] = (root / "gt" / "00", [])
    forms["dump-poses.txt"] = (root / "gt" / "00" / "poses.txt", [])
    depth = gt_arrays(root)[0]
    np.savez(out / "00.npz", depth=depth, poses=T_cam2, intrinsics=K)
    forms["dump-npz"] = (out / "00.npz", [])
    folder = out / "npydump" / "00"
    (folder / "depth").mkdir(parents=True)
    np.save(folder / "depth" / "000000.npy", depth[0])
    np.save(folder / "poses.npy", T_cam2)
    forms["dump-poses.npy"] = (folder / "poses.npy", [])
    monst3r = out / "monst3r"
    monst3r.mkdir()
    write_tum(monst3r / "pred_traj.txt", T_cam2, scalar_first=True)
    forms["monst3r-pred_traj"] = (monst3r / "pred_traj.txt", ["--quat-order", "wxyz"])
    cam0 = out / "cam0dump"
    cam0.mkdir()
    np.savez(cam0 / "00.npz", depth=depth, poses=T_cam0, intrinsics=K)
    forms["dump-camera0"] = (cam0 / "00.npz", ["--dump-camera", "P0"])
    return forms


@pytest.fixture(scope="module")
def forms(root, tmp_path_factory):
    return pred_forms(root, tmp_path_factory.mktemp("pose_forms"))


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("form", ["tum", "kitti", "kitti-indexed", "npy", "dump-folder", "dump-poses.txt",
                                  "dump-npz", "dump-poses.npy", "monst3r-pred_traj",
                                  "dump-camera0"])
def test_exact_trajectory_scores_zero(root, forms, form, preset, capsys):
    pred, extra = forms[form]
    r = ok(["pose", "--gt", root / "poses" / "00.txt", "--pred", pred, "--preset", preset,
            *extra], capsys)
    m = r["metrics"]
    assert m["n_poses"] == 16
    for key in ("ate_rmse", "rpe_trans_rmse", "rpe_rot_rmse_deg"):
        assert m[key] <= ZERO, (form, preset, key, m[key])


def test_exact_under_align_none_every_camera_form(root, forms, capsys):
    """Defect 8: a dump's own poses.txt scores as its folder does (camera 2), unaligned."""
    for form in ("dump-folder", "dump-poses.txt", "dump-poses.npy", "monst3r-pred_traj"):
        pred, extra = forms[form]
        r = ok(["pose", "--gt", root / "poses" / "00.txt", "--pred", pred, "--align", "none",
                *extra], capsys)
        assert r["metrics"]["ate_rmse"] <= ZERO, form
        assert "camera 2" in r["inputs"]["sequences"]["00"]["gt_camera"], form


def test_random_sim3_is_removed_by_sim3_alignment(root, tmp_path, capsys):
    rng = np.random.default_rng(3)
    T = cam0_poses(root)
    R = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    t, s = rng.normal(scale=5.0, size=3), 0.37
    moved = T.copy()
    moved[:, :3, :3] = R @ T[:, :3, :3]
    moved[:, :3, 3] = s * (T[:, :3, 3] @ R.T) + t
    write_kitti_poses(tmp_path / "sim3.txt", moved)
    for preset in PRESETS:
        r = ok(["pose", "--gt", root / "poses" / "00.txt", "--pred", tmp_path / "sim3.txt",
                "--preset", preset], capsys)
        m = r["metrics"]
        assert m["ate_rmse"] <= 1e-9 and m["rpe_rot_rmse_deg"] <= 1e-6, preset
        assert r["per_sequence"]["00"]["sim3_scale"] == \
            pytest.approx(1 / s, rel=1e-9)


def test_known_offset_without_alignment(root, tmp_path, capsys):
    """align none: a constant world offset d gives ATE = |d| at every pose, RPE 0."""
    T = cam0_poses(root)
    d = np.array([0.3, -0.4, 1.2])
    moved = T.copy()
    moved[:, :3, 3] += d
    write_kitti_poses(tmp_path / "off.txt", moved)
    m = ok(["pose", "--gt", root / "poses" / "00.txt", "--pred", tmp_path / "off.txt",
            "--align", "none"], capsys)["metrics"]
    assert m["ate_rmse"] == pytest.approx(np.linalg.norm(d), abs=1e-9)
    assert m["ate_std"] <= 1e-9 and m["rpe_trans_rmse"] <= 1e-9


def test_defect2_monst3r_preset_reads_pred_traj_scalar_first(root, forms, capsys):
    pred, _ = forms["monst3r-pred_traj"]
    r = ok(["pose", "--preset", "monst3r", "--gt", root / "poses" / "00.txt", "--pred", pred],
           capsys)
    assert r["metrics"]["rpe_trans_rmse"] <= ZERO and r["metrics"]["rpe_rot_rmse_deg"] <= ZERO
    assert r["inputs"]["sequences"]["00"]["pred_quat_order"] == "wxyz"
    assert r["config"]["quat_order"] is None  # not stated: the preset's rule for its file


def test_defect2_pred_traj_without_a_stated_order_is_refused(root, forms, capsys):
    pred, _ = forms["monst3r-pred_traj"]
    refused(["pose", "--gt", root / "poses" / "00.txt", "--pred", pred], capsys,
            "pred_traj.txt", "--quat-order wxyz")
    from vlrc_eval.protocols.pose import job_from_options, run

    with pytest.raises(ConventionError, match="scalar first"):
        run(job_from_options(gt=root / "poses" / "00.txt", pred=pred))


def test_wrong_quaternion_order_is_refused(root, forms, capsys):
    """A TUM (xyzw) file named pred_traj.txt under the monst3r preset (read wxyz), and
    MonST3R's file renamed and read as TUM: refused with the order that fits; stated
    explicitly, the user's order is read."""
    tum = forms["tum"][0].parent / "tum_named" / "pred_traj.txt"
    tum.parent.mkdir(exist_ok=True)
    tum.write_bytes(forms["tum"][0].read_bytes())
    refused(["pose", "--preset", "monst3r", "--gt", root / "poses" / "00.txt", "--pred", tum],
            capsys, "--quat-order xyzw")
    pred, _ = forms["monst3r-pred_traj"]
    renamed = pred.parent / "traj.txt"
    renamed.write_bytes(pred.read_bytes())
    refused(["pose", "--gt", root / "poses" / "00.txt", "--pred", renamed], capsys,
            "--quat-order wxyz")
    r = ok(["pose", "--gt", root / "poses" / "00.txt", "--pred", pred, "--quat-order", "xyzw"],
           capsys)
    assert r["metrics"]["rpe_rot_rmse_deg"] > 0.1


def test_defect12_dump_named_without_npz_suffix(root, forms, tmp_path, capsys):
    pred, _ = forms["dump-npz"]
    bare = pred.with_suffix("")
    r = ok(["pose", "--gt", root / "poses" / "00.txt", "--pred", bare], capsys)
    assert r["metrics"]["ate_rmse"] <= ZERO
    d = ok(["depth", "--gt", root / "gt" / "00", "--pred", bare, "--preset", "none"], capsys)
    assert d["metrics"]["abs_rel"] <= 1e-6
    k = ok(["intrinsics", "--gt", root / "sequences" / "00" / "calib.txt", "--pred", bare],
           capsys)
    assert k["metrics"]["afe_px"] <= ZERO
    from vlrc_eval.io.dumps import PredictionDump, list_sequences

    assert list_sequences(bare) == {"00": pred}  # kitti-seg, consistency, query, check
    assert PredictionDump.open(bare).path == pred


def test_defect12_evaluate_pose_takes_arrays(root):
    import vlrc_eval
    from vlrc_eval.errors import ConfigError, ShapeError

    T = cam0_poses(root)
    ev = vlrc_eval.evaluate_pose(gt=T, pred=T * np.array([1, 1, 1, 1.0]))
    assert ev["ate_rmse"] <= ZERO and ev.metrics["n_poses"] == 16
    with pytest.raises(ShapeError, match=r"\(N, 4, 4\)"):
        vlrc_eval.evaluate_pose(gt=T, pred=T[:, :3, 3])
    with pytest.raises(ConfigError, match="two paths or two arrays"):
        vlrc_eval.evaluate_pose(gt=root / "poses" / "00.txt", pred=T)
    with pytest.raises(ConfigError, match="T_world_cam"):
        vlrc_eval.evaluate_pose(gt=T, pred=object())


@pytest.fixture(scope="module")
def converted(root, tmp_path_factory):
    """convert --from FMT output (folder and .npz) of the exact camera-2 geometry."""
    from _conformance import CONVERT_FORMATS, model_files
    from vlrc_eval.cli.main import main

    out = tmp_path_factory.mktemp("pose_convert")
    depth, T, K = gt_arrays(root)
    dumps = {}
    for fmt in CONVERT_FORMATS:
        src = model_files(fmt, out / "raw" / fmt, depth[:, ::4, ::4], T, K)
        for layout, name in (("folder", "00"), ("npz", "00.npz")):
            dump = out / f"{fmt}-{layout}" / name
            with pytest.raises(SystemExit) as exc:
                main(["convert", "--from", fmt, str(src), str(dump), "-q"])
            assert exc.value.code == 0
            dumps[f"{fmt}-{layout}"] = dump
    return dumps


@pytest.mark.parametrize("layout", ["folder", "npz"])
@pytest.mark.parametrize("fmt", ["vggt", "monst3r", "cut3r", "dust3r", "mast3r", "npy"])
def test_every_convert_output_scores_zero(root, converted, fmt, layout, capsys):
    """VGGT's world-to-camera extrinsics, MonST3R / CUT3R's scalar-first pred_traj.txt,
    DUSt3R's cams2world, plain npy: each converted dump of the exact trajectory, against
    camera-0 KITTI ground truth (moved to camera 2), unaligned."""
    m = ok(["pose", "--gt", root / "poses" / "00.txt", "--pred", converted[f"{fmt}-{layout}"],
            "--align", "none"], capsys)["metrics"]
    assert m["ate_rmse"] <= ZERO and m["rpe_rot_rmse_deg"] <= 1e-6, (fmt, layout, m)
