"""kitti-seg tells why, on the synthetic street: SemanticKITTI labels, the geometry ladder, the
label oracle, coverage; each against a plain computation, and merges equal one run."""
from __future__ import annotations

import json
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from _seg_scenes import plain_fused_logits
from _synth_dumps import make_street
from vlrc_eval.cityscapes import CLASSES
from vlrc_eval.errors import ConfigError, IncompatibleStateError
from vlrc_eval.protocols.kitti_seg import KittiSegConfig, KittiSegJob, merge_results, run

REPO = Path(__file__).resolve().parents[1]
TABLE = {int(k): v["train_id"] for k, v in tomllib.loads(
    (REPO / "protocols" / "semantic_kitti.toml").read_text(encoding="utf-8"))["ids"].items()}


@pytest.fixture(scope="module")
def street(tmp_path_factory):
    root = tmp_path_factory.mktemp("street")
    return root, make_street(root)


def _job(street, tmp, dump="exact", model=None, **cfg):
    root, dumps = street
    kw = {k: cfg.pop(k) for k in ("lidar_labels", "shard", "save_vis") if k in cfg}
    oracle = model is not None and str(model) == "labels"  # the oracle takes no text side
    return KittiSegJob(kitti=root, pred=dumps[dump],
                       model=model or root / "models" / "synth_clip.onnx",
                       text_embeddings=None if oracle else
                       root / "models" / "synth_clip_text.npz",
                       labels=root / "labels", cache=tmp / "cache",
                       config=KittiSegConfig(**cfg), **kw)


def _plain_run(street, tmp, frames, window, exclude_target=False):
    """Per point, by loops: project the Velodyne points, map their SemanticKITTI label, fuse
    the model's logits over the window (plain_fused_logits). Returns (confusion, views
    histogram, {range bin: confusion})."""
    from vlrc_eval.io.dumps import PredictionDump
    from vlrc_eval.io.kitti import read_calib, read_velodyne
    from vlrc_eval.models.onnx_model import DenseModel
    from vlrc_eval.models.scoring import ClassScorer
    from vlrc_eval.models.text import load_text_embeddings

    root, dumps = street
    seq = root / "sequences" / "00"
    dump = PredictionDump.open(dumps["exact"] / "00.npz", "00")
    n = len(dump)
    depths = [dump.depth(i) for i in range(n)]
    poses = dump.poses
    Ks = list(dump.intrinsics)
    _, text = load_text_embeddings(root / "models" / "synth_clip_text.npz", 19)
    scorer = ClassScorer(DenseModel.open(root / "models" / "synth_clip.onnx"), CLASSES, None,
                         text)
    # float16 network outputs, as the protocol's cache keeps them
    maps = [scorer.scores(seq / "image_2" / f"{i:06d}.png") for i in range(n)]
    calib = read_calib(seq / "calib.txt")
    M = calib.projection("P2") @ calib.velo_to_cam0()
    H, W = depths[0].shape
    inv = [np.linalg.inv(T) for T in poses]
    cm = np.zeros((19, 19), np.int64)
    hist = np.zeros(window + 1, np.int64)
    by_range = {b: np.zeros((19, 19), np.int64) for b in ("0-10 m", "10-20 m", "20-40 m",
                                                         ">40 m")}
    for t in frames:
        scan = read_velodyne(seq / "velodyne" / f"{t:06d}.bin")
        raw = np.fromfile(seq / "labels" / f"{t:06d}.label", "<u4")
        for x, r in zip(scan, raw):
            p = M @ np.array([x[0], x[1], x[2], 1.0])
            if p[2] <= 0:
                continue
            u, v = round(p[0] / p[2]), round(p[1] / p[2])
            if not (0 <= u < W and 0 <= v < H):
                continue
            gt = TABLE[int(r) & 0xFFFF]
            if gt == 255:
                continue
            fused, count = plain_fused_logits(u, v, t, depths, poses, Ks, maps, (H, W),
                                              window=window, inv_poses=inv,
                                              exclude_target=exclude_target)
            hist[count] += 1
            if count == 0:
                continue
            pred = int(np.argmax(fused))
            cm[gt, pred] += 1
            z = p[2]
            b = "0-10 m" if z < 10 else "10-20 m" if z < 20 else "20-40 m" if z < 40 else ">40 m"
            by_range[b][gt, pred] += 1
    return cm, hist, by_range


