"""The kitti-seg, make-labels and make-evalset commands as a user runs them."""
import json

import pytest

from _seg_scenes import PERFECT_SIDECAR, make_conv_model, write_kitti_scene
from vlrc_eval.cli.main import main


def _run(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    return write_kitti_scene(tmp_path_factory.mktemp("cli"), n_frames=8)


def _base(scene, tmp_path):
    return ["kitti-seg", "--kitti", scene.kitti, "--pred", scene.pred, "--model", scene.model,
            "--labels", scene.labels, "--cache", tmp_path / "cache", "--window", "4", "-q"]


def test_table_and_json(scene, tmp_path, capsys):
    code, out, err = _run(_base(scene, tmp_path), capsys)
    assert code == 0, err
    assert "mean (mIoU / mAcc)" in out and "100.0" in out and "road" in out
    code, out, _ = _run(_base(scene, tmp_path) + ["--format", "json", "-o", tmp_path / "r.json"],
                        capsys)
    data = json.loads(out)
    assert data["schema"] == "vlrc-eval/kitti-seg" and data["schema_version"] == 1
    assert data["metrics"]["miou"] == 1.0 and data["metrics"]["macc"] == 1.0
    assert data["per_class"][0] == {"name": "road", "iou": 1.0, "acc": 1.0,
                                    "support": data["per_class"][0]["support"]}
    assert data["per_class"][1]["iou"] is None
    assert data["stats"]["model_runs"] == 0  # the first run filled the cache
    assert json.loads((tmp_path / "r.json").read_text()) == data
    for fmt, marker in (("csv", "name,iou,acc,support"), ("markdown", "| class"),
                        ("latex", r"\toprule")):
        _, out, _ = _run(_base(scene, tmp_path) + ["--format", fmt], capsys)
        assert marker in out


def test_shards_merge_on_the_command_line(scene, tmp_path, capsys):
    outs = []
    for i in range(2):
        path = tmp_path / f"s{i}.json"
        code, _, err = _run(_base(scene, tmp_path) + ["--shard", f"{i}/2", "-o", path], capsys)
        assert code == 0, err
        outs.append(path)
    _run(_base(scene, tmp_path) + ["-o", tmp_path / "all.json"], capsys)
    code, out, err = _run(["merge", *outs, "--format", "json"], capsys)
    assert code == 0, err
    merged = json.loads(out)
    whole = json.loads((tmp_path / "all.json").read_text())
    assert merged["state"]["confusion"] == whole["state"]["confusion"]
    assert merged["metrics"] == whole["metrics"]


def test_make_labels_and_make_evalset(scene, tmp_path, capsys):
    seg = make_conv_model(tmp_path / "seg.onnx", sidecar=PERFECT_SIDECAR)
    code, out, err = _run(["make-labels", "--kitti", scene.kitti, "--labeler", seg,
                           "--out-dir", tmp_path / "labels", "--cache", tmp_path / "cache",
                           "-o", tmp_path / "ml.json", "-q"], capsys)
    assert code == 0, err
    first = json.loads((tmp_path / "ml.json").read_text())
    assert first["schema"] == "vlrc-eval/make-labels" and first["schema_version"] == 1
    assert first["metrics"] == {"n_frames": 8, "n_sequences": 1}
    assert first["per_sequence"] == {"00": {"n_frames": 8}}
    assert first["stats"]["computed"] == 8 and first["stats"]["cached"] == 0
    assert first["inputs"]["labeler_sha256"] and first["config"] == {"frames": None}
    table = out.splitlines()  # the default table: one row per sequence and the total
    assert table[0].startswith("make-labels: ") and table[-1].split() == ["all", "8", "8", "0"]
    # a second export runs no network (labels cached by content) and rewrites every PNG,
    # whatever the folder held: the folder is an export, never read back
    (tmp_path / "labels" / "00" / "000003.png").write_bytes(b"stale")
    code, out, _ = _run(["make-labels", "--kitti", scene.kitti, "--labeler", seg,
                         "--out-dir", tmp_path / "labels", "--cache", tmp_path / "cache",
                         "--format", "json", "-q"], capsys)
    again = json.loads(out)
    assert again["stats"]["computed"] == 0 and again["stats"]["cached"] == 8
    assert (tmp_path / "labels" / "00" / "000003.png").read_bytes()[:4] == b"\x89PNG"
    # the same inputs give the same result, apart from stats (computed now or cached)
    assert {k: v for k, v in again.items() if k != "stats"} == \
        {k: v for k, v in first.items() if k != "stats"}
    code, out, err = _run(["make-evalset", "--kitti", scene.kitti, "--labels",
                           tmp_path / "labels", "--out-dir", tmp_path / "es", "--format",
                           "json", "-o", tmp_path / "es.json", "-q"], capsys)
    assert code == 0, err
    made = json.loads(out)
    assert made == json.loads((tmp_path / "es.json").read_text())
    assert made["schema"] == "vlrc-eval/make-evalset"
    assert made["metrics"]["n_points"] == sum(len(u) for u in scene.uv)
    assert made["metrics"]["n_frames"] == 8
    assert made["per_sequence"]["00"]["n_points"] == made["metrics"]["n_points"]
    code, out, err = _run(["kitti-seg", "--kitti", scene.kitti, "--pred", scene.pred, "--model",
                           scene.model, "--evalset", tmp_path / "es", "--cache",
                           tmp_path / "cache", "--window", "4", "--format", "json", "-q"],
                          capsys)
    assert code == 0, err
    assert json.loads(out)["metrics"]["miou"] == 1.0
    code, _, err = _run(["make-evalset", "--kitti", scene.kitti, "--out-dir", tmp_path / "x"],
                        capsys)
    assert code == 1 and "--labels LABELS or --labeler" in err
