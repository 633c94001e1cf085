"""The Python API (docs/api.md): the page's examples run, and the API gives the CLI's numbers.

Every ``python`` block of docs/api.md runs in order in one namespace inside an empty folder;
a block followed by an ``output`` block must print exactly that.
"""
from __future__ import annotations

import contextlib
import io
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import vlrc_eval
from vlrc_eval.api import DepthMetric, Evaluation, compare, evaluate, evaluate_depth, load
from vlrc_eval.errors import ConfigError, ShapeError
from vlrc_eval.protocols.depth import DepthConfig, DepthJob, run

from _depth_data import make_frames, write_npy

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"
BLOCK = re.compile(r"```(python|output)\n(.*?)```", re.S)


def doc_blocks():
    """[(code, expected_output_or_None)] in page order."""
    blocks = BLOCK.findall(DOC.read_text(encoding="utf-8"))
    out = []
    for i, (kind, text) in enumerate(blocks):
        if kind == "python":
            following = blocks[i + 1] if i + 1 < len(blocks) else None
            expected = following[1] if following and following[0] == "output" else None
            out.append((text, expected))
    return out


def test_doc_has_examples():
    blocks = doc_blocks()
    assert len(blocks) >= 6
    assert sum(expected is not None for _, expected in blocks) >= 6


def test_doc_examples_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__docs__"}
    for index, (code, expected) in enumerate(doc_blocks()):
        buffer = io.StringIO()
        with contextlib.redirect_stdout(buffer):
            exec(compile(code, f"docs/api.md block {index}", "exec"), namespace)
        if expected is not None:
            assert buffer.getvalue() == expected, f"docs/api.md block {index} printed:\n" \
                                                  f"{buffer.getvalue()}"