def test_lidar_labels_and_coverage_equal_a_plain_loop(street, tmp_path):
    root, _ = street
    r = run(_job(street, tmp_path, lidar_labels=root, window=4, frames="5:7"))
    cm, hist, by_range = _plain_run(street, tmp_path, (5, 6), 4)
    assert cm.sum() > 2000
    np.testing.assert_array_equal(np.asarray(r.state["confusion"]), cm)
    assert r.state["coverage"]["views"] == hist.tolist()
    for b, m in by_range.items():
        np.testing.assert_array_equal(np.asarray(r.state["coverage"]["by_range"][b]), m)
    assert r.config["lidar_labels"] is True and len(r.config["label_map_sha256"]) == 64
    per = {c["name"]: c for c in r.per_class}
    for name in ("sky", "wall", "traffic light", "bus", "train"):  # LiDAR cannot label these
        assert per[name]["iou"] is None and per[name]["acc"] is None
    cov = r.metrics["coverage"]
    assert cov["views_histogram"] == hist.tolist()
    assert cov["target_only"] == int(hist[1])
    # the other views alone: the same loop without the target
    ex = run(_job(street, tmp_path, lidar_labels=root, window=4, frames="5:7",
                  exclude_target=True, unseen="ignore"))
    cm_ex, hist_ex, _ = _plain_run(street, tmp_path, (5, 6), 4, exclude_target=True)
    np.testing.assert_array_equal(np.asarray(ex.state["confusion"]), cm_ex)
    assert ex.state["coverage"]["views"] == hist_ex.tolist()
    assert ex.config["exclude_target"] is True and ex.config["unseen"] == "ignore"
    assert sum(ex.state["unseen"]) == hist_ex[0] > 0


def test_unseen_wrong_counts_against_recall(street, tmp_path):
    kw = dict(window=4, frames="5:7", exclude_target=True)
    wrong = run(_job(street, tmp_path, unseen="wrong", **kw))
    ignore = run(_job(street, tmp_path, unseen="ignore", **kw))
    assert wrong.state["confusion"] == ignore.state["confusion"]
    assert wrong.metrics["n_points"] == ignore.metrics["n_points"] + wrong.metrics["n_unseen"]
    assert wrong.metrics["overall_acc"] < ignore.metrics["overall_acc"]


@pytest.fixture(scope="module")
def ladders(street, tmp_path_factory):
    """The ladder scored on the LiDAR labels: the reference then belongs to the 3D points, so
    the lidar rung is the ceiling (on pseudo labels, which belong to pixel centres, it can sit
    a little below pred at class edges; docs/kitti-seg.md)."""
    tmp = tmp_path_factory.mktemp("ladder")
    root, _ = street
    return {dump: run(_job(street, tmp, dump=dump, ladder=True, lidar_labels=root))
            for dump in ("exact", "noise-0.2")}


def test_exact_dump_ladder_rungs_agree(ladders):
    lad = ladders["exact"].metrics["ladder"]
    assert set(lad) == {"pred", "gt-poses", "lidar"}
    assert abs(lad["pred"]["miou"] - lad["gt-poses"]["miou"]) < 0.005
    assert lad["lidar"]["miou"] >= max(lad["pred"]["miou"], lad["gt-poses"]["miou"]) - 0.005
    scale = ladders["exact"].state["depth_scale"]["00"]
    assert scale == pytest.approx(1.0, abs=0.01)  # exact depth is already metric
    assert ladders["exact"].metrics["geometry_loss"] == pytest.approx(
        lad["lidar"]["miou"] - lad["pred"]["miou"])
    # the headline is the pred rung, computed once
    assert ladders["exact"].metrics["miou"] == lad["pred"]["miou"]


def test_pose_noise_ladder_is_ordered(ladders):
    lad = ladders["noise-0.2"].metrics["ladder"]
    assert lad["pred"]["miou"] < lad["gt-poses"]["miou"]
    assert ladders["noise-0.2"].metrics["geometry_loss"] > 0
    # every rung from the same cached network outputs: the second dump ran no network
    assert ladders["noise-0.2"].stats["model_runs"] == 0


def test_ladder_shards_merge_exactly(street, tmp_path):
    root, _ = street
    kw = dict(ladder=True, lidar_labels=root, window=6, frames="2:9")
    one = run(_job(street, tmp_path, **kw))
    shards = [run(_job(street, tmp_path, shard=(i, 3), **kw)) for i in range(3)]
    merged = merge_results(shards)
    for key in ("confusion", "per_sequence", "unseen", "coverage", "ladder", "depth_scale"):
        assert merged.state[key] == one.state[key], key
    assert merged.metrics == one.metrics
    bad = replace(shards[1], state={**shards[1].state, "depth_scale": {"00": 2.0}})
    with pytest.raises(IncompatibleStateError, match="depth factor"):
        merge_results([shards[0], bad, shards[2]])


