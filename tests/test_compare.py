"""``vlrc-eval compare``: directions, tolerances, verdicts, refusals, exit codes.

Verdicts are checked against a plain reference written here; results are real depth results
(from generated data) and hand-made results of the pose / intrinsics / kitti-seg /
consistency schemas (whose protocols land separately), built on the same envelope.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from vlrc_eval.cli.main import main
from vlrc_eval.errors import ConfigError, FileFormatError, IncompatibleStateError
from vlrc_eval.io.results import read_result, write_result
from vlrc_eval.metrics.directions import Tolerance
from vlrc_eval.protocols.compare import (CompareConfig, compare_paths, compare_results,
                                         default_tolerance, direction_of, judge,
                                         parse_tolerance, parse_tolerance_options,
                                         summary_table)
from vlrc_eval.protocols.depth import DepthConfig, DepthJob, run
from vlrc_eval.schema import Result

from _depth_data import make_frames, write_npy


def run_cli(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


# --- hand-made results of the other schemas ---------------------------------------------

def pose_result(ate=0.10, rpe=0.02, rot=0.5, seqs=("00", "01"), config=None) -> Result:
    per_seq = {s: {"ate_rmse": ate * (1 + i), "rpe_trans_rmse": rpe, "rpe_rot_rmse_deg": rot,
                   "sim3_scale": 2.0 + i, "n_poses": 100}
               for i, s in enumerate(seqs)}
    metrics = {"ate_rmse": float(np.mean([m["ate_rmse"] for m in per_seq.values()])),
               "rpe_trans_rmse": rpe, "rpe_rot_rmse_deg": rot, "kitti_t_err_pct": 1.5,
               "kitti_r_err_deg_per_100m": 0.4, "n_sequences": len(seqs)}
    return Result(command="pose", config=config or {"align": "sim3", "delta": 1, "shard": "0/1"},
                  metrics=metrics, per_sequence=per_seq)


def seg_result(miou=0.40, road_iou=0.9, car_iou=0.5, sky=None) -> Result:
    per_class = [{"name": "road", "iou": road_iou, "acc": 0.95, "support": 1000},
                 {"name": "car", "iou": car_iou, "acc": 0.6, "support": 200},
                 {"name": "sky", "iou": sky, "acc": None, "support": 0}]
    return Result(command="kitti-seg", config={"window": 10, "fusion": "mean-logits"},
                  metrics={"miou": miou, "macc": 0.5, "overall_acc": 0.8},
                  per_sequence={"00": {"miou": miou, "macc": 0.5}}, per_class=per_class)


def intrinsics_result(afe=12.0, rfe=0.02) -> Result:
    return Result(command="intrinsics", config={"scale_to_gt": True},
                  metrics={"afe_px": afe, "afe_fx_px": afe, "afe_fy_px": afe, "rfe": rfe})


def consistency_result(vlrc=0.2, photometric=0.1) -> Result:
    return Result(command="consistency", config={"pairs": "window", "window": 10},
                  metrics={"vlrc": vlrc, "photometric": photometric, "n_pairs": 45})


@pytest.fixture(scope="module")
def depth_results(tmp_path_factory):
    """(base, same, worse): real depth results; ``worse`` has noisier predictions."""
    root = tmp_path_factory.mktemp("depth")
    gts, preds = make_frames(n=3, seed=0)
    _, noisy = make_frames(n=3, seed=0)
    rng = np.random.default_rng(1)
    noisy = [p * np.exp(0.3 * rng.standard_normal(p.shape)).astype(np.float32) for p in noisy]
    gt_dir = write_npy(root / "gt", gts)
    config = DepthConfig.from_preset("kitti")
    base = run(DepthJob(gt=gt_dir, pred=write_npy(root / "pred", preds), config=config))
    same = run(DepthJob(gt=gt_dir, pred=write_npy(root / "pred2", preds), config=config))
    worse = run(DepthJob(gt=gt_dir, pred=write_npy(root / "noisy", noisy), config=config))
    return base, same, worse


# --- directions and tolerances -------------------------------------------------------------

@pytest.mark.parametrize("name, direction", [
    ("abs_rel", "lower"), ("sq_rel", "lower"), ("rmse", "lower"), ("silog", "lower"),
    ("delta1", "higher"), ("delta3", "higher"), ("miou", "higher"), ("macc", "higher"),
    ("iou", "higher"), ("overall_acc", "higher"), ("ate_rmse", "lower"),
    ("rpe_rot_mean_deg", "lower"), ("kitti_t_err_pct", "lower"), ("afe_px", "lower"),
    ("rfe", "lower"), ("vlrc", "lower"), ("photometric", "lower"), ("n_frames", "info"),
    ("sim3_scale", "info"), ("support", "info"), ("frobnicity", None)])
def test_directions(name, direction):
    assert direction_of(name) == direction


@pytest.mark.parametrize("name, level, tol", [
    # fractions: 0.01 points over a result, 0.05 points for one class (docs/compare.md)
    ("delta1", "overall", Tolerance(abs=1e-4)), ("miou", "sequence", Tolerance(abs=1e-4)),
    ("geometry_loss", "overall", Tolerance(abs=1e-4)), ("iou", "class", Tolerance(abs=5e-4)),
    ("acc", "class", Tolerance(abs=5e-4)),
    # counts: 0.1 %
    ("n_frames", "overall", Tolerance(rel=1e-3)), ("support", "class", Tolerance(rel=1e-3)),
    ("pixels", "class", Tolerance(rel=1e-3)), ("n_lidar_points_mean", "overall",
                                              Tolerance(rel=1e-3)),
    # units: 0.1 % with a floor of a micro-unit
    ("ate_rmse", "overall", Tolerance(abs=1e-6, rel=1e-3)),
    ("rpe_trans_mean", "sequence", Tolerance(abs=1e-6, rel=1e-3)),
    ("rmse", "overall", Tolerance(abs=1e-6, rel=1e-3)),
    ("afe_fx_px", "overall", Tolerance(abs=1e-6, rel=1e-3)),
    ("rpe_rot_mean_deg", "overall", Tolerance(abs=1e-6, rel=1e-3)),
    # unitless errors and unknown names: 0.1 % with a 1e-9 floor
    ("abs_rel", "overall", Tolerance(abs=1e-9, rel=1e-3)),
    ("sim3_scale", "sequence", Tolerance(abs=1e-9, rel=1e-3)),
    ("frobnicity", "overall", Tolerance(abs=1e-9, rel=1e-3)),
    ("id", "class", Tolerance())])
def test_default_tolerances_per_kind(name, level, tol):
    assert default_tolerance(name, level) == tol


def test_every_metric_of_the_baseline_has_a_kind_of_its_own():
    """No metric of the committed baseline falls through to the default kind by accident."""
    import json
    from pathlib import Path

    from vlrc_eval.metrics.directions import KIND_EXACT, KIND_PATTERNS
    from fnmatch import fnmatchcase

    names = set()
    for path in (Path(__file__).resolve().parents[1] / "ci" / "baseline").rglob("*.json"):
        data = json.loads(path.read_text())
        groups = [data["metrics"], *[v for v in data["per_sequence"].values()
                                     if isinstance(v, dict)], *data["per_class"]]
        names |= {k for g in groups for k, v in g.items()
                  if isinstance(v, (int, float)) and not isinstance(v, bool)}
    unknown = sorted(n for n in names if n not in KIND_EXACT
                     and not any(fnmatchcase(n, p) for p, _ in KIND_PATTERNS))
    assert not unknown


@pytest.mark.parametrize("text, tol", [("0.002", Tolerance(abs=0.002)),
                                       ("1%", Tolerance(rel=0.01)),
                                       ("2.5e-3", Tolerance(abs=2.5e-3)),
                                       (" 0 ", Tolerance(abs=0.0)),
                                       ("1e-9, 0.5%", Tolerance(abs=1e-9, rel=0.005)),
                                       ("2%,0.1", Tolerance(abs=0.1, rel=0.02))])
def test_parse_tolerance(text, tol):
    assert parse_tolerance(text) == tol


@pytest.mark.parametrize("item", ["abs_rel", "abs_rel=", "=0.1", "abs_rel=abc", "x=-1",
                                  "x=nan", "x=inf%", "x=1,2", "x=1%,2%", "x=1,"])
def test_bad_tolerance_option(item):
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        parse_tolerance_options([item])


def test_bad_direction_and_level():
    with pytest.raises(ConfigError, match="higher, lower, info"):
        CompareConfig(directions=(("x", "up"),))
    with pytest.raises(ConfigError, match="overall, sequence, class"):
        CompareConfig(levels=("frames",))


def reference_status(before, after, direction, tol_abs, tol_rel):
    """Plain restatement of docs/compare.md's verdict rule."""
    if direction is None:
        return "unknown"
    if before is None or after is None:
        if before is None and after is None:
            return "ok"
        if after is None and direction != "info":
            return "regressed"
        return "changed"
    if abs(after - before) <= max(tol_abs, tol_rel * abs(before)):
        return "ok"
    if direction == "info":
        return "changed"
    if direction == "higher":
        return "better" if after > before else "regressed"
    return "better" if after < before else "regressed"


