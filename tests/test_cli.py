"""The CLI as a user meets it: commands, formats, exit codes, one-line errors."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from vlrc_eval.cli.main import main

from _depth_data import make_frames, write_npy


def run_cli(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


@pytest.fixture
def depth_dirs(tmp_path):
    gts, preds = make_frames(n=3, seed=0)
    return write_npy(tmp_path / "gt", gts), write_npy(tmp_path / "pred", preds)


def test_help_lists_commands(capsys):
    code, out, _ = run_cli(["--help"], capsys)
    assert code == 0
    assert "depth" in out and "merge" in out and "demo" in out


def test_help_is_light():
    # `vlrc-eval --help` must not import the heavy libraries (it stays instant).
    code = ("import sys; from vlrc_eval.cli.main import cli; "
            "import click\n"
            "try:\n    cli.main(['--help'], standalone_mode=False)\nexcept SystemExit: pass\n"
            "heavy = [m for m in ('numpy', 'open3d', 'onnxruntime', 'cv2', 'skimage', "
            "'matplotlib', 'numba') if m in sys.modules]\nprint('HEAVY=' + ','.join(heavy))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "Commands:" in out.stdout
    assert out.stdout.strip().splitlines()[-1] == "HEAVY="


@pytest.mark.parametrize("fmt, marker", [("table", "AbsRel"), ("csv", "abs_rel,"),
                                         ("markdown", "| sequence"), ("latex", r"\toprule"),
                                         ("json", '"schema": "vlrc-eval/depth"')])
def test_formats(depth_dirs, capsys, fmt, marker):
    gt, pred = depth_dirs
    code, out, _ = run_cli(["depth", "--gt", str(gt), "--pred", str(pred), "--format", fmt],
                           capsys)
    assert code == 0
    assert marker in out


def test_output_json_envelope(depth_dirs, tmp_path, capsys):
    gt, pred = depth_dirs
    target = tmp_path / "out" / "r.json"
    code, _, _ = run_cli(["depth", "--gt", str(gt), "--pred", str(pred), "-o", str(target),
                          "-q"], capsys)
    assert code == 0
    data = json.loads(target.read_text())
    for key in ("schema", "schema_version", "vlrc_eval_version", "config", "inputs", "metrics",
                "per_sequence", "per_class", "state"):
        assert key in data
    assert data["schema"] == "vlrc-eval/depth" and data["schema_version"] == 1
    assert 0 < data["metrics"]["abs_rel"] < 1 and data["metrics"]["n_frames"] == 3
    assert [p.name for p in target.parent.iterdir()] == ["r.json"]  # no temporary left


def test_same_inputs_byte_identical_json(depth_dirs, tmp_path, capsys):
    gt, pred = depth_dirs
    for name in ("a.json", "b.json"):
        run_cli(["depth", "--gt", str(gt), "--pred", str(pred), "-o", str(tmp_path / name),
                 "-q"], capsys)
    a = json.loads((tmp_path / "a.json").read_text())
    b = json.loads((tmp_path / "b.json").read_text())
    a["stats"] = b["stats"] = {}
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def test_bad_input_one_line_exit_1(tmp_path, capsys):
    code, out, err = run_cli(["depth", "--gt", str(tmp_path / "missing"), "--pred",
                              str(tmp_path)], capsys)
    assert code == 1
    assert err.count("\n") == 1 and err.startswith("error: ")
    assert "missing" in err and "Fix:" in err and "Traceback" not in err


def test_unknown_preset_exit_1(depth_dirs, capsys):
    gt, pred = depth_dirs
    code, _, err = run_cli(["depth", "--gt", str(gt), "--pred", str(pred), "--preset", "xx"],
                           capsys)
    assert code == 1 and "expected one of" in err


def test_usage_error_exit_2(capsys):
    code, _, err = run_cli(["depth", "--gt"], capsys)
    assert code == 2
    assert "requires an argument" in err or "Error" in err


def test_debug_shows_traceback(tmp_path, capsys):
    from vlrc_eval.errors import FileFormatError

    with pytest.raises(FileFormatError):
        main(["--debug", "depth", "--gt", str(tmp_path / "x"), "--pred", str(tmp_path)])


def test_merge_command(tmp_path, capsys):
    gts, preds = make_frames(n=4, seed=1)
    gt, pred = write_npy(tmp_path / "gt", gts), write_npy(tmp_path / "pred", preds)
    for i in range(2):
        run_cli(["depth", "--gt", str(gt), "--pred", str(pred), "--shard", f"{i}/2", "-o",
                 str(tmp_path / f"s{i}.json"), "-q"], capsys)
    run_cli(["depth", "--gt", str(gt), "--pred", str(pred), "-o", str(tmp_path / "all.json"),
             "-q"], capsys)
    code, _, _ = run_cli(["merge", str(tmp_path / "s0.json"), str(tmp_path / "s1.json"), "-o",
                          str(tmp_path / "m.json"), "-q"], capsys)
    assert code == 0
    merged = json.loads((tmp_path / "m.json").read_text())
    single = json.loads((tmp_path / "all.json").read_text())
    assert merged["metrics"] == single["metrics"]


def test_merge_refuses_other_schema_version(tmp_path, capsys):
    (tmp_path / "a.json").write_text(json.dumps({"schema": "vlrc-eval/depth",
                                                 "schema_version": 99}))
    code, _, err = run_cli(["merge", str(tmp_path / "a.json")], capsys)
    assert code == 1 and "schema_version 1" in err and str(tmp_path / "a.json") in err


def test_bad_shard_is_one_error_line(depth_dirs, capsys):
    """Read where the Job is built (the same check for the CLI and the API): exit 1."""
    gt, pred = depth_dirs
    code, _, err = run_cli(["depth", "--gt", str(gt), "--pred", str(pred), "--shard", "3/2"],
                           capsys)
    assert code == 1 and "--shard: expected I/N with 0 <= I < N" in err and err.count("\n") == 1


def test_save_vis_writes_pngs(depth_dirs, tmp_path, capsys):
    import cv2

    gt, pred = depth_dirs
    code, _, _ = run_cli(["depth", "--gt", str(gt), "--pred", str(pred), "--save-vis",
                          str(tmp_path / "vis"), "-q"], capsys)
    assert code == 0
    pngs = sorted((tmp_path / "vis").rglob("*.png"))
    assert len(pngs) == 3
    image = cv2.imread(str(pngs[0]))
    assert image is not None and image.shape[0] > 100 and image.std() > 10


def test_console_script_runs():
    out = subprocess.run([sys.executable, "-m", "vlrc_eval", "--version"], capture_output=True,
                         text=True)
    assert out.returncode == 0 and "vlrc-eval" in out.stdout