def test_label_oracle_on_exact_geometry(street, tmp_path):
    r = run(_job(street, tmp_path, model=Path("labels")))
    assert r.metrics["overall_acc"] > 0.9
    assert r.config["exclude_target"] is True and r.config["unseen"] == "ignore"
    assert r.inputs["model"] == "labels" and r.stats["model_runs"] == 0
    # points no other view labelled are in coverage and not in the confusion
    n_conf = int(np.asarray(r.state["confusion"]).sum())
    assert r.metrics["coverage"]["views_histogram"][0] == sum(r.state["unseen"]) > 0
    assert n_conf + sum(r.state["unseen"]) == sum(r.metrics["coverage"]["views_histogram"])
    with pytest.raises(ConfigError, match="--unseen"):
        run(_job(street, tmp_path, model=Path("labels"), unseen="wrong"))


def test_sequence_without_gt_poses_skips_rungs(street, tmp_path):
    import shutil

    root, dumps = street
    copy = tmp_path / "nogt"
    shutil.copytree(root / "sequences", copy / "sequences")
    shutil.copytree(root / "models", copy / "models")
    shutil.copytree(root / "labels", copy / "labels")
    r = run(KittiSegJob(kitti=copy, pred=dumps["exact"], model=copy / "models" /
                        "synth_clip.onnx", text_embeddings=copy / "models" /
                        "synth_clip_text.npz", labels=copy / "labels", cache=tmp_path / "c",
                        config=KittiSegConfig(ladder=True, window=4, frames="3:5")))
    lad = r.metrics["ladder"]
    assert lad["gt-poses"]["skipped_sequences"] == ["00"] and lad["gt-poses"]["n_points"] == 0
    assert lad["lidar"]["miou"] is None and r.metrics["geometry_loss"] is None
    assert any("00" in note and "poses" in note for note in r.stats["notes"])
    with pytest.raises(ConfigError, match="--geometry"):
        KittiSegConfig(geometry="gt").validate()


def test_cli_ladder_and_pictures(street, tmp_path, capsys):
    from vlrc_eval.cli.main import main

    root, dumps = street
    out, vis = tmp_path / "r.json", tmp_path / "vis"
    with pytest.raises(SystemExit) as exc:
        main(["kitti-seg", "--kitti", str(root), "--pred", str(dumps["noise-0.2"]), "--model",
              str(root / "models" / "synth_clip.onnx"), "--text-embeddings",
              str(root / "models" / "synth_clip_text.npz"), "--labels", str(root / "labels"),
              "--lidar-labels", str(root), "--ladder", "--frames", "4:6", "--cache",
              str(tmp_path / "c"), "--save-vis", str(vis), "-o", str(out)])
    assert exc.value.code == 0
    captured = capsys.readouterr()
    assert "geometry loss" in captured.out and "gt-poses" in captured.out
    data = json.loads(out.read_text())
    assert data["config"]["ladder"] is True and "ladder" in data["metrics"]
    for name in ("ladder.png", "coverage.png"):
        assert (vis / name).stat().st_size > 5000


def test_refusals(street, tmp_path):
    import shutil

    root, dumps = street
    with pytest.raises(ConfigError, match="--unseen.*one of wrong, ignore"):
        KittiSegConfig(unseen="never").validate()
    job = _job(street, tmp_path, model=Path("labels"))
    with pytest.raises(ConfigError, match="--model labels.*--labels LABELS or --labeler"):
        run(replace(job, labels=None))
    with pytest.raises(ConfigError, match="--lidar-labels.*--evalset"):
        run(replace(_job(street, tmp_path), evalset=tmp_path / "evalset", lidar_labels=root))
    with pytest.raises(ConfigError, match="--labels LABELS, --labeler SEG.onnx, --evalset DIR "
                       "or --lidar-labels ROOT"):
        run(replace(_job(street, tmp_path), labels=None))
    copy = tmp_path / "nogt"
    for part in ("sequences", "models", "labels"):
        shutil.copytree(root / part, copy / part)
    with pytest.raises(ConfigError, match=r"--geometry gt-poses.*sequence 00: no ground-truth "
                       r"poses.*--geometry pred"):
        run(KittiSegJob(kitti=copy, pred=dumps["exact"], model=Path("labels"),
                        labels=copy / "labels", cache=tmp_path / "c",
                        config=KittiSegConfig(geometry="gt-poses", window=3, frames="3:4")))


def test_lidar_labels_without_pseudo_labels_and_lidar_depth_visibility(street, tmp_path):
    """--lidar-labels alone needs no pseudo labels; with --visibility depth the lidar rung
    (which has no depth maps) is skipped with a note, the others are scored."""
    root, _ = street
    r = run(replace(_job(street, tmp_path, lidar_labels=root, ladder=True, window=4,
                         frames="5:6", visibility="depth"), labels=None))
    assert r.inputs["labels"] is None and r.metrics["n_points"] > 500
    assert r.metrics["ladder"]["lidar"]["skipped_sequences"] == ["00"]
    assert r.metrics["ladder"]["gt-poses"]["miou"] is not None
    assert any("depth maps" in n for n in r.stats["notes"])
