"""Which sequences count, and one rotation tolerance (issue "never a silently wrong number",
situations 8, 9 and 10), through the CLI."""
from __future__ import annotations

import numpy as np
import pytest

from _street import copy, make_street, ok, refused
from vlrc_eval.geometry.transforms import ROTATION_TOL, rotation_defect
from vlrc_eval.io.numeric_rows import read_kitti_poses, write_kitti_poses


@pytest.fixture(scope="module")
def street(tmp_path_factory):
    return make_street(tmp_path_factory.mktemp("street") / "A", seed=0)


def _noisy(T: np.ndarray, seed: int, sigma: float) -> np.ndarray:
    out = T.copy()
    out[:, :3, 3] += np.random.default_rng(seed).normal(scale=sigma, size=(len(T), 3))
    return out


def test_pose_counts_every_ground_truth_sequence(street, tmp_path, capsys):
    # situation 9: pose evaluated only the predicted sequences (a method that dumps only its
    # good sequences got a better mean)
    T = read_kitti_poses(street / "poses" / "00.txt")
    gt, pred = tmp_path / "gt", tmp_path / "pred"
    for name, sigma in (("good", 0.001), ("bad", 0.5)):
        write_kitti_poses(gt / f"{name}.txt", T)
    write_kitti_poses(pred / "good.txt", _noisy(T, 1, 0.001))
    refused(["pose", "--gt", gt, "--pred", pred], capsys, str(pred),
            "none for bad", "--sequences")
    r = ok(["pose", "--gt", gt, "--pred", pred, "--sequences", "good"], capsys)
    assert list(r["per_sequence"]) == ["good"] and r["metrics"]["n_sequences"] == 1
    write_kitti_poses(pred / "bad.txt", _noisy(T, 2, 0.5))
    both = ok(["pose", "--gt", gt, "--pred", pred], capsys)
    assert both["metrics"]["ate_rmse"] > 10 * r["metrics"]["ate_rmse"]
    # a prediction without ground truth is not scored, and the result says so
    write_kitti_poses(pred / "extra.txt", T)
    extra = ok(["pose", "--gt", gt, "--pred", pred], capsys)
    assert extra["inputs"]["unscored"] == ["extra"]
    assert extra["metrics"] == both["metrics"]


def test_one_ground_truth_for_several_predictions_needs_gt_for_all(street, tmp_path, capsys):
    # situation 9: intrinsics broadcast one GT to every sequence without a word
    K = "718.856 718.856 607.1928 185.2157\n"
    pred = tmp_path / "pred"
    pred.mkdir()
    for name in ("00", "01"):
        (pred / f"{name}.txt").write_text(K * 3)
    gt = tmp_path / "gt.txt"
    gt.write_text(K)
    refused(["intrinsics", "--gt", gt, "--pred", pred, "--pred-size", "1241x376",
             "--gt-size", "1241x376"], capsys, "gt.txt", "2 predicted sequences",
            "--gt-for-all")
    r = ok(["intrinsics", "--gt", gt, "--pred", pred, "--pred-size", "1241x376",
            "--gt-size", "1241x376", "--gt-for-all"], capsys)
    assert list(r["per_sequence"]) == ["00", "01"] and r["metrics"]["afe_px"] == 0.0
    # pose: the same rule
    T = read_kitti_poses(street / "poses" / "00.txt")
    for name in ("00", "01"):
        write_kitti_poses(tmp_path / "traj" / f"{name}.txt", T)
    refused(["pose", "--gt", street / "poses" / "00.txt", "--pred", tmp_path / "traj"],
            capsys, "--gt-for-all")


def test_depth_needs_every_ground_truth_sequence(street, tmp_path, capsys):
    gt = tmp_path / "gt"
    for name in ("00", "01"):
        copy(street / "gt" / "00", gt / name)
    pred = tmp_path / "pred"
    copy(street / "gt" / "00", pred / "00")
    refused(["depth", "--gt", gt, "--pred", pred], capsys, "none for 01", "--sequences")
    r = ok(["depth", "--gt", gt, "--pred", pred, "--sequences", "00"], capsys)
    assert list(r["per_sequence"]) == ["00"] and r["metrics"]["abs_rel"] < 1e-9
    refused(["depth", "--gt", gt, "--pred", pred, "--sequences", "07"], capsys,
            "--sequences", "07")


def test_kitti_seg_needs_every_ground_truth_sequence(street, tmp_path, capsys):
    kitti = tmp_path / "kitti"
    copy(street / "sequences", kitti / "sequences")
    copy(street / "sequences" / "00", kitti / "sequences" / "01")
    args = ["kitti-seg", "--kitti", kitti, "--pred", street / "gt", "--model",
            street / "models" / "synth_clip.onnx", "--text-embeddings",
            street / "models" / "synth_clip_text.npz", "--labels", street / "labels",
            "--cache", tmp_path / "cache"]
    refused(args, capsys, "none for 01", "--sequences")
    r = ok(args + ["--sequences", "00"], capsys)
    assert list(r["per_sequence"]) == ["00"]


def test_intrinsics_of_unknown_grid_size_is_an_error(tmp_path, capsys):
    # situation 8: a 518-px VGGT K was "taken to be at the GT image size" (AFE in the hundreds)
    (tmp_path / "vggt.txt").write_text("300.1 300.1 259 78\n")
    (tmp_path / "gt.txt").write_text("718.856 718.856 607.1928 185.2157\n")
    refused(["intrinsics", "--gt", tmp_path / "gt.txt", "--pred", tmp_path / "vggt.txt",
             "--gt-size", "1241x376"], capsys, "vggt.txt", "image size the predicted K is for",
            "--pred-size")
    r = ok(["intrinsics", "--gt", tmp_path / "gt.txt", "--pred", tmp_path / "vggt.txt",
            "--gt-size", "1241x376", "--pred-size", "518x157"], capsys)
    assert r["metrics"]["afe_fx_px"] == pytest.approx(abs(300.1 * 1241 / 518 - 718.856))


def _rotated(T: np.ndarray, defect: float) -> np.ndarray:
    """T with frame 2's rotation block off by ``defect`` (max |R^T R - I| ~ defect)."""
    out = T.copy()
    out[2, :3, :3] *= 1.0 + defect / 2
    assert rotation_defect(out[2, :3, :3]) == pytest.approx(defect, rel=0.01)
    return out


@pytest.mark.parametrize("defect", [5e-4, 2e-5])
def test_one_rotation_tolerance_for_pose_and_kitti_seg(street, tmp_path, capsys, defect):
    # situation 10: kitti-seg accepted rotations off by 1e-3, pose refused 1e-4
    dump = copy(street / "gt" / "00", tmp_path / "pred" / "00")
    T = _rotated(read_kitti_poses(dump / "poses.txt"), defect)
    write_kitti_poses(dump / "poses.txt", T)
    pose = ["pose", "--gt", street / "poses" / "00.txt", "--pred", dump]
    seg = ["kitti-seg", "--kitti", street, "--pred", tmp_path / "pred", "--model",
           street / "models" / "synth_clip.onnx", "--text-embeddings",
           street / "models" / "synth_clip_text.npz", "--labels", street / "labels",
           "--cache", tmp_path / "cache"]
    if defect > ROTATION_TOL:
        refused(pose, capsys, "(pose 2)", f"<= {ROTATION_TOL:g}")
        refused(seg, capsys, "frame 2", f"<= {ROTATION_TOL:g}")
    else:
        ok(pose, capsys)
        ok(seg, capsys)
