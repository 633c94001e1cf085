"""``vlrc-eval seg3d`` and ``vlrc-eval inst3d`` end to end on small synthetic rooms: every
prediction format (benchmark text files, .npy labels, features + text embeddings, .npz masks),
exact in -> perfect out, shards + merge equal one run, and the one-line errors (exit 1)."""
from __future__ import annotations

import json

import numpy as np
import pytest

import _rooms
from _street import cli
from vlrc_eval.errors import ConfigError, FileFormatError
from vlrc_eval.protocols import inst3d, seg3d
from vlrc_eval.protocols.common.bench3d import benchmark
from vlrc_eval.synth.room_writer import write_ids


@pytest.fixture(scope="module")
def scenes():
    return _rooms.rooms("scannet20", n_scenes=3, n_objects=8)


@pytest.fixture
def gt(tmp_path, scenes):
    return _rooms.write_gt(tmp_path / "gt", scenes), _rooms.write_gt(tmp_path / "gt_inst",
                                                                     scenes, instances=True)


def test_seg3d_txt_exact_is_perfect_and_npy_equals_txt(tmp_path, capsys, scenes, gt):
    exact = _rooms.write_gt(tmp_path / "exact", scenes)
    code, out, err = cli(["seg3d", "--gt", gt[0], "--pred", exact, "-o", tmp_path / "r.json",
                          "-q"], capsys)
    assert code == 0, err
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["metrics"]["miou"] == 1.0 and r["metrics"]["overall_acc"] == 1.0
    assert r["config"]["mean"] == "present" and r["config"]["benchmark"] == "scannet20"
    preds = _rooms.semantic_preds(scenes, "scannet20", 0.2)
    (tmp_path / "txt").mkdir()
    (tmp_path / "npy").mkdir()
    for s, p in preds.items():
        write_ids(tmp_path / "txt" / f"{s}.txt", p)
        np.save(tmp_path / "npy" / f"{s}.npy", p.astype(np.int32))
    a = seg3d.run(seg3d.job_from_options(gt=gt[0], pred=tmp_path / "txt"))
    b = seg3d.run(seg3d.job_from_options(gt=gt[0], pred=tmp_path / "npy"))
    assert a.metrics == b.metrics and 0.3 < a.metrics["miou"] < 0.95
    allrule = seg3d.run(seg3d.job_from_options(gt=gt[0], pred=tmp_path / "txt", mean="all"))
    n_present = a.metrics["n_present_classes"]
    assert allrule.metrics["miou"] == pytest.approx(a.metrics["miou"] * n_present / 20)


def test_seg3d_features_with_text_embeddings(tmp_path, scenes, gt):
    b = benchmark("scannet20")
    rng = np.random.default_rng(3)
    text = rng.normal(size=(20, 16)).astype(np.float32)
    prompts = [b.prompt.replace("[CLASS]", b.prompt_name(c)) for c in b.classes]
    assert "a other in a scene" in prompts  # OpenScene's / OpenMask3D's name for otherfurniture
    order = rng.permutation(20)  # rows in another order: matched by prompt
    np.savez(tmp_path / "text.npz", prompts=np.array(prompts)[order], embeddings=text[order])
    (tmp_path / "feat").mkdir()
    for s, r in scenes.items():
        idx = b.pred_index(r.labels, s)
        idx = np.where(idx == 20, 0, idx)  # unlabeled vertices: any class (not scored)
        f = text[idx] * 2.0 + rng.normal(scale=1e-3, size=(len(idx), 16))
        np.savez(tmp_path / "feat" / f"{s}.npz", features=f.astype(np.float16))
    r = seg3d.run(seg3d.job_from_options(gt=gt[0], pred=tmp_path / "feat",
                                         text_embeddings=tmp_path / "text.npz"))
    assert r.metrics["miou"] == 1.0 and r.config["prompt"] == "a [CLASS] in a scene"
    with pytest.raises(ConfigError, match="features with --text-embeddings"):
        seg3d.run(seg3d.job_from_options(gt=gt[0], pred=tmp_path / "feat"))
    named = [p.replace("a other in", "a otherfurniture in") for p in prompts]
    np.savez(tmp_path / "named.npz", prompts=np.array(named), embeddings=text)
    with pytest.raises(ConfigError, match="naming no class of it: 'a otherfurniture in a scene'"):
        seg3d.run(seg3d.job_from_options(gt=gt[0], pred=tmp_path / "feat",
                                         text_embeddings=tmp_path / "named.npz"))
    np.savez(tmp_path / "extra.npz", prompts=np.array(prompts + ["a lamp in a scene"]),
             embeddings=np.vstack([text, text[:1]]))
    with pytest.raises(ConfigError, match="naming no class of it: 'a lamp in a scene'"):
        seg3d.run(seg3d.job_from_options(gt=gt[0], pred=tmp_path / "feat",
                                         text_embeddings=tmp_path / "extra.npz"))


