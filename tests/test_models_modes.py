"""Inference modes of the runner (stretch, keep-ratio, mmseg slide), class synonyms and
batched, look-ahead scoring, against plain loops written here."""
import json

import numpy as np
import pytest

from _seg_scenes import make_conv_model
from vlrc_eval.cityscapes import CLASSES
from vlrc_eval.errors import ConfigError, ModelError
from vlrc_eval.models.cache import OutputCache
from vlrc_eval.models.onnx_model import DenseModel
from vlrc_eval.models.scoring import ClassScorer, Labeler, class_synonyms
from vlrc_eval.models.sidecar import Sidecar, parse_sidecar
from vlrc_eval.models.tiling import slide_windows


def _plain_resize(img, out_h, out_w):
    """(h, w, C) -> (out_h, out_w, C) bilinear, half-pixel centres, edge clamp (loops)."""
    h, w = img.shape[:2]
    out = np.zeros((out_h, out_w, img.shape[2]), np.float64)
    for i in range(out_h):
        y = min(max((i + 0.5) * h / out_h - 0.5, 0.0), h - 1)
        y0 = int(np.floor(y)); y1 = min(y0 + 1, h - 1); fy = y - y0
        for j in range(out_w):
            x = min(max((j + 0.5) * w / out_w - 0.5, 0.0), w - 1)
            x0 = int(np.floor(x)); x1 = min(x0 + 1, w - 1); fx = x - x0
            out[i, j] = ((1 - fy) * ((1 - fx) * img[y0, x0] + fx * img[y0, x1])
                         + fy * ((1 - fx) * img[y1, x0] + fx * img[y1, x1]))
    return out


def _plain_slide(run, image, crop, stride, channels):
    """mmseg's slide_inference written out: image (3, H, W) float, run(x (1,3,h,w)) ->
    (1, C, h', w')."""
    _, H, W = image.shape
    h_crop, w_crop = crop
    h_stride, w_stride = stride
    h_grids = max(H - h_crop + h_stride - 1, 0) // h_stride + 1
    w_grids = max(W - w_crop + w_stride - 1, 0) // w_stride + 1
    preds = np.zeros((channels, H, W))
    count = np.zeros((H, W))
    for h_idx in range(h_grids):
        for w_idx in range(w_grids):
            y1 = h_idx * h_stride
            x1 = w_idx * w_stride
            y2 = min(y1 + h_crop, H)
            x2 = min(x1 + w_crop, W)
            y1 = max(y2 - h_crop, 0)
            x1 = max(x2 - w_crop, 0)
            out = run(image[None, :, y1:y2, x1:x2].astype(np.float32))[0]
            up = _plain_resize(out.transpose(1, 2, 0), y2 - y1, x2 - x1).transpose(2, 0, 1)
            preds[:, y1:y2, x1:x2] += up
            count[y1:y2, x1:x2] += 1
    return preds / count


def _random_conv(path, channels=5, pool=2, sidecar=None, seed=0):
    rng = np.random.default_rng(seed)
    return make_conv_model(path, out_channels=channels, weights=rng.normal(size=(channels, 3)),
                           bias=rng.normal(size=channels), pool=pool, sidecar=sidecar)


def test_slide_windows_cover_and_stay_inside():
    boxes = slide_windows((620, 2048), (1024, 1024), (768, 768))
    assert boxes == [(0, 620, 0, 1024), (0, 620, 768, 1792), (0, 620, 1024, 2048)]
    boxes = slide_windows((352, 1162), (352, 352), (234, 234))
    assert len(boxes) == 5 and boxes[-1] == (0, 352, 810, 1162)
    assert all(x2 - x1 == 352 for _, _, x1, x2 in boxes)


@pytest.mark.parametrize("H, W, crop, stride", [(30, 70, (16, 24), (10, 17)),
                                                (12, 50, (16, 16), (8, 12)),
                                                (33, 33, (32, 32), (31, 31))])
def test_slide_equals_plain_loop(tmp_path, H, W, crop, stride):
    side = {"output": "logits", "classes": [f"c{i}" for i in range(5)], "mean": [0.4] * 3,
            "std": [0.3] * 3, "input_size": None,
            "slide": {"crop": list(crop), "stride": list(stride)}}
    path = _random_conv(tmp_path / "m.onnx", sidecar=side)
    model = DenseModel.open(path)
    rgb = np.random.default_rng(1).integers(0, 256, (H, W, 3)).astype(np.uint8)
    got = model.run(rgb)
    x = ((rgb / 255.0 - 0.4) / 0.3).transpose(2, 0, 1)
    want = _plain_slide(lambda t: model.session.run(None, {"image": t})[0], x, crop, stride, 5)
    assert got.shape == (5, H, W)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)