def test_verdicts_against_reference():
    rng = np.random.default_rng(0)
    names = ["abs_rel", "delta1", "miou", "ate_rmse", "n_frames", "mystery"]
    for _ in range(2000):
        name = names[rng.integers(len(names))]
        before = float(rng.uniform(0, 2))
        step = float(rng.choice([0.0, 1e-5, 1e-4, 4e-4, 6e-4, 1e-3, 0.01]))
        after = before + step * float(rng.choice([-1, 1]))
        if rng.random() < 0.05:
            before = None
        if rng.random() < 0.05:
            after = None
        direction = direction_of(name)
        tol = default_tolerance(name) if direction else Tolerance()
        got = judge(name, before, after, CompareConfig())["status"]
        assert got == reference_status(before, after, direction, tol.abs, tol.rel), \
            (name, before, after)


def test_combined_tolerance_is_the_larger():
    config = CompareConfig(tolerances=parse_tolerance_options(["*=1e-9,1%"]))
    assert judge("ate_rmse", 0.0, 5e-10, config)["status"] == "ok"     # the floor
    assert judge("ate_rmse", 0.0, 2e-9, config)["status"] == "regressed"
    assert judge("ate_rmse", 1.0, 1.009, config)["status"] == "ok"     # the relative part
    assert judge("ate_rmse", 1.0, 1.011, config)["status"] == "regressed"


