"""The project's own metric-regression gate: the demo's results against ci/baseline/.

Runs ``vlrc-eval demo`` into a temporary folder and compares every result JSON under
ci/baseline/ with the file of the same relative path there. Any shift of any metric beyond a
relative 1e-6 (absolute 1e-12 near zero), in either direction, fails: a change to the toolkit that moves a number is
caught here first. When the shift is intended, run ``ci/update_baseline.sh`` and commit the
new baseline with the change (docs/ci-recipe.md).
"""
from __future__ import annotations

from pathlib import Path

import pytest

from vlrc_eval.cli.main import main
from vlrc_eval.protocols.compare import (CompareConfig, compare_paths,
                                         parse_tolerance_options, summary_table)
from vlrc_eval.io.tables import render_table

BASELINE = Path(__file__).resolve().parents[1] / "ci" / "baseline"
DEMO_ARGS = ["demo", "--out-dir", "demo", "--quiet"]
# relative 1e-6 (float32 round-off across machines), with a 1e-12 floor for metrics that are
# zero up to round-off (the ATE of an exact dump)
CI_TOLERANCE = ["*=1e-12,0.0001%"]
# Every metric is judged as "info": the gate asks whether anything moved, whichever way and
# whatever the metric (counts of the synthetic scene included), not whether it got worse.
CI_DIRECTIONS = (("*", "info"),)


def gate_config() -> CompareConfig:
    return CompareConfig(tolerances=parse_tolerance_options(CI_TOLERANCE),
                         directions=CI_DIRECTIONS)


def test_baseline_is_committed():
    files = sorted(BASELINE.rglob("*.json"))
    assert files, "ci/baseline/ holds no result; run ci/update_baseline.sh"


def test_demo_matches_baseline(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # relative --out, as ci/update_baseline.sh does
    with pytest.raises(SystemExit) as exc:
        main(DEMO_ARGS)
    assert exc.value.code == 0, capsys.readouterr().err
    capsys.readouterr()
    result = compare_paths(BASELINE, tmp_path / "demo", gate_config())
    rows, columns, _ = summary_table(result, only_changes=True)
    moved = render_table(rows, columns) if rows else ""
    assert result.metrics["n_ok"] > 0
    assert not rows, ("the demo's metrics moved against ci/baseline/ (intended? run "
                      "ci/update_baseline.sh and commit the new baseline):\n" + moved)
    assert not result.state["only_base"] and not result.state["only_new"], \
        "the demo's metrics differ in kind from ci/baseline/; run ci/update_baseline.sh"


def test_gate_catches_a_shift(tmp_path, monkeypatch, capsys):
    """The same gate fails when one metric moves by more than the tolerance."""
    import json
    import shutil

    shifted = tmp_path / "shifted"
    shutil.copytree(BASELINE, shifted)
    path = sorted(shifted.rglob("*.json"))[0]
    data = json.loads(path.read_text())
    key = next(k for k, v in data["metrics"].items()
               if isinstance(v, float) and not k.startswith("n_") and v != 0)
    data["metrics"][key] *= 1.0 + 1e-4
    path.write_text(json.dumps(data))
    result = compare_paths(BASELINE, shifted, gate_config())
    moved = [r for r in result.state["rows"] if r["status"] != "ok"]
    assert [(r["where"], r["metric"]) for r in moved] == [("overall", key)]