def test_keep_ratio_factor_and_slide_on_resized_image(tmp_path):
    s = parse_sidecar({"resize": "keep-ratio", "scale": [2048, 1024], "input_size": None}, "m")
    f = min(2048 / 1241, 1024 / 376)
    assert s.resized_hw((376, 1241)) == (int(376 * f + 0.5), int(1241 * f + 0.5)) == (621, 2048)
    side = {"output": "logits", "classes": [f"c{i}" for i in range(5)], "mean": [0.0] * 3,
            "std": [1.0] * 3, "resize": "keep-ratio", "scale": [40, 20],
            "slide": {"crop": [16, 16], "stride": [12, 12]}}
    path = _random_conv(tmp_path / "m.onnx", sidecar=side)
    model = DenseModel.open(path)
    rgb = np.random.default_rng(2).integers(0, 256, (30, 50, 3)).astype(np.uint8)
    got = model.run(rgb)
    assert got.shape == (5, 20, 33)  # factor min(40/50, 20/30) = 2/3
    import cv2
    small = cv2.resize(rgb, (33, 20), interpolation=cv2.INTER_LINEAR) / 255.0
    want = _plain_slide(lambda t: model.session.run(None, {"image": t})[0],
                        small.transpose(2, 0, 1), (16, 16), (12, 12), 5)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)


def test_every_mode_key_changes_the_cache_key():
    base = {"input_size": None}
    variants = [base, {**base, "resize": "keep-ratio", "scale": [2048, 1024]},
                {**base, "resize": "keep-ratio", "scale": [1024, 512]},
                {**base, "slide": {"crop": [32, 32], "stride": [16, 16]}},
                {**base, "slide": {"crop": [32, 32], "stride": [24, 16]}},
                {**base, "slide": {"crop": [32, 48], "stride": [16, 16]}},
                {"input_size": [32, 32], "slide": {"crop": [32, 32], "stride": [16, 16]}}]
    prep = [json.dumps(parse_sidecar(v, "m").preprocessing(), sort_keys=True) for v in variants]
    assert len(set(prep)) == len(prep)
    # and the setup digest results record (two sidecars of one .onnx never merge)
    digests = set()
    for v in variants:
        m = DenseModel.__new__(DenseModel)
        m.sha256, m.sidecar, m.external_data = "0" * 64, parse_sidecar(v, "m"), {}
        digests.add(m.setup_sha256())
    assert len(digests) == len(variants)
    # the default keeps today's description (existing caches stay valid)
    assert "mode" not in Sidecar().preprocessing()


@pytest.mark.parametrize("data, match", [
    ({"resize": "crop"}, '"resize" "stretch" or "keep-ratio"'),
    ({"resize": "keep-ratio"}, r'"scale": \[long, short\] with "resize": "keep-ratio"'),
    ({"scale": [2048, 1024]}, '"scale" only with "resize": "keep-ratio"'),
    ({"resize": "keep-ratio", "scale": [2048]}, '"scale .long, short." as two positive'),
    ({"resize": "keep-ratio", "scale": [2048, 1024], "input_size": [512, 1024]},
     '"input_size" null with "resize": "keep-ratio"'),
    ({"slide": {"crop": [32, 32]}}, r'"slide" as \{"crop"'),
    ({"slide": {"crop": [32, 0], "stride": [16, 16]}}, "slide crop"),
    ({"slide": {"crop": [32, 32], "stride": [16, -1]}}, "slide stride"),
    ({"input_size": [16, 16], "slide": {"crop": [32, 32], "stride": [16, 16]}},
     r"equal to the slide crop \[32, 32\]"),
])
def test_bad_mode_keys(data, match):
    with pytest.raises(ModelError, match=match):
        parse_sidecar(data, "m.json")


def test_fixed_input_model_smaller_image_than_crop(tmp_path):
    side = {"output": "logits", "classes": [f"c{i}" for i in range(19)], "mean": [0.0] * 3,
            "std": [1.0] * 3, "input_size": [8, 10],
            "slide": {"crop": [8, 10], "stride": [4, 5]}}
    path = make_conv_model(tmp_path / "m.onnx", fixed_hw=(8, 10), sidecar=side)
    model = DenseModel.open(path)
    assert model.run(np.zeros((8, 25, 3), np.uint8)).shape == (19, 8, 25)
    with pytest.raises(ModelError, match="slide windows of the model's fixed input 8x10, found "
                       "a resized image of 6x25"):
        model.run(np.zeros((6, 25, 3), np.uint8))


def test_class_synonyms_max_over_names(tmp_path):
    names = [f"n{i}" for i in range(6)]
    side = {"output": "logits", "classes": names, "mean": [0.0] * 3, "std": [1.0] * 3,
            "input_size": None}
    path = _random_conv(tmp_path / "m.onnx", channels=6, pool=1, sidecar=side)
    model = DenseModel.open(path)
    rgb = np.random.default_rng(3).integers(0, 256, (8, 9, 3)).astype(np.uint8)
    import cv2
    cv2.imwrite(str(tmp_path / "a.png"), rgb[:, :, ::-1])
    raw = model.run(rgb).transpose(1, 2, 0)
    scores = ClassScorer(model, ["n0, n3", "n5", "n1,n2,n4"]).scores(tmp_path / "a.png")
    want = np.stack([np.maximum(raw[..., 0], raw[..., 3]), raw[..., 5],
                     raw[..., [1, 2, 4]].max(axis=2)], axis=2)
    np.testing.assert_allclose(scores, want.astype(np.float16), rtol=1e-3, atol=1e-3)
    assert class_synonyms(["a", "b, c"]) == [("a",), ("b", "c")]
    with pytest.raises(ConfigError, match="each name in one class, found 'b' in classes 0 and 1"):
        class_synonyms(["a,b", "b"])
    with pytest.raises(ConfigError, match="comma-separated class names, found an empty name"):
        class_synonyms(["a,,b"])
    with pytest.raises(ModelError, match="missing n9"):
        ClassScorer(model, ["n0,n9"])