def test_overrides_last_match_wins():
    config = CompareConfig(tolerances=parse_tolerance_options(["*=0", "ate_*=10%"]),
                           directions=(("mystery", "higher"), ("mys*", "lower")))
    assert config.tolerance("ate_rmse") == Tolerance(rel=0.1)
    assert config.tolerance("abs_rel", "class") == Tolerance(abs=0.0)
    assert config.direction("mystery") == "lower"
    assert judge("mystery", 1.0, 0.5, config)["status"] == "better"
    assert judge("abs_rel", 0.1, 0.1 + 1e-12, config)["status"] == "regressed"
    assert judge("ate_rmse", 0.1, 0.109, config)["status"] == "ok"


# --- depth results --------------------------------------------------------------------------

def test_depth_same_is_ok(depth_results):
    base, same, _ = depth_results
    out = compare_results(base, same)
    assert out.command == "compare"
    assert out.metrics["regressed"] is False
    assert out.metrics["n_regressed"] == 0 and out.metrics["n_compared"] > 0
    wheres = {r["where"] for r in out.state["rows"]}
    assert "overall" in wheres and any(w.startswith("seq ") for w in wheres)
    shared = {k for k, v in base.metrics.items() if isinstance(v, (int, float))}
    overall = {r["metric"] for r in out.state["rows"] if r["where"] == "overall"}
    assert overall == shared


def test_depth_worse_regresses(depth_results):
    base, _, worse = depth_results
    out = compare_results(base, worse)
    status = {r["metric"]: r["status"] for r in out.state["rows"] if r["where"] == "overall"}
    assert worse.metrics["abs_rel"] > base.metrics["abs_rel"]
    assert status["abs_rel"] == "regressed" and status["rmse"] == "regressed"
    assert status["delta1"] == "regressed"
    assert out.metrics["regressed"] is True
    back = compare_results(worse, base)
    assert {r["metric"]: r["status"] for r in back.state["rows"]
            if r["where"] == "overall"}["abs_rel"] == "better"
    assert back.metrics["regressed"] is False


def test_depth_other_config_refused(depth_results, tmp_path):
    base, _, _ = depth_results
    other = base.replace(config={**base.config, "align": "scale"})
    with pytest.raises(IncompatibleStateError, match="configurations differ.*align.*--force"):
        compare_results(base, other)
    forced = compare_results(base, other, CompareConfig(force=True))
    assert forced.stats["warnings"] and "--force" in forced.stats["warnings"][0]
    sharded = base.replace(config={**base.config, "shard": "merged"})
    assert compare_results(base, sharded).metrics["regressed"] is False


def test_other_command_refused(depth_results):
    base, _, _ = depth_results
    with pytest.raises(IncompatibleStateError, match="commands differ.*'depth' vs 'pose'"):
        compare_results(base, pose_result())