def test_seg3d_shards_merge_exactly(tmp_path, capsys, scenes, gt):
    preds = _rooms.semantic_preds(scenes, "scannet20", 0.3)
    (tmp_path / "p").mkdir()
    for s, p in preds.items():
        write_ids(tmp_path / "p" / f"{s}.txt", p)
    whole = seg3d.run(seg3d.job_from_options(gt=gt[0], pred=tmp_path / "p"))
    for i in range(2):
        code, _, err = cli(["seg3d", "--gt", gt[0], "--pred", tmp_path / "p", "--shard",
                            f"{i}/2", "-o", tmp_path / f"s{i}.json", "-q"], capsys)
        assert code == 0, err
    code, _, err = cli(["merge", tmp_path / "s0.json", tmp_path / "s1.json", "-o",
                        tmp_path / "m.json", "-q"], capsys)
    assert code == 0, err
    merged = json.loads((tmp_path / "m.json").read_text())
    assert merged["metrics"] == whole.metrics
    code, _, err = cli(["merge", tmp_path / "s0.json", "-o", tmp_path / "m1.json"], capsys)
    assert code == 1 and "--partial" in err


def test_seg3d_errors(tmp_path, capsys, scenes, gt):
    s0 = next(iter(scenes))
    bad = tmp_path / "bad"
    bad.mkdir()
    for s, r in scenes.items():
        write_ids(bad / f"{s}.txt", r.labels)
    write_ids(bad / f"{s0}.txt", scenes[s0].labels[:-1])
    code, _, err = cli(["seg3d", "--gt", gt[0], "--pred", bad], capsys)
    assert code == 1 and err.count("\n") == 1
    assert f"one prediction per vertex of scene {s0}" in err
    write_ids(bad / f"{s0}.txt", np.full(len(scenes[s0].labels), 41))
    code, _, err = cli(["seg3d", "--gt", gt[0], "--pred", bad], capsys)
    assert code == 1 and "unknown label id 41" in err
    (bad / f"{s0}.txt").unlink()
    code, _, err = cli(["seg3d", "--gt", gt[0], "--pred", bad], capsys)
    assert code == 1 and f"missing there: {s0}" in err and str(bad) in err
    write_ids(bad / f"{s0}.txt", scenes[s0].labels)
    write_ids(bad / "scene9999_00.txt", scenes[s0].labels)
    with pytest.raises(FileFormatError, match="1 scene\\(s\\) missing there: scene9999_00"):
        seg3d.run(seg3d.job_from_options(gt=gt[0], pred=bad))


