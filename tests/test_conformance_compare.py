"""Conformance matrix, compare rows (docs/conformance.md): a result covering fewer sequences,
frames or points than its baseline fails the gate unless --allow-subset (issue 23, defect 5),
and every metric any command writes has a direction (defect 11: a walk over every command's
result keys on the street).
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from _conformance import cli, gt_arrays, ok, street
from vlrc_eval.protocols.compare import CompareConfig, metric_groups


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return street(tmp_path_factory)


def pose_pair(root, tmp_path, capsys):
    """Pose results over sequences 00 and 01 (two copies of the street, one noisier), and over
    00 only."""
    from vlrc_eval.io.trajectories import write_kitti_poses

    T = gt_arrays(root)[1]
    gt, pred = tmp_path / "gt", tmp_path / "pred"
    gt.mkdir()
    pred.mkdir()
    rng = np.random.default_rng(0)
    for name, sigma in (("00", 0.01), ("01", 0.5)):
        write_kitti_poses(gt / f"{name}.txt", T)
        noisy = T.copy()
        noisy[:, :3, 3] += rng.normal(scale=sigma, size=(len(T), 3))
        write_kitti_poses(pred / f"{name}.txt", noisy)
    both = tmp_path / "both.json"
    ok(["pose", "--gt", gt, "--pred", pred, "-o", both], capsys)
    one = tmp_path / "one.json"
    ok(["pose", "--gt", gt, "--pred", pred, "--sequences", "00", "-o", one], capsys)
    return both, one


def test_defect5_dropped_sequence_fails_the_gate(root, tmp_path, capsys):
    both, one = pose_pair(root, tmp_path, capsys)
    code, out, err = cli(["compare", both, one], capsys)
    assert code == 1 and "NEW covers less than BASE" in err and "seq 01 is not in NEW" in err
    code, out, err = cli(["compare", both, one, "--allow-subset", "--format", "json"], capsys)
    r = json.loads(out)
    assert code == 0 and not r["metrics"]["regressed"]
    assert {row["where"] for row in r["state"]["rows"]} == {"seq 00"}  # only what both cover
    assert r["metrics"]["n_better"] == 0


def test_defect5_fewer_frames_or_points_fail_the_gate(root, tmp_path, capsys):
    gt = root / "gt" / "00"
    full, part = tmp_path / "full.json", tmp_path / "part.json"
    ok(["depth", "--gt", gt, "--pred", gt, "--preset", "none", "-o", full], capsys)
    ok(["depth", "--gt", gt, "--pred", gt, "--preset", "none", "--shard", "0/2", "-o", part],
       capsys)
    code, _, err = cli(["compare", full, part], capsys)
    assert code == 1 and "n_frames 16 -> 8" in err
    code, _, _ = cli(["compare", full, part, "--allow-subset"], capsys)
    assert code == 0
    code, _, _ = cli(["compare", part, full], capsys)  # covering more is fine
    assert code == 0


def results_of_every_command(root, tmp_path, capsys) -> dict:
    """command -> result dict, each run on the street."""
    gt, models = root / "gt", root / "models"
    out = {}
    common = ["--kitti", root, "--pred", gt, "--cache", tmp_path / "cache"]
    out["depth"] = ok(["depth", "--gt", gt / "00", "--pred", gt / "00"], capsys)
    out["pose"] = ok(["pose", "--gt", root / "poses" / "00.txt", "--pred", gt / "00",
                      "--preset", "kitti-odometry"], capsys)
    out["intrinsics"] = ok(["intrinsics", "--gt", root / "sequences" / "00" / "calib.txt",
                            "--pred", gt / "00"], capsys)
    out["kitti-seg"] = ok(["kitti-seg", *common, "--model", models / "synth_segformer.onnx",
                           "--labels", root / "labels", "--frames", "4:6", "--ladder"], capsys)
    out["consistency"] = ok(["consistency", *common, "--model", models / "synth_clip.onnx",
                             "--frames", "4:5", "--pairs", "adjacent", "--pixel-stride", "4",
                             "--photometric"], capsys)
    out["query"] = ok(["query", *common, "--sequences", "00", "--model", models / "synth_clip.onnx",
                       "--text-embeddings", models / "synth_clip_text.npz", "--text", "car",
                       "--frames", "4:6", "--labels", root / "labels", "--out-dir",
                       tmp_path / "q", "--no-pictures"], capsys)
    out["label-agreement"] = ok(["label-agreement", "--kitti", root, "--lidar-labels", root,
                                 "--labels", root / "labels", "--frames", "4:6"], capsys)
    out["check"] = ok(["check", gt, "--kitti", root], capsys)
    out["make-evalset"] = ok(["make-evalset", "--kitti", root, "--labels", root / "labels",
                              "--frames", "4:6", "--out-dir", tmp_path / "evalset"], capsys)
    out["synth"] = json.loads((root / "synth.json").read_text())
    return out


def test_defect11_every_metric_any_command_writes_has_a_direction(root, tmp_path, capsys):
    from vlrc_eval.schema import Result

    config = CompareConfig()
    unknown = {}
    for command, data in results_of_every_command(root, tmp_path, capsys).items():
        result = Result.from_dict(data)
        for where, values in metric_groups(result, ("overall", "sequence", "class")):
            for name in values:
                if config.direction(name) is None:
                    unknown.setdefault(command, set()).add(name)
    assert not unknown, unknown


def test_defect11_ladder_rungs_and_coverage_are_compared(root, tmp_path, capsys):
    """kitti-seg's nested tables (coverage, the ladder's rungs) are compared by their own
    names (never before: only flat numbers were)."""
    from vlrc_eval.schema import Result

    r = Result.from_dict(ok(["kitti-seg", "--kitti", root, "--pred", root / "gt", "--cache",
                             tmp_path / "cache", "--model",
                             root / "models" / "synth_segformer.onnx", "--labels",
                             root / "labels", "--frames", "4:6", "--ladder"], capsys))
    names = dict(metric_groups(r, ("overall",)))["overall"]
    assert any(n.startswith("ladder.") and n.endswith(".miou") for n in names), sorted(names)
    assert "coverage.by_range.0-10 m.miou" in names
    config = CompareConfig()
    assert config.direction("coverage.by_range.0-10 m.miou") == "higher"
    assert config.direction("geometry_loss") == "lower"