# --- other schemas -------------------------------------------------------------------------

def test_pose_schema():
    out = compare_results(pose_result(), pose_result(ate=0.12))
    rows = {(r["where"], r["metric"]): r for r in out.state["rows"]}
    assert rows[("overall", "ate_rmse")]["status"] == "regressed"
    assert rows[("seq 01", "ate_rmse")]["status"] == "regressed"
    assert rows[("overall", "rpe_rot_rmse_deg")]["status"] == "ok"
    assert rows[("seq 00", "sim3_scale")]["direction"] == "info"
    better = compare_results(pose_result(), pose_result(ate=0.05))
    assert better.metrics["n_better"] >= 3 and not better.metrics["regressed"]


def test_pose_sequence_missing_is_reported():
    """A dropped sequence covers less: a regression (issue 23, defect 5), unless the subset
    is allowed; then only what both cover is compared."""
    out = compare_results(pose_result(), pose_result(seqs=("00",)))
    assert "seq 01" in out.state["only_base"]
    assert out.metrics["regressed"] and out.metrics["covers_less"]
    allowed = compare_results(pose_result(), pose_result(seqs=("00",)),
                              CompareConfig(allow_subset=True))
    assert not allowed.metrics["regressed"]


def test_kitti_seg_schema_per_class():
    out = compare_results(seg_result(), seg_result(miou=0.38, road_iou=0.95, car_iou=0.4))
    rows = {(r["where"], r["metric"]): r["status"] for r in out.state["rows"]}
    assert rows[("overall", "miou")] == "regressed"
    assert rows[("class road", "iou")] == "better"
    assert rows[("class car", "iou")] == "regressed"
    assert rows[("class sky", "iou")] == "ok"  # undefined in both
    assert rows[("class road", "support")] == "ok"
    only_overall = compare_results(seg_result(), seg_result(car_iou=0.1),
                                   CompareConfig(levels=("overall",)))
    assert not only_overall.metrics["regressed"]
    assert {r["where"] for r in only_overall.state["rows"]} == {"overall"}


def test_metric_becoming_undefined_regresses():
    out = compare_results(seg_result(), seg_result(miou=None))
    rows = {(r["where"], r["metric"]): r["status"] for r in out.state["rows"]}
    assert rows[("overall", "miou")] == "regressed"
    out = compare_results(seg_result(), seg_result(sky=0.3))
    assert {(r["where"], r["metric"]): r["status"] for r in out.state["rows"]}[
        ("class sky", "iou")] == "changed"


def test_intrinsics_and_consistency_schemas():
    out = compare_results(intrinsics_result(), intrinsics_result(afe=11.0, rfe=0.03))
    rows = {r["metric"]: r["status"] for r in out.state["rows"]}
    assert rows == {"afe_px": "better", "afe_fx_px": "better", "afe_fy_px": "better",
                    "rfe": "regressed"}
    out = compare_results(consistency_result(), consistency_result(vlrc=0.25))
    rows = {r["metric"]: r["status"] for r in out.state["rows"]}
    assert rows["vlrc"] == "regressed" and rows["photometric"] == "ok"
    assert rows["n_pairs"] == "ok"


def test_unknown_direction_not_judged():
    base = Result(command="x", metrics={"mystery": 1.0})
    out = compare_results(base, base.replace(metrics={"mystery": 5.0}))
    assert out.state["rows"][0]["status"] == "unknown"
    assert not out.metrics["regressed"]
    forced = compare_results(base, base.replace(metrics={"mystery": 5.0}),
                             CompareConfig(directions=(("mystery", "lower"),)))
    assert forced.metrics["regressed"]


def test_result_roundtrip_and_table(tmp_path):
    out = compare_results(pose_result(), pose_result(ate=0.2))
    path = write_result(out, tmp_path / "cmp.json")
    again = read_result(path)
    assert again.command == "compare" and again.state == json.loads(out.to_json())["state"]
    rows, columns, title = summary_table(again)
    assert "regressed" in title
    assert any(r["status"] == "REGRESSED" for r in rows)
    changes, _, _ = summary_table(again, only_changes=True)
    assert all(r["status"] != "ok" for r in changes) and len(changes) < len(rows)


# --- files, folders and the CLI --------------------------------------------------------------

def write_pair(tmp_path, base, new, names=("base.json", "new.json")):
    return write_result(base, tmp_path / names[0]), write_result(new, tmp_path / names[1])


