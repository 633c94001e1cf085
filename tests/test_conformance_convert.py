"""Conformance matrix, convert rows (docs/conformance.md): --overwrite replaces only the dump
it writes (issue 23, defect 6: it deleted everything in OUT, and SRC when SRC was OUT)."""
from __future__ import annotations

import numpy as np
import pytest

from _conformance import gt_arrays, model_files, ok, refused, street


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return street(tmp_path_factory)


@pytest.fixture
def src(root, tmp_path):
    depth, T, K = gt_arrays(root)
    return model_files("monst3r", tmp_path / "monst3r_out", depth[:3], T[:3], K)


def test_defect6_overwrite_replaces_only_a_dump(src, tmp_path, capsys):
    pred = tmp_path / "PRED"
    ok(["convert", "--from", "monst3r", src, pred / "00"], capsys)
    ok(["convert", "--from", "monst3r", src, pred / "01"], capsys)
    (pred / "notes.txt").write_text("keep me\n")
    refused(["convert", "--from", "monst3r", src, pred / "00"], capsys, "--overwrite")
    ok(["convert", "--from", "monst3r", src, pred / "00", "--overwrite"], capsys)
    # OUT = the folder of sequences (a slip): refused, nothing deleted
    refused(["convert", "--from", "monst3r", src, pred, "--overwrite"], capsys,
            "other entries: 00, 01, notes.txt", "PRED/<seq>")
    assert (pred / "notes.txt").read_text() == "keep me\n"
    assert (pred / "01" / "poses.npy").is_file() and (pred / "00" / "poses.npy").is_file()


def test_defect6_out_equal_to_or_holding_src_is_refused(src, tmp_path, capsys):
    before = sorted(p.name for p in src.iterdir())
    refused(["convert", "--from", "monst3r", src, src, "--overwrite"], capsys, "is SRC")
    refused(["convert", "--from", "monst3r", src, src.parent, "--overwrite"], capsys,
            "contains SRC")
    assert sorted(p.name for p in src.iterdir()) == before
    from vlrc_eval.errors import FileFormatError
    from vlrc_eval.io.converters.writer import write_dump

    with pytest.raises(FileFormatError, match="is SRC"):
        write_dump(src, 1, lambda i: np.ones((2, 2), np.float32), np.eye(4)[None],
                   np.eye(3)[None], np.zeros(1, np.int64), overwrite=True, src=src)


def test_overwrite_of_an_npz_dump(src, tmp_path, capsys):
    out = tmp_path / "00.npz"
    ok(["convert", "--from", "monst3r", src, out], capsys)
    ok(["convert", "--from", "monst3r", src, out, "--overwrite"], capsys)
    assert np.load(out)["depth"].shape[0] == 3
