"""Every written result records the software and CPU it was computed on (stats.environment),
as information: merge keeps the parts' environments, compare never judges them."""
from __future__ import annotations

import json
import platform

import numpy as np

from vlrc_eval.environment import environment, merged_environment
from vlrc_eval.io.results import read_result, write_result
from vlrc_eval.protocols.compare import compare_results
from vlrc_eval.protocols.common.merging import merged_stats
from vlrc_eval.schema import Result


def test_environment_names_python_numpy_and_the_cpu():
    env = environment()
    assert env["python"] == platform.python_version()
    assert env["packages"]["numpy"] == np.__version__
    assert isinstance(env["cpu"], str) and env["cpu"]
    json.dumps(env, allow_nan=False)  # plain JSON


def test_onnxruntime_providers_recorded_once_loaded():
    import onnxruntime

    assert environment()["onnxruntime_providers"] == onnxruntime.get_available_providers()


def test_written_result_carries_its_environment(tmp_path):
    path = write_result(Result(command="depth", metrics={"abs_rel": 0.1}), tmp_path / "r.json")
    assert read_result(path).stats["environment"]["packages"]["numpy"] == np.__version__


def test_merge_keeps_each_distinct_environment_and_compare_ignores_it():
    a = {"python": "3.11.7", "cpu": "AMD EPYC"}
    b = {"python": "3.11.7", "cpu": "Intel Xeon"}
    assert merged_environment([a, a]) == a
    assert merged_environment([a, b, a]) == [a, b]
    assert merged_environment([None, {}]) is None
    parts = [Result(command="pose", stats={"environment": e}) for e in (a, b)]
    assert merged_stats(parts)["environment"] == [a, b]
    base = Result(command="pose", metrics={"ate_rmse": 1.0}, stats={"environment": a})
    new = Result(command="pose", metrics={"ate_rmse": 1.0}, stats={"environment": b})
    out = compare_results(base, new)
    assert [r["status"] for r in out.state["rows"]] == ["ok"]


def test_printed_and_written_result_are_the_same(tmp_path):
    """--format json prints to_json(); -o writes it: one environment, the same bytes."""
    r = Result(command="pose", metrics={"ate_rmse": 0.5})
    path = write_result(r, tmp_path / "r.json")
    assert path.read_text() == r.to_json()
    carried = Result(command="pose", stats={"environment": {"cpu": "other"}})
    assert json.loads(carried.to_json())["stats"]["environment"] == {"cpu": "other"}
