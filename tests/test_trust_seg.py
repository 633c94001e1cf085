"""kitti-seg and merge never give a silently wrong number (issue "never a silently wrong
number", situations 1, 3, 4 and 7): caches keyed by content, merges that check what was
evaluated, text embeddings matched by prompt, evalsets checked against the KITTI root."""
from __future__ import annotations

import json

import numpy as np
import pytest

from _street import cli, copy, make_street, ok, refused


@pytest.fixture(scope="module")
def streets(tmp_path_factory):
    root = tmp_path_factory.mktemp("streets")
    return make_street(root / "A", seed=0), make_street(root / "B", seed=1)


def _seg(street, cache, *extra):
    return ["kitti-seg", "--kitti", street, "--pred", street / "gt", "--model",
            street / "models" / "synth_clip.onnx", "--text-embeddings",
            street / "models" / "synth_clip_text.npz", "--labeler",
            street / "models" / "synth_segformer.onnx", "--cache", cache, *extra]


def _bytes(result: dict) -> str:
    """The numbers of a result (metrics, per class, state), canonical."""
    return json.dumps({k: result[k] for k in ("metrics", "per_class", "per_sequence", "state")},
                      sort_keys=True)


def test_two_streets_one_cache_both_orders(streets, tmp_path, capsys):
    # situation 1: pseudo labels were cached by sequence and frame number: B scored against
    # A's labels (mIoU 0.078 instead of 0.317 at 320x96, 12 frames)
    A, B = streets
    fresh = {s.name: ok(_seg(s, tmp_path / f"fresh-{s.name}"), capsys) for s in (A, B)}
    assert _bytes(fresh["A"]) != _bytes(fresh["B"])
    for order in ((A, B), (B, A)):
        cache = tmp_path / f"shared-{order[0].name}{order[1].name}"
        for street in order + order:  # and again, all from the cache
            got = ok(_seg(street, cache), capsys)
            assert _bytes(got) == _bytes(fresh[street.name]), (order, street.name)
        assert got["stats"]["model_runs"] == 0


def test_merge_refuses_shards_of_other_models_or_data(streets, tmp_path, capsys):
    # situation 3: merge compared config only: shards of two datasets merged into one mIoU
    A, B = streets
    shards = {}
    for street in (A, B):
        for i in range(2):
            path = tmp_path / f"{street.name}{i}.json"
            ok(_seg(street, tmp_path / "cache", "--shard", f"{i}/2", "-o", path), capsys)
            shards[street.name, i] = path
    refused(["merge", shards["A", 0], shards["B", 1]], capsys, "B1.json",
            "dataset_sha256", "pred_sha256")
    whole = ok(["merge", shards["A", 0], shards["A", 1]], capsys)
    assert "partial" not in whole
    # another labeler file (the same graph with another doc string): its digest differs
    import onnx

    model = onnx.load(str(A / "models" / "synth_segformer.onnx"))
    model.doc_string = "another labeler"
    (tmp_path / "seg2").mkdir()
    onnx.save(model, str(tmp_path / "seg2" / "seg.onnx"))
    copy(A / "models" / "synth_segformer.json", tmp_path / "seg2" / "seg.json")
    args = _seg(A, tmp_path / "cache", "--shard", "1/2", "-o", tmp_path / "L1.json")
    args[args.index("--labeler") + 1] = tmp_path / "seg2" / "seg.onnx"
    ok(args, capsys)
    refused(["merge", shards["A", 0], tmp_path / "L1.json"], capsys, "labeler_sha256")
    # a merge of some of the shards is refused, or marked partial
    refused(["merge", shards["A", 0]], capsys, "of the", "frames", "--partial")
    part = ok(["merge", shards["A", 0], "--partial"], capsys)
    assert part["partial"] is True
    # overlapping shards are refused
    refused(["merge", shards["A", 0], shards["A", 0]], capsys, "twice")