def test_inst3d_formats_exact_and_merge(tmp_path, capsys, scenes, gt):
    b = benchmark("scannet20")
    exact = {}
    for s, r in scenes.items():
        ids = [int(i) for i in np.unique(r.instances) if i // 1000 in b.instance_ids]
        exact[s] = ([np.flatnonzero(r.instances == i) for i in ids],
                    np.array([i // 1000 for i in ids]), np.linspace(0.2, 0.9, len(ids)))
    _rooms.write_instance_preds(tmp_path / "exact", scenes, exact, "txt")
    code, out, err = cli(["inst3d", "--gt", gt[1], "--pred", tmp_path / "exact", "-o",
                          tmp_path / "e.json", "-q"], capsys)
    assert code == 0, err
    r = json.loads((tmp_path / "e.json").read_text())
    # every target >= 100 vertices matched exactly; small instances are not targets and their
    # exact masks (< 100 vertices) are dropped
    assert r["metrics"]["ap"] == r["metrics"]["ap50"] == r["metrics"]["ap25"] == 1.0
    assert r["config"]["overlaps"][-1] == 0.25 and r["config"]["min_region_size"] == 100
    assert r["config"]["instance_excluded"] == ["wall", "floor"]
    noisy = _rooms.instance_preds(scenes, jitter=0.3)
    _rooms.write_instance_preds(tmp_path / "txt", scenes, noisy, "txt")
    _rooms.write_instance_preds(tmp_path / "npz", scenes, noisy, "npz")
    a = inst3d.run(inst3d.job_from_options(gt=gt[1], pred=tmp_path / "txt"))
    c = inst3d.run(inst3d.job_from_options(gt=gt[1], pred=tmp_path / "npz"))
    assert a.metrics == c.metrics and 0 < a.metrics["ap"] < 1
    ag = inst3d.run(inst3d.job_from_options(gt=gt[1], pred=tmp_path / "npz",
                                            class_agnostic=True))
    assert ag.per_class[0]["class"] == "object" and ag.metrics["ap"] is not None
    for i in range(2):
        code, _, err = cli(["inst3d", "--gt", gt[1], "--pred", tmp_path / "npz", "--shard",
                            f"{i}/2", "-o", tmp_path / f"i{i}.json", "-q"], capsys)
        assert code == 0, err
    code, _, err = cli(["merge", tmp_path / "i0.json", tmp_path / "i1.json", "-o",
                        tmp_path / "im.json", "-q"], capsys)
    assert code == 0, err
    assert json.loads((tmp_path / "im.json").read_text())["metrics"] == c.metrics


def test_inst3d_errors(tmp_path, capsys, scenes, gt):
    s0 = next(iter(scenes))
    n = len(scenes[s0].instances)
    folder = tmp_path / "p"
    (folder / "pred_mask").mkdir(parents=True)
    for s in scenes:
        write_ids(folder / "pred_mask" / f"{s}_0.txt", np.ones(n, dtype=np.int64))
        (folder / f"{s}.txt").write_text(f"pred_mask/{s}_0.txt 3 0.5\n")
    write_ids(folder / "pred_mask" / f"{s0}_0.txt", np.full(n, 2))
    code, _, err = cli(["inst3d", "--gt", gt[1], "--pred", folder], capsys)
    assert code == 1 and err.count("\n") == 1 and "expected a 0/1 mask, found value 2" in err
    write_ids(folder / "pred_mask" / f"{s0}_0.txt", np.ones(n + 3, dtype=np.int64))
    code, _, err = cli(["inst3d", "--gt", gt[1], "--pred", folder], capsys)
    assert code == 1 and f"one value per vertex ({n}" in err
    write_ids(folder / "pred_mask" / f"{s0}_0.txt", np.ones(n, dtype=np.int64))
    (folder / f"{s0}.txt").write_text(f"pred_mask/{s0}_0.txt 77 0.5\n")
    code, _, err = cli(["inst3d", "--gt", gt[1], "--pred", folder], capsys)
    assert code == 1 and "unknown label id 77" in err
    (folder / f"{s0}.txt").write_text(f"pred_mask/{s0}_0.txt 3\n")
    code, _, err = cli(["inst3d", "--gt", gt[1], "--pred", folder], capsys)
    assert code == 1 and f"{s0}.txt:1: expected 'mask_path label_id confidence'" in err
    np.savez(tmp_path / "f.npz", masks=np.ones((n, 1), bool), scores=np.ones(1),
             features=np.ones((1, 4), np.float32))
    (folder / f"{s0}.txt").unlink()
    (tmp_path / "f.npz").rename(folder / f"{s0}.npz")
    with pytest.raises(ConfigError, match="features with --text-embeddings"):
        inst3d.run(inst3d.job_from_options(gt=gt[1], pred=folder))
    with pytest.raises(ConfigError, match="--min-region-size"):
        inst3d.job_from_options(gt=gt[1], pred=folder, min_region_size=0)


def test_inst3d_features_and_float_masks(tmp_path, scenes, gt):
    """Masks given features instead of labels score as the same labels (each mask's best
    cosine over the benchmark's classes); a float mask that is not 0/1 is an error."""
    b = benchmark("scannet20")
    rng = np.random.default_rng(5)
    text = rng.normal(size=(20, 8)).astype(np.float32)
    prompts = [b.prompt.replace("[CLASS]", b.prompt_name(c)) for c in b.classes]
    np.savez(tmp_path / "text.npz", prompts=np.array(prompts), embeddings=text)
    noisy = _rooms.instance_preds(scenes, jitter=0.2)
    _rooms.write_instance_preds(tmp_path / "labels", scenes, noisy, "npz")
    for s, (masks, labels, scores) in noisy.items():
        n = len(scenes[s].instances)
        m = np.zeros((n, len(masks)), dtype=np.float32)
        for k, v in enumerate(masks):
            m[v, k] = 1.0
        feats = text[b.pred_index(labels, s)] + 1e-3
        (tmp_path / "feat").mkdir(exist_ok=True)
        np.savez(tmp_path / "feat" / f"{s}.npz", masks=m, scores=scores, features=feats)
    a = inst3d.run(inst3d.job_from_options(gt=gt[1], pred=tmp_path / "labels"))
    f = inst3d.run(inst3d.job_from_options(gt=gt[1], pred=tmp_path / "feat",
                                           text_embeddings=tmp_path / "text.npz"))
    assert f.metrics == a.metrics and f.config["prompt"] == b.prompt
    s0 = next(iter(noisy))
    with np.load(tmp_path / "feat" / f"{s0}.npz") as z:
        parts = dict(z)
    parts["masks"][0, 0] = 0.5
    np.savez(tmp_path / "feat" / f"{s0}.npz", **parts)
    with pytest.raises(FileFormatError, match="expected a 0/1 mask, found value 0.5"):
        inst3d.run(inst3d.job_from_options(gt=gt[1], pred=tmp_path / "feat",
                                           text_embeddings=tmp_path / "text.npz"))


def test_inst3d_zero_mask_feature_takes_the_first_class(tmp_path, scenes, gt):
    """OpenMask3D's rule: an all-zero mask feature takes class 0 (wall): the mask is dropped,
    so the result equals leaving that mask out."""
    b = benchmark("scannet20")
    rng = np.random.default_rng(6)
    text = rng.normal(size=(20, 8)).astype(np.float32)
    prompts = [b.prompt.replace("[CLASS]", b.prompt_name(c)) for c in b.classes]
    np.savez(tmp_path / "text.npz", prompts=np.array(prompts), embeddings=text)
    preds = _rooms.instance_preds(scenes, jitter=0.1, n_false=0, n_duplicates=0, drop=0)
    for name, cut in (("zero", False), ("cut", True)):
        (tmp_path / name).mkdir()
        for s, (masks, labels, scores) in preds.items():
            feats = text[b.pred_index(labels, s)].copy()
            things = np.flatnonzero(labels > 2)
            if cut:
                keep = np.ones(len(masks), bool)
                keep[things[0]] = False
                masks = [m for m, k in zip(masks, keep) if k]
                feats, scores = feats[keep], scores[keep]
            else:
                feats[things[0]] = 0.0
            n = len(scenes[s].instances)
            m = np.zeros((n, len(masks)), dtype=bool)
            for k, v in enumerate(masks):
                m[v, k] = True
            np.savez(tmp_path / name / f"{s}.npz", masks=m, scores=scores, features=feats)
    a, c = (inst3d.run(inst3d.job_from_options(gt=gt[1], pred=tmp_path / n,
                                               text_embeddings=tmp_path / "text.npz"))
            for n in ("zero", "cut"))
    assert a.metrics == c.metrics and a.metrics["ap"] < 1.0