def _frames(folder, n, hw=(12, 16)):
    import cv2
    rng = np.random.default_rng(4)
    paths = []
    for i in range(n):
        p = folder / f"{i:06d}.png"
        cv2.imwrite(str(p), rng.integers(0, 256, hw + (3,)).astype(np.uint8))
        paths.append(p)
    return paths


def _batch_conv(path, channels=19, sidecar=None):
    """A 1x1 conv with a dynamic batch axis."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper
    rng = np.random.default_rng(5)
    graph = helper.make_graph(
        [helper.make_node("Conv", ["image", "w", "b"], ["out"])], "g",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, ["N", 3, "H", "W"])],
        [helper.make_tensor_value_info("out", TensorProto.FLOAT, ["N", channels, "H", "W"])],
        initializer=[numpy_helper.from_array(rng.normal(size=(channels, 3, 1, 1)).astype(
            np.float32), "w"), numpy_helper.from_array(np.zeros(channels, np.float32), "b")])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.save(model, str(path))
    path.with_suffix(".json").write_text(json.dumps(sidecar or {"input_size": None}))
    return path


@pytest.mark.parametrize("slide", [None, {"crop": [8, 8], "stride": [6, 6]}])
def test_batched_lookahead_equals_serial(tmp_path, slide):
    paths = _frames(tmp_path, 7)
    side = {"input_size": None, "mean": [0.5] * 3, "std": [0.25] * 3}
    if slide:
        side["slide"] = slide
    model_path = _batch_conv(tmp_path / "m.onnx", sidecar=side)
    serial = ClassScorer(DenseModel.open(model_path), CLASSES, OutputCache(tmp_path / "c1"))
    want = [serial.scores(p) for p in paths]
    model = DenseModel.open(model_path)
    assert model.batchable
    calls = []
    forward = model._forward
    model._forward = lambda x: (calls.append(x.shape[0]), forward(x))[1]
    cache = OutputCache(tmp_path / "c2")
    batched = ClassScorer(model, CLASSES, cache, batch=3)
    batched.expect(paths)
    got = [batched.scores(p) for p in paths]
    batched.close()
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a, b)
    assert batched.model_runs == 7 and len(calls) == 3
    assert sum(calls) == 7 * len(model.prepare(np.zeros((12, 16, 3), np.uint8))[0])
    assert cache.misses == 7 and cache.hits == 0
    again = ClassScorer(DenseModel.open(model_path), CLASSES, cache, batch=3)
    again.expect(paths)
    assert all(np.array_equal(again.scores(p), w) for p, w in zip(paths, want))
    assert again.model_runs == 0


def test_batched_labeler_equals_serial(tmp_path):
    paths = _frames(tmp_path, 5, hw=(10, 14))
    model_path = _batch_conv(tmp_path / "m.onnx", sidecar={"input_size": None})
    serial = Labeler(DenseModel.open(model_path, role="labeler"), CLASSES)
    want = [serial.labels(p) for p in paths]
    batched = Labeler(DenseModel.open(model_path, role="labeler"), CLASSES, batch=2)
    batched.expect(paths)
    got = [batched.labels(p) for p in paths]
    assert all(np.array_equal(a, b) for a, b in zip(got, want))
    assert batched.model_runs == 5
    with pytest.raises(ConfigError, match="--batch: expected a batch of at least 1"):
        Labeler(DenseModel.open(model_path, role="labeler"), CLASSES, batch=0)


def test_external_weight_files_enter_the_cache_key(tmp_path):
    import onnx

    path = _random_conv(tmp_path / "m.onnx", sidecar={"input_size": None,
                                                      "classes": [f"c{i}" for i in range(5)]})
    inline = DenseModel.open(path).cache_key_parts()
    assert "external_data_sha256" not in inline
    proto = onnx.load(str(path))
    onnx.save_model(proto, str(path), save_as_external_data=True, all_tensors_to_one_file=True,
                    location="m.onnx.data", size_threshold=0)
    first = DenseModel.open(path).cache_key_parts()
    assert set(first["external_data_sha256"]) == {"m.onnx.data"}
    data = bytearray((tmp_path / "m.onnx.data").read_bytes())
    data[0] ^= 1  # other weights, same .onnx file
    (tmp_path / "m.onnx.data").write_bytes(bytes(data))
    second = DenseModel.open(path).cache_key_parts()
    assert second["model_sha256"] == first["model_sha256"]
    assert second["external_data_sha256"] != first["external_data_sha256"]
    (tmp_path / "m.onnx.data").unlink()
    with pytest.raises(ModelError, match="m.onnx.data: expected the model's external data file"):
        DenseModel.open(path)