def test_text_embeddings_are_matched_by_prompt(streets, tmp_path, capsys):
    # situation 4: rows were used by position (mIoU 0.002 instead of 0.52 with rows shuffled)
    A, _ = streets
    with np.load(A / "models" / "synth_clip_text.npz") as data:
        prompts, emb = data["prompts"], data["embeddings"]
    order = np.random.default_rng(0).permutation(len(prompts))
    shuffled = tmp_path / "shuffled.npz"
    np.savez(shuffled, prompts=prompts[order], embeddings=emb[order])
    base = ok(_seg(A, tmp_path / "c1"), capsys)
    args = _seg(A, tmp_path / "c2")
    args[args.index("--text-embeddings") + 1] = shuffled
    assert _bytes(ok(args, capsys)) == _bytes(base)
    # --prompt is used with an npz: another template names prompts the npz lacks
    refused(args + ["--prompt", "a picture of a [CLASS]."], capsys, "shuffled.npz",
            "'a picture of a road.'")
    nameless = tmp_path / "nameless.npz"
    np.savez(nameless, embeddings=emb)
    args[args.index("--text-embeddings") + 1] = nameless
    refused(args, capsys, "nameless.npz", "'prompts'")


def test_evalset_is_checked_against_the_kitti_root(streets, tmp_path, capsys):
    # situation 7: the evalset's image size, frames and source were trusted
    A, B = streets
    ev = tmp_path / "ev"
    code, _, err = cli(["make-evalset", "--kitti", A, "--labels", A / "labels", "--out-dir", ev,
                        "-q"], capsys)
    assert code == 0, err
    args = ["kitti-seg", "--kitti", A, "--pred", A / "gt", "--model",
            A / "models" / "synth_clip.onnx", "--text-embeddings",
            A / "models" / "synth_clip_text.npz", "--evalset", ev, "--cache", tmp_path / "c"]
    good = ok(args, capsys)
    assert good["metrics"]["n_frames"] == 6
    # another street with the same sequence name: the source differs
    other = list(args)
    other[other.index("--kitti") + 1] = B
    other[other.index("--pred") + 1] = B / "gt"
    refused(other, capsys, "manifest.json", "another source")
    # a set with fewer frames than evaluated
    short = copy(ev, tmp_path / "short")
    manifest = json.loads((short / "manifest.json").read_text())
    manifest["sequences"]["00"]["frames"] = manifest["sequences"]["00"]["frames"][:3]
    (short / "manifest.json").write_text(json.dumps(manifest))
    args_short = list(args)
    args_short[args_short.index("--evalset") + 1] = short
    refused(args_short, capsys, "manifest.json", "frame 3 not in the set")
    # another image size
    sized = copy(ev, tmp_path / "sized")
    manifest = json.loads((sized / "manifest.json").read_text())
    manifest["sequences"]["00"]["image_hw"] = [96, 320]
    (sized / "manifest.json").write_text(json.dumps(manifest))
    args_sized = list(args)
    args_sized[args_sized.index("--evalset") + 1] = sized
    refused(args_sized, capsys, "manifest.json", "image size 160x48")
    # points outside the image
    outside = copy(ev, tmp_path / "outside")
    with np.load(outside / "00" / "000002.npz") as data:
        arrays = {k: data[k] for k in data.files}
    arrays["uv"][0] = (500, 10)
    np.savez(outside / "00" / "000002.npz", **arrays)
    args_out = list(args)
    args_out[args_out.index("--evalset") + 1] = outside
    refused(args_out, capsys, "000002.npz", "inside the 160x48 image", "u=500")


def test_cache_dtype_float32_stores_float32_and_never_merges_with_float16(streets, tmp_path,
                                                                          capsys):
    from vlrc_eval.models.cache import OutputCache

    A, _ = streets
    cache = tmp_path / "c"
    r32 = ok(_seg(A, cache, "--cache-dtype", "float32", "--shard", "0/2", "-o",
                  tmp_path / "s0.json"), capsys)
    assert r32["config"]["cache_dtype"] == "float32"
    store = OutputCache(cache / "outputs")
    dtypes = {str(store.get(p.stem).dtype) for p in (cache / "outputs").rglob("*.vlrc")}
    assert "float32" in dtypes and "float16" not in dtypes  # logits float32, labels uint8
    r16 = ok(_seg(A, cache, "--shard", "1/2", "-o", tmp_path / "s1.json"), capsys)
    assert r16["stats"]["model_runs"] > 0  # float16 entries are their own, not the float32
    refused(["merge", tmp_path / "s0.json", tmp_path / "s1.json"], capsys, "s1.json",
            "cache_dtype")