def test_cli_exit_codes(depth_results, tmp_path, capsys):
    base, same, worse = depth_results
    b, s = write_pair(tmp_path, base, same, ("b.json", "s.json"))
    w = write_result(worse, tmp_path / "w.json")
    code, out, err = run_cli(["compare", str(b), str(s)], capsys)
    assert code == 0 and "compare:" in out and "0 regressed" in out
    code, out, err = run_cli(["compare", str(b), str(w), "--only-changes"], capsys)
    assert code == 1 and "REGRESSED" in out and "regressed:" in err
    # a generous tolerance makes the same pair pass
    code, _, _ = run_cli(["compare", str(b), str(w), "--tol", "*=1000%", "-q"], capsys)
    assert code == 0


def test_cli_formats_and_output(tmp_path, capsys):
    b, n = write_pair(tmp_path, pose_result(), pose_result(ate=0.2))
    code, out, _ = run_cli(["compare", str(b), str(n), "--format", "json", "-o",
                            str(tmp_path / "c.json")], capsys)
    assert code == 1
    assert json.loads(out)["schema"] == "vlrc-eval/compare"
    assert read_result(tmp_path / "c.json").metrics["regressed"] is True
    code, out, _ = run_cli(["compare", str(b), str(n), "--format", "csv"], capsys)
    assert out.splitlines()[0].startswith("where,metric,direction,before,after")
    code, out, _ = run_cli(["compare", str(b), str(n), "--format", "markdown"], capsys)
    assert out.startswith("| where |")


def test_cli_refusal_is_one_line(tmp_path, capsys):
    b, n = write_pair(tmp_path, pose_result(), seg_result())
    code, out, err = run_cli(["compare", str(b), str(n)], capsys)
    assert code == 1
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1
    assert "--force" in err
    code, out, err = run_cli(["compare", str(b), str(n), "--force"], capsys)
    assert code == 0 and "compared anyway" in err


def test_cli_higher_is_better(tmp_path, capsys):
    b, n = write_pair(tmp_path, Result(command="x", metrics={"score": 0.5}),
                      Result(command="x", metrics={"score": 0.4}))
    code, _, err = run_cli(["compare", str(b), str(n)], capsys)
    assert code == 0 and "direction unknown for score" in err
    code, _, _ = run_cli(["compare", str(b), str(n), "--higher-is-better", "score"], capsys)
    assert code == 1
    code, _, _ = run_cli(["compare", str(b), str(n), "--lower-is-better", "score"], capsys)
    assert code == 0


def test_folders(tmp_path):
    (tmp_path / "base" / "sub").mkdir(parents=True)
    (tmp_path / "new" / "sub").mkdir(parents=True)
    write_result(pose_result(), tmp_path / "base" / "pose.json")
    write_result(seg_result(), tmp_path / "base" / "sub" / "seg.json")
    write_result(pose_result(), tmp_path / "new" / "pose.json")
    write_result(seg_result(miou=0.3), tmp_path / "new" / "sub" / "seg.json")
    out = compare_paths(tmp_path / "base", tmp_path / "new")
    assert out.inputs["files"] == ["pose.json", "sub/seg.json"]
    bad = [r for r in out.state["rows"] if r["status"] == "regressed"]
    assert bad and all(r["file"] == "sub/seg.json" for r in bad)
    rows, columns, _ = summary_table(out)
    assert columns[0].key == "file"
    (tmp_path / "new" / "pose.json").unlink()
    with pytest.raises(FileFormatError, match="pose.json.*no such file"):
        compare_paths(tmp_path / "base", tmp_path / "new")


def test_folder_and_file_mixed_or_empty(tmp_path):
    write_result(pose_result(), tmp_path / "a.json")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileFormatError, match="two result files or two folders"):
        compare_paths(tmp_path / "empty", tmp_path / "a.json")
    (tmp_path / "empty2").mkdir()
    with pytest.raises(FileFormatError, match="result JSON files"):
        compare_paths(tmp_path / "empty", tmp_path / "empty2")


def test_missing_and_broken_files(tmp_path):
    write_result(pose_result(), tmp_path / "a.json")
    with pytest.raises(FileFormatError, match="no such file"):
        compare_paths(tmp_path / "a.json", tmp_path / "missing.json")
    (tmp_path / "broken.json").write_text("{not json")
    with pytest.raises(FileFormatError, match="invalid JSON"):
        compare_paths(tmp_path / "a.json", tmp_path / "broken.json")
