"""``vlrc-eval query`` on the synthetic street: "car" finds the cars with exact geometry, less
of them with noisy poses; outputs, CLI, relevancy and the one-line errors."""
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from vlrc_eval.cli.main import main
from vlrc_eval.errors import ConfigError, FileFormatError, ModelError
from vlrc_eval.io.pointclouds import read_ply
from vlrc_eval.io.trajectories import read_kitti_poses
from vlrc_eval.protocols.query import QueryConfig, QueryJob, run

FRAMES = 10
NOISE = ((0.5, 0.05), (1.0, 0.1), (2.0, 0.2))  # (degrees, metres) per pose


def rotation(axis, angle):
    axis = axis / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


@pytest.fixture(scope="module")
def street(tmp_path_factory) -> Path:
    """640x192, 10 frames: big enough that the 4x4-pooled colour model sees the cars' insides."""
    from vlrc_eval.protocols.synth import SynthConfig
    from vlrc_eval.protocols.synth import SynthJob
    from vlrc_eval.protocols.synth import run as synth

    root = tmp_path_factory.mktemp("street")
    synth(SynthJob(root, SynthConfig(frames=FRAMES, width=640, height=192, lidar_azimuth=64)))
    gt = root / "gt" / "00"
    depth = np.stack([np.load(gt / "depth" / f"{i:06d}.npy") for i in range(FRAMES)])
    poses = read_kitti_poses(gt / "poses.txt")
    K = np.loadtxt(gt / "intrinsics.txt")
    K = np.array([[K[0], 0, K[2]], [0, K[1], K[3]], [0, 0, 1.0]])
    rng = np.random.default_rng(0)
    axes, dirs = rng.standard_normal((FRAMES, 3)), rng.standard_normal((FRAMES, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    for deg, metres in NOISE:  # one draw, scaled: the noise grows from dump to dump
        noisy = poses.copy()
        for i in range(FRAMES):
            noisy[i, :3, :3] = rotation(axes[i], np.deg2rad(deg)) @ poses[i, :3, :3]
            noisy[i, :3, 3] += metres * dirs[i]
        folder = root / "dumps" / f"noise-{deg}"
        folder.mkdir(parents=True)
        np.savez(folder / "00.npz", depth=depth, poses=noisy, intrinsics=K)
    return root


def job(street: Path, out: Path, pred: Path | None = None, **config) -> QueryJob:
    models = street / "models"
    settings = dict(queries=("car",), stride=2)
    settings.update(config)
    return QueryJob(kitti=street, sequence="00", pred=pred or street / "gt", out=out,
                    model=models / "synth_clip.onnx",
                    text_embeddings=models / "synth_clip_text.npz", labels=street / "labels",
                    cache=street / "cache", pictures=False, config=QueryConfig(**settings))


def test_car_finds_the_cars_and_noise_loses_them(street, tmp_path):
    """With ``bounds`` visibility every misplaced view averages other surfaces' embeddings
    into the cars', so the recall falls with each noise level. The default ``depth``
    visibility drops views whose depth disagrees: as high a recall with exact geometry, a
    much higher precision (no view sees the road through a car), and it keeps the recall
    under noise better."""
    exact = run(job(street, tmp_path / "exact", visibility="bounds")).metrics["queries"]["car"]
    assert exact["target_class"] == "car"
    assert exact["recall"] >= 0.90, exact
    recalls = [exact["recall"]]
    for deg, _ in NOISE:
        noisy = run(job(street, tmp_path / f"n{deg}", street / "dumps" / f"noise-{deg}",
                        visibility="bounds"))
        recalls.append(noisy.metrics["queries"]["car"]["recall"])
    print("car recall (bounds), exact then noisier poses:", recalls)
    assert all(a > b for a, b in zip(recalls, recalls[1:])), recalls
    # the road is not a car: few road points are selected with exact geometry
    assert exact["selected_share_by_class"]["road"] < exact["recall"] / 2
    default = run(job(street, tmp_path / "default"))
    assert default.config["visibility"] == "depth"
    depth = default.metrics["queries"]["car"]
    print("car with depth visibility:", depth["recall"], depth["precision"], "bounds:",
          exact["recall"], exact["precision"])
    assert depth["recall"] >= 0.95 and depth["precision"] > exact["precision"] + 0.2
    worst = run(job(street, tmp_path / "worst", street / "dumps" / f"noise-{NOISE[-1][0]}"))
    assert worst.metrics["queries"]["car"]["recall"] > recalls[-1]


def test_outputs_agree_with_the_result(street, tmp_path):
    out = tmp_path / "out"
    result = run(job(street, out, queries=("car", "road"), frames="3:6"))
    m = result.metrics
    assert m["n_frames"] == 3 and m["n_points"] > 1000
    cloud = np.load(out / "cloud.npz")
    assert cloud["points"].shape == (m["n_points"], 3)
    assert cloud["scores"].shape == (2, m["n_points"])
    assert list(cloud["queries"]) == ["car", "road"]
    for qi, q in enumerate(("car", "road")):
        heat = read_ply(out / q / "heat.ply")
        mask = read_ply(out / q / "mask.ply")
        assert len(heat) == m["n_points"]
        sel = cloud["scores"][qi] > 0.5
        assert len(mask) == m["queries"][q]["n_selected"] == sel.sum()
        np.testing.assert_allclose(np.stack([mask["x"], mask["y"], mask["z"]], 1),
                                   cloud["points"][sel], atol=1e-5)
    # the points "car" selects are labelled car more often than anything else
    car_labels = cloud["labels"][cloud["scores"][0] > 0.5]
    assert np.bincount(car_labels[car_labels < 255], minlength=19).argmax() == 13
    saved = json.loads((out / "query.json").read_text())
    assert saved["schema"] == "vlrc-eval/query"
    assert saved["metrics"]["queries"]["road"]["recall"] == m["queries"]["road"]["recall"]
    assert result.stats["model_runs"] == 0  # the first test filled the cache


def test_pictures_and_cli(street, tmp_path, capsys):
    out = tmp_path / "pics"
    models = street / "models"
    args = ["query", "--kitti", str(street), "--sequences", "00", "--pred", str(street / "gt"),
            "--model", str(models / "synth_clip.onnx"), "--text-embeddings",
            str(models / "synth_clip_text.npz"), "--text", "car", "--frames", "4:6",
            "--pixel-stride", "4", "--labels", str(street / "labels"), "--cache",
            str(street / "cache"), "--out-dir", str(out), "--format", "json", "-o",
            str(tmp_path / "r.json")]
    with pytest.raises(SystemExit) as exc:
        main(args)
    captured = capsys.readouterr()
    assert exc.value.code == 0, captured.err
    printed = json.loads(captured.out)
    assert printed["metrics"]["n_frames"] == 2
    assert json.loads((tmp_path / "r.json").read_text()) == printed
    for name in ("cloud_rgb.png", "cloud_labels.png", "car/cloud.png", "car/panel.png",
                 "car/frames/000004.png", "car/frames/000005.png"):
        image = cv2.imread(str(out / name))
        assert image is not None and image.shape[0] > 100, name
    with pytest.raises(SystemExit) as exc:
        main(args[:-4] + ["--text", "no such row", "--format", "table"])
    err = capsys.readouterr().err
    assert exc.value.code == 1 and err.startswith("error: ") and "no such row" in err
    assert len(err.strip().splitlines()) == 1


def test_relevancy_with_negatives(street, tmp_path):
    from vlrc_eval.synth.model import text_embeddings

    prompts, emb = text_embeddings()
    rng = np.random.default_rng(0)
    # negatives: generic mixtures of every class direction (similar to everything a little)
    Q = emb.T  # (32, 19): the model's class directions
    neg = (Q @ rng.uniform(0.2, 1.0, (19, 4))).T
    neg /= np.linalg.norm(neg, axis=1, keepdims=True)
    npz = tmp_path / "with_negatives.npz"
    np.savez(npz, prompts=np.array(list(prompts) + ["object", "things", "stuff", "texture"]),
             embeddings=np.concatenate([emb, neg]).astype(np.float32))
    j = job(street, tmp_path / "rel", score="relevancy")
    j = QueryJob(**{**j.__dict__, "text_embeddings": npz})
    car = run(j).metrics["queries"]["car"]
    assert 0.0 < car["score_min"] < 0.5 < car["score_max"] < 1.0
    assert car["recall"] >= 0.90
    # the synthetic npz has no negatives: relevancy says which row is missing
    with pytest.raises(ConfigError, match="negative phrase 'object'"):
        run(job(street, tmp_path / "x", score="relevancy"))


def test_errors(street, tmp_path):
    models = street / "models"
    with pytest.raises(ModelError, match="an embeddings model"):
        run(QueryJob(**{**job(street, tmp_path).__dict__,
                        "model": models / "synth_segformer.onnx"}))
    with pytest.raises(ConfigError, match="--text-embeddings Q.npz, or --text-encoder"):
        run(QueryJob(**{**job(street, tmp_path).__dict__, "text_embeddings": None}))
    with pytest.raises(ConfigError, match="a row for the query 'zebra'"):
        run(job(street, tmp_path, queries=("zebra",)))
    with pytest.raises(FileFormatError, match="a dump of sequence 07"):
        run(QueryJob(**{**job(street, tmp_path).__dict__, "sequence": "07"}))
    with pytest.raises(ConfigError, match="frames inside the sequence"):
        run(job(street, tmp_path, frames="50:60"))
    empty = tmp_path / "empty" / "00.npz"
    empty.parent.mkdir()
    gt = np.load(street / "dumps" / "noise-0.5" / "00.npz")
    np.savez(empty, depth=np.zeros_like(gt["depth"]), poses=gt["poses"],
             intrinsics=gt["intrinsics"])
    with pytest.raises(FileFormatError, match="valid depth in the chosen frames"):
        run(job(street, tmp_path, pred=empty.parent, frames="0:2"))
    bad = tmp_path / "no_prompts.npz"
    np.savez(bad, embeddings=np.eye(3, dtype=np.float32))
    with pytest.raises(FileFormatError, match="a 'prompts' array"):
        run(QueryJob(**{**job(street, tmp_path).__dict__, "text_embeddings": bad}))


def test_free_text_through_an_onnx_text_encoder(street, tmp_path):
    """A toy text encoder (token table + mean, as a CLIP text tower's contract: input_ids (1, L)
    -> (1, D)) maps 'cars'/'car' to the synthetic model's car direction, every other word to
    zero, and the negatives to generic mixtures: the free-form question finds the cars."""
    tokenizers = pytest.importorskip("tokenizers")
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    from vlrc_eval.synth.model import text_embeddings

    prompts, emb = text_embeddings()  # (19, 32) class directions, trainId order
    words = ["[UNK]", "where", "are", "the", "?", "car", "cars", "object", "things", "stuff",
             "texture"]
    table = np.zeros((len(words), emb.shape[1]), np.float32)
    table[words.index("car")] = table[words.index("cars")] = emb[13]
    rng = np.random.default_rng(0)
    for w in ("object", "things", "stuff", "texture"):
        table[words.index(w)] = emb.T @ rng.uniform(0.2, 1.0, 19)
    tok = tokenizers.Tokenizer(tokenizers.models.WordLevel({w: i for i, w in enumerate(words)},
                                                           unk_token="[UNK]"))
    tok.pre_tokenizer = tokenizers.pre_tokenizers.Whitespace()
    tok.save(str(tmp_path / "tokenizer.json"))
    graph = helper.make_graph(
        [helper.make_node("Gather", ["table", "input_ids"], ["g"], axis=0),
         helper.make_node("ReduceMean", ["g"], ["out"], axes=[1], keepdims=0)], "text",
        [helper.make_tensor_value_info("input_ids", TensorProto.INT64, [1, "L"])],
        [helper.make_tensor_value_info("out", TensorProto.FLOAT, [1, emb.shape[1]])],
        initializer=[numpy_helper.from_array(table, "table")])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.save(model, str(tmp_path / "text.onnx"))
    base = job(street, tmp_path / "free", queries=("where are the cars?",), score="relevancy")
    j = QueryJob(**{**base.__dict__, "text_embeddings": None,
                    "text_encoder": tmp_path / "text.onnx",
                    "tokenizer": tmp_path / "tokenizer.json"})
    result = run(j)
    q = result.metrics["queries"]["where are the cars?"]
    assert q["target_class"] is None and q["slug"] == "where-are-the-cars"
    shares = q["selected_share_by_class"]
    assert shares["car"] >= 0.9 and shares["road"] < 0.5 and shares["building"] < 0.1
    assert (tmp_path / "free" / "where-are-the-cars" / "heat.ply").is_file()
    with pytest.raises(ConfigError, match="at least one --text"):
        run(QueryJob(**{**j.__dict__, "config": QueryConfig()}))


def test_chunks_and_voxel_ranges_change_no_score(street, tmp_path, monkeypatch):
    """Fusing a frame's pixels in chunks and the voxels range by range (bounded memory)
    gives the scores of one pass over everything."""
    from vlrc_eval.protocols import query

    whole = run(job(street, tmp_path / "whole", frames="3:6", queries=("car", "road")))
    monkeypatch.setattr(query, "FUSE_CHUNK_BYTES", 1)  # chunks of 1024 pixels
    monkeypatch.setattr(query, "VOXEL_SUMS_BYTES", 8 * 32 * 700)  # 700 voxels a range
    assert len(query.voxel_groups(whole.metrics["n_points"], 32)) > 10
    parts = run(job(street, tmp_path / "parts", frames="3:6", queries=("car", "road")))
    a = np.load(tmp_path / "whole" / "cloud.npz")
    b = np.load(tmp_path / "parts" / "cloud.npz")
    np.testing.assert_array_equal(a["points"], b["points"])
    np.testing.assert_allclose(b["scores"], a["scores"], rtol=0, atol=1e-6)
    assert parts.metrics["queries"] == whole.metrics["queries"]