def test_import_is_light():
    code = ("import sys, vlrc_eval; from vlrc_eval import errors; "
            "print(','.join(m for m in ('numpy', 'cv2', 'open3d', 'onnxruntime', "
            "'vlrc_eval.api') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == ""


def test_root_forwards_api_names():
    assert vlrc_eval.evaluate_depth is evaluate_depth
    assert vlrc_eval.evaluate_pose.__name__ == "evaluate_pose"
    with pytest.raises(AttributeError, match="no attribute"):
        vlrc_eval.not_an_api_name


# --- same numbers as the CLI protocol --------------------------------------------------------

@pytest.fixture(scope="module")
def frames():
    return make_frames(n=4, seed=3)


def same_numbers(a: dict, b: dict):
    assert set(a) == set(b)
    for key in a:
        if a[key] is None or b[key] is None:
            assert a[key] is b[key], key
        else:
            assert a[key] == pytest.approx(b[key], rel=1e-12, abs=1e-15), key


@pytest.mark.parametrize("preset, options", [("kitti", {}), ("sintel", {}),
                                             ("nyu", {"crop": "none"}),
                                             ("kitti", {"average": "pixel"}),
                                             ("metric", {"align": "scale",
                                                         "align_scope": "sequence"})])
def test_arrays_equal_files(frames, tmp_path, preset, options):
    gts, preds = frames
    gt_dir, pred_dir = write_npy(tmp_path / "gt", gts), write_npy(tmp_path / "pred", preds)
    files = run(DepthJob(gt=gt_dir, pred=pred_dir,
                         config=DepthConfig.from_preset(preset, **options)))
    arrays = evaluate_depth({"gt": np.stack(gts)}, {"gt": preds}, preset=preset, **options)
    same_numbers(arrays.metrics, files.metrics)
    same_numbers(arrays.per_sequence["gt"], files.per_sequence["gt"])
    assert arrays.config == files.config


def test_accumulator_equals_one_pass(frames):
    gts, preds = frames
    metric = DepthMetric(preset="kitti")
    metric.update(np.stack(gts[:1]), np.stack(preds[:1]))
    metric.update(np.stack(gts[1:])[:, None], np.stack(preds[1:])[:, None])  # (B, 1, H, W)
    whole = evaluate_depth(gts, preds, preset="kitti", )
    same_numbers(metric.compute().metrics, {**whole.metrics})
    metric.reset()
    with pytest.raises(ConfigError, match="at least one update"):
        metric.compute()


class FakeTensor:
    """Duck-typed like a torch tensor on a device (detach / float / cpu / numpy)."""

    def __init__(self, array):
        self.array = np.asarray(array, dtype=np.float16)

    def detach(self):
        return self

    def float(self):
        return FakeTensor(self.array)

    def cpu(self):
        return self

    def numpy(self):
        return self.array.astype(np.float32)


def test_tensor_like_inputs(frames):
    gts, preds = frames
    metric = DepthMetric()
    metric.update(FakeTensor(np.stack(gts)), FakeTensor(np.stack(preds)))
    ref = evaluate_depth(np.stack(gts).astype(np.float16).astype(np.float32),
                         np.stack(preds).astype(np.float16).astype(np.float32))
    same_numbers(metric.compute().metrics, ref.metrics)


def test_evaluate_any_command_matches(frames, tmp_path):
    gts, preds = frames
    gt_dir, pred_dir = write_npy(tmp_path / "gt", gts), write_npy(tmp_path / "pred", preds)
    a = evaluate("depth", gt=gt_dir, pred=pred_dir, preset="nyu", min_depth=0.5,
                 crop="none")
    b = evaluate_depth(gt_dir, pred_dir, preset="nyu", min_depth=0.5, crop="none")
    same_numbers(a.metrics, b.metrics)
    assert a.config["min_depth"] == 0.5


# --- result objects -------------------------------------------------------------------------

def test_evaluation_object(frames, tmp_path):
    gts, preds = frames
    ev = evaluate_depth(gts, preds)
    assert isinstance(ev, Evaluation) and ev.command == "depth"
    assert "abs_rel" in ev and ev["abs_rel"] == ev.metrics["abs_rel"]
    with pytest.raises(KeyError, match="not a metric"):
        ev["miou"]
    assert "AbsRel" in ev.table() and ev.table("markdown").startswith("| sequence")
    assert repr(ev).startswith("Evaluation(depth: ")
    again = load(ev.save(tmp_path / "r.json"))
    assert again.to_dict() == ev.to_dict()
    cmp = again.compare(ev)
    assert not cmp.regressed and cmp.rows and "compare:" in cmp.table()
    assert load(cmp.save(tmp_path / "c.json")).regressed is False
    with pytest.raises(ConfigError, match="a command with a table"):
        Evaluation(ev.result.replace(command="nothing-here")).table()


# --- errors -----------------------------------------------------------------------------------

def test_errors(frames, tmp_path):
    gts, preds = frames
    with pytest.raises(ShapeError, match="as many predictions"):
        evaluate_depth(gts, preds[:2])
    with pytest.raises(ShapeError, match="the same sequence names"):
        evaluate_depth({"a": gts}, {"b": preds})
    with pytest.raises(ShapeError, match=r"\(H, W\), \(N, H, W\)"):
        evaluate_depth(np.zeros((1, 2, 3, 4, 5)), np.zeros((1, 2, 3, 4, 5)))
    with pytest.raises(ShapeError, match="numeric depth"):
        evaluate_depth(np.array([["a"]]), np.array([["b"]]))
    with pytest.raises(ShapeError, match="as many predictions"):
        evaluate_depth({"s": gts}, {"s": preds[:1]}, preset="sintel")
    with pytest.raises(ConfigError, match="two paths or two arrays"):
        evaluate_depth(str(tmp_path), preds)
    with pytest.raises(ConfigError, match="--preset"):
        evaluate_depth(gts, preds, preset="kitty")
    with pytest.raises(ConfigError, match="per-image alignment"):
        DepthMetric(preset="sintel")
    with pytest.raises(ConfigError, match="a vlrc_eval.Result"):
        Evaluation({"metrics": {}})
    with pytest.raises(ConfigError, match="an Evaluation, a Result"):
        compare(42, 43)


def test_evaluate_errors(tmp_path):
    with pytest.raises(ConfigError, match="one of .*depth"):
        evaluate("no-such-command")
    with pytest.raises(ConfigError, match="evaluate\\('demo'\\): expected a command with a result"):
        evaluate("demo")
    with pytest.raises(ConfigError, match="one of .*preset"):
        evaluate("depth", gt="a", pred="b", frobnicate=1)
    with pytest.raises(ConfigError, match="--align: expected one of median"):
        evaluate("depth", gt="a", pred="b", align="sideways")
    with pytest.raises(ConfigError, match="the arguments of vlrc-eval depth"):
        evaluate("depth", "a", "b")
    with pytest.raises(ConfigError, match="--shard: expected I/N"):
        evaluate("depth", gt="a", pred="b", shard="2/2")


def test_evaluate_command_not_installed(monkeypatch):
    from vlrc_eval.api import protocol_function
    from vlrc_eval.protocols.common import registry

    monkeypatch.setitem(registry.JOB_COMMANDS, "future", "vlrc_eval.protocols.no_such_module")
    evaluate_future = protocol_function("future")
    assert evaluate_future.__name__ == "evaluate_future"
    with pytest.raises(ConfigError, match="no 'future' command"):
        evaluate_future(gt="a", pred="b")


def test_evaluate_runs_no_command_line(monkeypatch, tmp_path):
    """The API calls the protocol: click never parses anything and no temporary result file
    is written (the CLI's entry points are not even used)."""
    import click

    def refuse(*args, **kwargs):
        raise AssertionError("the API ran a click command")

    import tempfile

    monkeypatch.setattr(click.Command, "main", refuse)
    monkeypatch.setattr(tempfile, "TemporaryDirectory", refuse)
    from vlrc_eval.io.trajectories import write_kitti_poses

    poses = np.tile(np.eye(4), (10, 1, 1))
    poses[:, 0, 3] = np.arange(10) * 0.5
    poses[:, 2, 3] = np.sin(np.arange(10) / 3.0)
    write_kitti_poses(tmp_path / "gt.txt", poses)
    write_kitti_poses(tmp_path / "pred.txt", poses)
    ev = vlrc_eval.evaluate_pose(gt=tmp_path / "gt.txt", pred=tmp_path / "pred.txt")
    assert ev.command == "pose" and ev["ate_rmse"] < 1e-9
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gt.txt", "pred.txt"]


def test_protocol_function_passes_options(tmp_path, capsys):
    """evaluate_pose (one line in api.py) gives what `vlrc-eval pose ... -o` writes, flags
    included (an on/off pair given False)."""
    import importlib.util
    import json

    from vlrc_eval.cli.main import COMMANDS, main
    from vlrc_eval.io.trajectories import write_kitti_poses

    if importlib.util.find_spec(COMMANDS["pose"][0]) is None:
        pytest.skip("the pose command is not installed")
    rng = np.random.default_rng(0)
    gt = np.tile(np.eye(4), (30, 1, 1))
    gt[:, 0, 3] = np.cumsum(rng.uniform(0.5, 1.0, 30))
    gt[:, 2, 3] = np.sin(np.arange(30) / 5.0)
    pred = gt.copy()
    pred[:, :3, 3] = 0.5 * gt[:, :3, 3] + rng.normal(scale=0.01, size=(30, 3))
    write_kitti_poses(tmp_path / "gt.txt", gt)
    write_kitti_poses(tmp_path / "pred.txt", pred)
    api = vlrc_eval.evaluate_pose(gt=tmp_path / "gt.txt", pred=tmp_path / "pred.txt",
                                  align="sim3", all_pairs=False, delta=2)
    with pytest.raises(SystemExit):
        main(["pose", "--gt", str(tmp_path / "gt.txt"), "--pred", str(tmp_path / "pred.txt"),
              "--align", "sim3", "--consecutive-pairs", "--delta", "2", "-q",
              "-o", str(tmp_path / "cli.json")])
    capsys.readouterr()
    cli = json.loads((tmp_path / "cli.json").read_text())
    assert api.config == cli["config"]
    same_numbers(api.metrics, cli["metrics"])
    assert api["ate_rmse"] < 0.05
