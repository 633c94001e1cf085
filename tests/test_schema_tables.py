"""Result envelope and table rendering."""
import json
import math

import numpy as np
import pytest

from vlrc_eval.errors import NonFiniteError

from vlrc_eval.errors import FileFormatError, SchemaError
from vlrc_eval.io.results import read_result, write_result
from vlrc_eval.io.tables import Column, render_table
from vlrc_eval.schema import Result


def test_round_trip_undefined_is_null_and_nan_is_an_error(tmp_path):
    r = Result(command="depth", config={"a": 1}, metrics={"x": np.float32(0.5), "y": None,
                                                          "z": np.int64(3)})
    write_result(r, tmp_path / "r.json")
    back = read_result(tmp_path / "r.json")
    assert back.metrics == {"x": 0.5, "y": None, "z": 3}
    assert back.to_json() == Result.from_dict(json.loads(r.to_json())).to_json()
    for bad in (math.nan, math.inf, np.float32(-np.inf)):
        broken = r.replace(state={"seq": {"frames": [{"sq": bad}]}})
        with pytest.raises(NonFiniteError, match=r"result\.state\.seq\.frames\[0\]\.sq: "
                           "expected a finite number"):
            write_result(broken, tmp_path / "nan.json")
        assert not (tmp_path / "nan.json").exists()


def test_unknown_key_and_bad_schema(tmp_path):
    with pytest.raises(SchemaError, match="unknown key"):
        Result.from_dict({"schema": "vlrc-eval/depth", "schema_version": 1, "extra": 1})
    with pytest.raises(SchemaError, match="'schema' of the form"):
        Result.from_dict({"schema": "evo", "schema_version": 1})
    with pytest.raises(SchemaError, match="'metrics' to be a JSON dict"):
        Result.from_dict({"schema": "vlrc-eval/depth", "schema_version": 1, "metrics": []})
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(FileFormatError, match="invalid JSON"):
        read_result(tmp_path / "bad.json")


def test_tables_all_formats():
    cols = [Column("name", "seq", "str"), Column("abs_rel", "AbsRel"),
            Column("delta1", "d1", "pct", 4), Column("n", "n", "int")]
    rows = [{"name": "a_b", "abs_rel": 0.1234, "delta1": 0.95, "n": 3},
            {"name": "c", "abs_rel": None, "delta1": 0.5, "n": 1}]
    table = render_table(rows, cols)
    assert "0.123" in table and "95.00" in table and "-" in table
    assert render_table(rows, cols, "csv").splitlines()[0] == "name,abs_rel,delta1,n"
    assert "| a_b |" in render_table(rows, cols, "markdown")
    latex = render_table(rows, cols, "latex")
    assert r"a\_b" in latex and r"d1 \%" in latex and r"\bottomrule" in latex


def test_atomic_files_get_normal_permissions(tmp_path):
    import os
    import stat

    from vlrc_eval.io.atomic import write_text

    write_text(tmp_path / "a.txt", "x")
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE((tmp_path / "a.txt").stat().st_mode) == 0o666 & ~mask
