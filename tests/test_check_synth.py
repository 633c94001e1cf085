"""Done-when of ``check`` on the synthetic street: it names the right mistake for each broken
dump (inverted poses, disparity, halved intrinsics, OpenGL axes) and passes the exact dump --
on the images (photometric, and with the feature model) and without them (depth agreement)."""
from __future__ import annotations

import json

import pytest

from _synth_dumps import make_street
from vlrc_eval.cli.main import main
from vlrc_eval.protocols.check import CheckConfig, CheckJob, findings_of, run

EXPECTED = {"inverted": "poses-inverted", "disparity": "depth-is-disparity",
            "halved-K": "intrinsics-resolution", "opengl": "opengl-axes"}


@pytest.fixture(scope="module")
def street(tmp_path_factory):
    root = tmp_path_factory.mktemp("synth_check")
    return root, make_street(root)


@pytest.mark.parametrize("mode", ["photometric", "photometric+feature", "depth-only"])
def test_check_names_each_mistake(street, mode):
    root, dumps = street
    model = root / "models" / "synth_clip.onnx" if mode == "photometric+feature" else None
    kitti = None if mode == "depth-only" else root
    config = CheckConfig(test_pairs=4)
    for name in ("exact",) + tuple(EXPECTED):
        result = run(CheckJob(pred=dumps[name], kitti=kitti, model=model, cache=root / "cache",
                              config=config))
        errors = [f.code for f in findings_of(result) if f.severity == "error"]
        if name == "exact":
            assert result.metrics["usable"] and errors == []
            assert "conventions" in [f.code for f in findings_of(result) if f.severity == "ok"]
        else:
            assert errors == [EXPECTED[name]], (name, errors)
            assert not result.metrics["usable"]


def test_noisy_poses_are_no_convention_mistake(street):
    root, dumps = street
    for name in ("noise-0.2", "noise-0.4"):
        for kitti in (root, None):
            result = run(CheckJob(pred=dumps[name], kitti=kitti,
                                  config=CheckConfig(test_pairs=4)))
            assert [f.code for f in findings_of(result) if f.severity == "error"] == [], name


def test_check_cli_exit_codes(street, capsys):
    root, dumps = street
    with pytest.raises(SystemExit) as exc:
        main(["check", str(dumps["exact"]), "--kitti", str(root), "--test-pairs", "3", "-q"])
    out = capsys.readouterr().out
    assert exc.value.code == 0 and "usable" in out
    with pytest.raises(SystemExit) as exc:
        main(["check", str(dumps["inverted"]), "--kitti", str(root), "--test-pairs", "3",
              "--format", "json", "-q"])
    assert exc.value.code == 1
    data = json.loads(capsys.readouterr().out)
    assert data["metrics"]["usable"] is False
    codes = [f["code"] for f in data["per_sequence"]["00"]["findings"]]
    assert "poses-inverted" in codes
    fix = next(f["fix"] for f in data["per_sequence"]["00"]["findings"]
               if f["code"] == "poses-inverted")
    assert "invert every pose" in fix
