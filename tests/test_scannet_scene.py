"""ScanNet scene folders read directly and ``make-gt scannet``, against a plain port of ScanNet's
BenchmarkScripts/3d_helpers/export_train_mesh_for_evaluation.py (read_aggregation,
read_segmentation, the label and instance loops; util.read_label_mapping), on the rooms of
``vlrc-eval synth --scene room``; and the synthetic predictions' known effects."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from _street import cli
from vlrc_eval.errors import ConfigError, FileFormatError
from vlrc_eval.io.scannet3d import read_ids
from vlrc_eval.io.scannet_scene import read_ply_labels, scene_ids, read_label_map
from vlrc_eval.protocols import inst3d, seg3d
from vlrc_eval.protocols.synth.room import job_from_options, run


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    out = tmp_path_factory.mktemp("room")
    run(job_from_options(out, n_scenes=2, seed=3))
    return out


def export_reference(scene_dir, tsv, label_to):
    """export_train_mesh_for_evaluation.py's export(), label and instance, loop for loop."""
    name = scene_dir.name
    with open(tsv) as f:
        label_map = {row["raw_category"]: int(row[label_to])
                     for row in csv.DictReader(f, delimiter="\t")}
    data = json.loads((scene_dir / f"{name}.aggregation.json").read_text())
    object_id_to_segs, label_to_segs = {}, {}
    for g in data["segGroups"]:
        object_id = g["objectId"] + 1
        object_id_to_segs[object_id] = g["segments"]
        if g["label"] in label_to_segs:
            label_to_segs[g["label"]].extend(g["segments"])
        else:
            label_to_segs[g["label"]] = list(g["segments"])
    seg_idx = json.loads((scene_dir / f"{name}_vh_clean_2.0.010000.segs.json").read_text())
    seg_to_verts = {}
    for i, s in enumerate(seg_idx["segIndices"]):
        seg_to_verts.setdefault(s, []).append(i)
    n = len(seg_idx["segIndices"])
    label_ids = np.zeros(n, dtype=np.uint32)
    for label, segs in label_to_segs.items():
        for seg in segs:
            label_ids[seg_to_verts[seg]] = label_map[label]
    instance_ids = np.zeros(n, dtype=np.uint32)
    for object_id, segs in object_id_to_segs.items():
        for seg in segs:
            instance_ids[seg_to_verts[seg]] = object_id
    return label_ids.astype(np.int64), label_ids.astype(np.int64) * 1000 + instance_ids


@pytest.mark.parametrize("bench,column", [("scannet20", "nyu40id"), ("scannet200", "id")])
def test_scene_ids_equal_the_export_script(room, bench, column):
    tsv = room / "scannetv2-labels.combined.tsv"
    for scene_dir in sorted((room / "scans").iterdir()):
        want_sem, want_inst = export_reference(scene_dir, tsv, column)
        sem, inst = scene_ids(scene_dir, read_label_map(tsv, column), tsv)
        assert np.array_equal(sem, want_sem) and np.array_equal(inst, want_inst)
        if bench == "scannet20":
            ply = read_ply_labels(scene_dir / f"{scene_dir.name}_vh_clean_2.labels.ply")
            assert np.array_equal(ply, want_sem)
        s = scene_dir.name
        assert np.array_equal(read_ids(room / "gt" / bench / "semantic" / f"{s}.txt"),
                              want_sem)
        assert np.array_equal(read_ids(room / "gt" / bench / "instance" / f"{s}.txt"),
                              want_inst)


def test_make_gt_cli_and_scans_read_directly(room, tmp_path, capsys):
    code, out, err = cli(["make-gt", "scannet", "--scans", room / "scans", "--benchmark",
                          "scannet200", "--out-dir", tmp_path / "gt", "-q"], capsys)
    assert code == 0, err
    for f in (room / "gt" / "scannet200" / "instance").iterdir():
        assert (tmp_path / "gt" / "instance" / f.name).read_text() == f.read_text()
    for bench in ("scannet20", "scannet200"):
        pred = room / "pred" / bench
        a = seg3d.run(seg3d.job_from_options(gt=room / "scans", pred=pred / "semantic_noisy",
                                             benchmark=bench))
        b = seg3d.run(seg3d.job_from_options(gt=room / "gt" / bench / "semantic",
                                             pred=pred / "semantic_noisy", benchmark=bench))
        assert a.metrics == b.metrics and a.per_class == b.per_class
        i = inst3d.run(inst3d.job_from_options(gt=room / "scans", pred=pred / "instance",
                                               benchmark=bench))
        j = inst3d.run(inst3d.job_from_options(gt=room / "gt" / bench / "instance",
                                               pred=pred / "instance_npz", benchmark=bench))
        assert i.metrics == j.metrics and i.metrics["ap"] is not None


def test_synth_predictions_have_their_known_effects(room):
    for bench in ("scannet20", "scannet200"):
        exact = seg3d.run(seg3d.job_from_options(gt=room / "scans",
                                                 pred=room / "pred" / bench / "semantic_exact",
                                                 benchmark=bench))
        assert exact.metrics["miou"] == exact.metrics["overall_acc"] == 1.0
    feats = seg3d.run(seg3d.job_from_options(
        gt=room / "scans", pred=room / "pred" / "scannet20" / "features",
        text_embeddings=room / "pred" / "scannet20" / "text.npz"))
    assert feats.metrics["miou"] == 1.0
    b200 = seg3d.run(seg3d.job_from_options(gt=room / "scans", benchmark="scannet200",
                                            pred=room / "pred" / "scannet200" / "semantic_exact"))
    assert all(b200.metrics[f"{g}_miou"] == 1.0 for g in ("head", "common", "tail"))


def test_scans_errors(room, tmp_path, capsys):
    code, _, err = cli(["seg3d", "--benchmark", "matterport21", "--gt", room / "scans", "--pred",
                        room / "pred" / "scannet20" / "semantic_exact"], capsys)
    assert code == 1 and "ScanNet scene folders are read for scannet20 and scannet200" in err
    import shutil

    scans = tmp_path / "scans"
    shutil.copytree(room / "scans", scans)
    with pytest.raises(FileFormatError, match="scannetv2-labels.combined.tsv in this folder"):
        seg3d.run(seg3d.job_from_options(gt=scans, benchmark="scannet200",
                                         pred=room / "pred" / "scannet200" / "semantic_exact"))
    code, _, err = cli(["synth", tmp_path / "r", "--scene", "room", "--width", "100"], capsys)
    assert code == 1 and "--width: expected only --seed and --n-scenes" in err
    with pytest.raises(ConfigError, match="--n-scenes"):
        job_from_options(tmp_path / "x", n_scenes=0)


def test_every_metric_has_a_direction_and_compare_runs(room, tmp_path, capsys):
    from vlrc_eval.api import evaluate
    from vlrc_eval.protocols.compare import direction_of

    pred = room / "pred" / "scannet200"
    ev = evaluate("seg3d", gt=room / "scans", pred=pred / "semantic_noisy",
                  benchmark="scannet200")
    ei = evaluate("inst3d", gt=room / "scans", pred=pred / "instance", benchmark="scannet200")
    names = set(ev.metrics) | set(ei.metrics)
    names |= {k for r in ev.per_class + ei.per_class for k in r if k != "class"}
    assert {n for n in names if direction_of(n) is None} == set()
    assert direction_of("head_ap50") == "higher" and direction_of("tail_miou") == "higher"
    ei.save(tmp_path / "a.json")
    code, out, err = cli(["compare", tmp_path / "a.json", tmp_path / "a.json"], capsys)
    assert code == 0, err
