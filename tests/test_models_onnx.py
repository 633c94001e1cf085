"""models.onnx_model and models.scoring with tiny ONNX models made by onnx.helper."""
import json

import numpy as np
import pytest

from _seg_scenes import PERFECT_SIDECAR, _plain_bilinear, make_conv_model, palette_image
from vlrc_eval.cityscapes import CLASSES
from vlrc_eval.errors import ConfigError, ModelError
from vlrc_eval.models.cache import OutputCache
from vlrc_eval.models.onnx_model import DenseModel, providers_for
from vlrc_eval.models.scoring import ClassScorer, Labeler, class_order


def _labels(h=16, w=20):
    rng = np.random.default_rng(0)
    lab = np.repeat(np.repeat(rng.integers(0, 19, (h // 4, w // 4)), 4, 0), 4, 1)
    return lab.astype(np.uint8)


def _write_image(path, rgb):
    import cv2
    cv2.imwrite(str(path), rgb[:, :, ::-1])


def test_perfect_palette_model_logits(tmp_path):
    model = DenseModel.open(make_conv_model(tmp_path / "m.onnx", sidecar=PERFECT_SIDECAR))
    lab = _labels()
    out = model.run(palette_image(lab))
    assert out.shape == (19, 16, 20) and out.dtype == np.float32
    assert (out.argmax(0) == lab).all()
    assert model.providers == ["CPUExecutionProvider"]
    assert len(model.sha256) == 64


def test_preprocessing_matches_formula(tmp_path):
    sidecar = {"mean": [0.1, 0.2, 0.3], "std": [0.5, 0.25, 2.0], "input_size": [8, 10]}
    path = make_conv_model(tmp_path / "m.onnx", sidecar=sidecar)
    model = DenseModel.open(path)
    rgb = np.random.default_rng(0).integers(0, 256, (16, 20, 3)).astype(np.uint8)
    x = model.preprocess(rgb)
    assert x.shape == (1, 3, 8, 10) and x.dtype == np.float32
    import cv2
    ref = (cv2.resize(rgb, (10, 8), interpolation=cv2.INTER_LINEAR) / 255.0 - [0.1, 0.2, 0.3]) \
        / [0.5, 0.25, 2.0]
    np.testing.assert_allclose(x[0].transpose(1, 2, 0), ref, atol=1e-5)
    assert model.run(rgb).shape == (19, 8, 10)


def test_fixed_input_model(tmp_path):
    path = make_conv_model(tmp_path / "m.onnx", fixed_hw=(8, 10),
                           sidecar={"input_size": [8, 10], "mean": [0, 0, 0], "std": [1, 1, 1]})
    assert DenseModel.open(path).run(np.zeros((30, 40, 3), np.uint8)).shape == (19, 8, 10)
    (tmp_path / "m.json").write_text(json.dumps({"input_size": None}))
    with pytest.raises(ModelError, match=r"fixed input 8x10.*set \"input_size\": \[8, 10\]"):
        DenseModel.open(path)
    (tmp_path / "m.json").write_text(json.dumps({"input_size": [9, 10]}))
    with pytest.raises(ModelError, match=r"sidecar's input_size \[9, 10\]"):
        DenseModel.open(path)


def test_output_rank_and_class_count_checked(tmp_path):
    flat = make_conv_model(tmp_path / "flat.onnx", flatten=True, sidecar=PERFECT_SIDECAR)
    with pytest.raises(ModelError, match="output of rank 4"):
        DenseModel.open(flat).run(np.zeros((4, 4, 3), np.uint8))
    five = make_conv_model(tmp_path / "five.onnx", out_channels=5,
                           weights=np.ones((5, 3)), sidecar=PERFECT_SIDECAR)
    with pytest.raises(ModelError, match="19 logit channels .* found 5 channels"):
        DenseModel.open(five)
    ok = make_conv_model(tmp_path / "ok5.onnx", out_channels=5, weights=np.ones((5, 3)),
                         sidecar={**PERFECT_SIDECAR, "classes": list("abcde")})
    assert DenseModel.open(ok).run(np.zeros((4, 4, 3), np.uint8)).shape == (5, 4, 4)


def test_open_errors(tmp_path):
    with pytest.raises(ModelError, match="no such file"):
        DenseModel.open(tmp_path / "missing.onnx")
    (tmp_path / "bad.onnx").write_bytes(b"not onnx")
    with pytest.raises(ModelError, match="an ONNX model onnxruntime can load"):
        DenseModel.open(tmp_path / "bad.onnx")
    with pytest.raises(ConfigError, match="--device: expected cpu or cuda"):
        providers_for("tpu")
    model = DenseModel.open(make_conv_model(tmp_path / "m.onnx", sidecar=PERFECT_SIDECAR))
    with pytest.raises(ModelError, match=r"an \(H, W, 3\) RGB image"):
        model.run(np.zeros((4, 4), np.uint8))


def test_cuda_provider_requires_onnxruntime_gpu():
    import onnxruntime as ort
    if "CUDAExecutionProvider" in ort.get_available_providers():
        assert providers_for("cuda")[0] == "CUDAExecutionProvider"
    else:
        with pytest.raises(ConfigError, match="onnxruntime-gpu"):
            providers_for("cuda")


def test_scorer_reorders_classes_and_caches(tmp_path):
    rev = list(CLASSES)[::-1]
    q = np.asarray(__import__("vlrc_eval.cityscapes", fromlist=["PALETTE"]).PALETTE)[::-1] / 255
    path = make_conv_model(tmp_path / "rev.onnx", weights=40 * q, bias=-20 * (q ** 2).sum(1),
                           sidecar={**PERFECT_SIDECAR, "classes": rev})
    lab = _labels()
    _write_image(tmp_path / "img.png", palette_image(lab))
    cache = OutputCache(tmp_path / "cache")
    scorer = ClassScorer(DenseModel.open(path), CLASSES, cache)
    s = scorer.scores(tmp_path / "img.png")
    assert s.shape == (16, 20, 19) and (s.argmax(2) == lab).all()
    again = ClassScorer(DenseModel.open(path), CLASSES, cache)
    np.testing.assert_array_equal(again.scores(tmp_path / "img.png"), s)
    assert scorer.model_runs == 1 and again.model_runs == 0
    with pytest.raises(ModelError, match="missing nope"):
        class_order(CLASSES, ["nope"], "m")


def test_embedding_model_scores(tmp_path):
    # embeddings = palette-classifier logits used as 19-d features; text = identity rows
    path = make_conv_model(tmp_path / "emb.onnx",
                           sidecar={**PERFECT_SIDECAR, "output": "embeddings",
                                    "logit_scale": 10.0})
    _write_image(tmp_path / "img.png", palette_image(_labels()))
    model = DenseModel.open(path)
    raw = model.run(palette_image(_labels())).transpose(1, 2, 0)
    text = np.eye(19, dtype=np.float32)
    scorer = ClassScorer(model, CLASSES, None, text)
    s = scorer.scores(tmp_path / "img.png")
    f = raw.astype(np.float16).astype(np.float32)
    ref = 10.0 * f / np.linalg.norm(f, axis=2, keepdims=True)
    np.testing.assert_allclose(s, ref, atol=2e-3)
    with pytest.raises(ModelError, match="text embeddings for an embeddings model"):
        ClassScorer(model, CLASSES, None, None)
    with pytest.raises(ModelError, match="dimension 19"):
        ClassScorer(model, CLASSES, None, np.ones((19, 7), np.float32)).scores(
            tmp_path / "img.png")


def test_labeler_upsamples_then_argmax(tmp_path):
    path = make_conv_model(tmp_path / "seg.onnx", pool=4, sidecar=PERFECT_SIDECAR)
    lab = _labels(32, 40)
    _write_image(tmp_path / "img.png", palette_image(lab))
    cache = OutputCache(tmp_path / "cache")
    labeler = Labeler(DenseModel.open(path, role="labeler"), CLASSES, cache)
    out = labeler.labels(tmp_path / "img.png")
    assert out.shape == (32, 40) and out.dtype == np.uint8
    logits = DenseModel.open(path, role="labeler").run(palette_image(lab)).transpose(1, 2, 0)
    up = np.array([[_plain_bilinear(logits, u, v, (32, 40)) for u in range(40)]
                   for v in range(32)])
    differ = out != up.argmax(2)
    assert differ.mean() < 0.01
    # where float32 (cv2) and float64 (plain) disagree, the two classes tie to 1e-4
    margin = up.max(2) - np.take_along_axis(up, out[:, :, None].astype(int), 2)[:, :, 0]
    assert (margin[differ] < 1e-4).all()
    again = Labeler(DenseModel.open(path, role="labeler"), CLASSES, cache)
    np.testing.assert_array_equal(again.labels(tmp_path / "img.png"), out)
    assert again.model_runs == 0 and labeler.model_runs == 1
