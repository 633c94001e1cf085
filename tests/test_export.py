"""``vlrc-eval export``: tiny random-weight checkpoints of each architecture (tests/
_export_models.py) exported from their folders, the ONNX outputs checked against torch here,
and the error paths. Skips without the ``export`` extra (torch, transformers)."""
import json
import os
from pathlib import Path

import numpy as np
import pytest

if os.environ.get("VLRC_REQUIRE_EXPORT") == "1":  # CI with the extra: fail, never skip
    import tokenizers  # noqa: F401
    import torch  # noqa: F401
    import transformers  # noqa: F401

torch = pytest.importorskip("torch", reason="the export extra (torch) is not installed")
pytest.importorskip("transformers", reason="the export extra (transformers) is not installed")
pytest.importorskip("tokenizers", reason="tokenizers is not installed")

from _export_models import clip_checkpoint, clipseg_checkpoint, segformer_checkpoint  # noqa: E402
from vlrc_eval.cityscapes import CLASSES  # noqa: E402
from vlrc_eval.errors import ConfigError, ModelError  # noqa: E402
from vlrc_eval.models.onnx_model import DenseModel  # noqa: E402
from vlrc_eval.models.sidecar import Sidecar, read_sidecar  # noqa: E402


@pytest.fixture(scope="module")
def ckpts(tmp_path_factory):
    root = tmp_path_factory.mktemp("ckpt")
    return {"clipseg": clipseg_checkpoint(root / "clipseg"),
            "segformer": segformer_checkpoint(root / "segformer"),
            "clip": clip_checkpoint(root / "clip")}


@pytest.fixture(scope="module")
def exported(ckpts, tmp_path_factory):
    from vlrc_eval.export import clip_text, clipseg, maskclip, segformer

    out = tmp_path_factory.mktemp("onnx")
    return {"clipseg": clipseg.export(str(ckpts["clipseg"]), out / "clipseg.onnx"),
            "segformer": segformer.export(str(ckpts["segformer"]), out / "segformer.onnx"),
            "maskclip": maskclip.export(str(ckpts["clip"]), out / "maskclip.onnx"),
            "clip_text": clip_text.export(str(ckpts["clip"]), out / "clip_text.onnx"),
            "root": out}


def _rgb(h, w, seed=3):
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3)).astype(np.uint8)


def _tokens(folder, text):
    from tokenizers import Tokenizer
    return Tokenizer.from_file(str(Path(folder) / "tokenizer.json")).encode(text).ids


def test_files_are_self_contained_with_sidecars(exported, ckpts):
    import onnx

    root = exported["root"]
    assert not list(root.glob("*.data"))
    for name in ("clipseg", "segformer", "maskclip"):
        side = json.loads((root / f"{name}.json").read_text())
        assert str(ckpts["clip" if name == "maskclip" else name]) in side["note"]
        assert "vlrc-eval" in side["note"]
        meta = {p.key: p.value for p in onnx.load(str(root / f"{name}.onnx")).metadata_props}
        assert meta["checkpoint"].endswith(name if name != "maskclip" else "clip")
    for summary in exported.values():
        if isinstance(summary, dict):
            assert summary["parity"]["max_abs_diff"] <= summary["parity"]["tolerance"]
    assert (root / "maskclip_text.npz").is_file() and (root / "clip_text_tokenizer.json").is_file()


def test_clipseg_equals_the_stock_forward(exported, ckpts):
    from transformers import AutoTokenizer, CLIPSegForImageSegmentation

    path = exported["root"] / "clipseg.onnx"
    side = read_sidecar(path)
    assert side.classes == CLASSES and side.input_size == (64, 64) and side.slide is None
    assert side.mean == (0.485, 0.456, 0.406)  # the checkpoint's preprocessor_config.json
    model = DenseModel.open(path)
    assert model.batchable
    rgb = _rgb(50, 170)
    got = model.run(rgb)
    stock = CLIPSegForImageSegmentation.from_pretrained(ckpts["clipseg"]).eval()
    tok = AutoTokenizer.from_pretrained(ckpts["clipseg"])
    prompts = [f"a photo of a {c}." for c in CLASSES]
    batch = tok(prompts, padding=True, return_tensors="pt")
    x = torch.from_numpy(model.preprocess(rgb)).repeat(len(prompts), 1, 1, 1)
    with torch.no_grad():
        want = stock(pixel_values=x, **batch).logits.numpy()
    assert got.shape == want.shape == (19, 64, 64)
    np.testing.assert_allclose(got, want, atol=1e-4 * np.ptp(want))
    # a batch of two images is two single runs
    two = model.run_prepared([model.prepare(rgb), model.prepare(_rgb(64, 64, 5))])
    np.testing.assert_allclose(two[0], got, atol=1e-5 * np.ptp(want))
    np.testing.assert_allclose(two[1], model.run(_rgb(64, 64, 5)), atol=1e-5 * np.ptp(want))


def test_clipseg_synonyms_and_slide_tiling(ckpts, tmp_path):
    from vlrc_eval.export import clipseg
    from vlrc_eval.models.scoring import ClassScorer

    classes = list(CLASSES)
    classes[11] = "person,pedestrian"
    out = tmp_path / "syn.onnx"
    summary = clipseg.export(str(ckpts["clipseg"]), out, classes, tiling="slide")
    side = read_sidecar(out)
    assert len(side.classes) == 20 and side.classes[11:13] == ("person", "pedestrian")
    assert "a photo of a pedestrian." in summary["prompts"]
    assert side.resize == "keep-ratio" and side.slide == ((64, 64), (43, 43))
    model = DenseModel.open(out)
    rgb = _rgb(40, 150)
    import cv2
    cv2.imwrite(str(tmp_path / "a.png"), rgb[:, :, ::-1])
    raw = model.run(rgb)
    assert raw.shape == (20, 64, 240)  # keep-ratio to height 64: 150 * 64 / 40
    scores = ClassScorer(model, classes).scores(tmp_path / "a.png")
    assert scores.shape == (64, 240, 19)
    np.testing.assert_allclose(scores[:, :, 11], np.maximum(raw[11], raw[12]).astype(np.float16),
                               rtol=2e-3, atol=2e-3)


def test_segformer_equals_transformers(exported, ckpts):
    from transformers import SegformerForSemanticSegmentation

    path = exported["root"] / "segformer.onnx"
    side = read_sidecar(path, "labeler")
    assert side.resize == "keep-ratio" and side.scale == (2048, 1024)
    assert side.slide == ((1024, 1024), (768, 768)) and side.classes == CLASSES
    plain = Sidecar(**{**side.__dict__, "resize": "stretch", "scale": None, "slide": None})
    model = DenseModel.open(path, role="labeler", sidecar=plain)
    rgb = _rgb(72, 100)
    got = model.run(rgb)
    stock = SegformerForSemanticSegmentation.from_pretrained(ckpts["segformer"]).eval()
    with torch.no_grad():
        want = stock(pixel_values=torch.from_numpy(model.preprocess(rgb))).logits[0].numpy()
    assert got.shape == want.shape == (19, 18, 25)
    np.testing.assert_allclose(got, want, atol=1e-4 * np.ptp(want))


def test_segformer_needs_cityscapes_names(tmp_path):
    from transformers import SegformerConfig, SegformerForSemanticSegmentation

    from vlrc_eval.export import segformer

    config = SegformerConfig(depths=[1, 1, 1, 1], hidden_sizes=[8, 8, 8, 8],
                             num_attention_heads=[1, 1, 1, 1], decoder_hidden_size=8,
                             num_labels=19)
    SegformerForSemanticSegmentation(config).save_pretrained(tmp_path / "generic")
    with pytest.raises(ConfigError, match="id2label naming the 19 Cityscapes classes, found "
                       "label_0"):
        segformer.export(str(tmp_path / "generic"), tmp_path / "s.onnx")
    with pytest.raises(ConfigError, match="--classes: expected 19 names"):
        segformer.export(str(tmp_path / "generic"), tmp_path / "s.onnx", ["road"])
    assert not (tmp_path / "s.onnx").exists()


def _plain_maskclip(model, x):
    """MaskCLIP dense features written out with the checkpoint's weights (torch ops)."""
    import torch.nn.functional as F
    v = model.vision_model
    p = model.config.vision_config.patch_size
    n, _, H, W = x.shape
    states = v(pixel_values=x, interpolate_pos_encoding=True,
               output_hidden_states=True).hidden_states
    last = v.encoder.layers[-1]
    h = F.layer_norm(states[-2], (states[-2].shape[-1],), last.layer_norm1.weight,
                     last.layer_norm1.bias, last.layer_norm1.eps)
    val = h @ last.self_attn.v_proj.weight.T + last.self_attn.v_proj.bias
    val = val @ last.self_attn.out_proj.weight.T + last.self_attn.out_proj.bias
    val = F.layer_norm(val, (val.shape[-1],), v.post_layernorm.weight, v.post_layernorm.bias,
                       v.post_layernorm.eps)
    f = (val @ model.visual_projection.weight.T)[:, 1:, :]
    return f.transpose(1, 2).reshape(n, -1, H // p, W // p)


@pytest.mark.parametrize("act", ["quick_gelu", "gelu"])
def test_maskclip_dense_features_and_text(exported, ckpts, tmp_path, act):
    from transformers import CLIPModel

    from vlrc_eval.export import maskclip
    from vlrc_eval.models.text import load_text_embeddings

    if act == "quick_gelu":
        folder, path = ckpts["clip"], exported["root"] / "maskclip.onnx"
    else:
        folder = clip_checkpoint(tmp_path / "gelu", act="gelu")
        path = tmp_path / "mc.onnx"
        maskclip.export(str(folder), path)
    stock = CLIPModel.from_pretrained(folder).eval()
    assert stock.config.vision_config.hidden_act == act
    side = read_sidecar(path)
    assert side.output == "embeddings" and side.input_size is None
    assert side.logit_scale == pytest.approx(float(stock.logit_scale.detach().exp()))
    plain = Sidecar(**{**side.__dict__, "resize": "stretch", "scale": None, "slide": None})
    model = DenseModel.open(path, sidecar=plain)
    rgb = _rgb(48, 112)
    got = model.run(rgb)
    with torch.no_grad():
        want = _plain_maskclip(stock, torch.from_numpy(model.preprocess(rgb)))[0].numpy()
    assert got.shape == want.shape == (24, 3, 7)
    np.testing.assert_allclose(got, want, atol=1e-4 * np.ptp(want))
    prompts, text = load_text_embeddings(path.with_name(path.stem + "_text.npz"), 19)
    assert prompts[0] == "a photo of a road."
    with torch.no_grad():
        t = stock.get_text_features(input_ids=torch.tensor([_tokens(folder, prompts[0])]))
    t = t.pooler_output[0].numpy()
    np.testing.assert_allclose(text[0], t / np.linalg.norm(t), atol=1e-5)


def test_clip_text_through_the_toolkits_encoder(exported, ckpts):
    from transformers import CLIPModel

    from vlrc_eval.models.text import encode_prompts

    root = exported["root"]
    prompts = ["a photo of a bus.", "a photo of a traffic sign.", "street"]
    got = encode_prompts(root / "clip_text.onnx", root / "clip_text_tokenizer.json", prompts)
    stock = CLIPModel.from_pretrained(ckpts["clip"]).eval()
    with torch.no_grad():
        want = np.stack([stock.get_text_features(input_ids=torch.tensor(
            [_tokens(ckpts["clip"], p)])).pooler_output[0].numpy() for p in prompts])
    want /= np.linalg.norm(want, axis=1, keepdims=True)
    np.testing.assert_allclose(got, want, atol=1e-5)


def test_checkpoint_errors(ckpts, tmp_path, monkeypatch):
    import shutil

    from vlrc_eval.export import segformer
    from vlrc_eval.export.common import check_parity

    with pytest.raises(ConfigError, match="--weights: expected a checkpoint folder or a hub id"):
        segformer.export(str(tmp_path / "nowhere"), tmp_path / "s.onnx")
    bad = shutil.copytree(ckpts["segformer"], tmp_path / "no weights")
    (bad / "model.safetensors").unlink()
    with pytest.raises(ConfigError, match=r"model.safetensors: expected the checkpoint's "
                       r"weights .*huggingface-cli download"):
        segformer.export(str(bad), tmp_path / "s.onnx")
    (bad / "config.json").unlink()
    with pytest.raises(ConfigError, match="config.json: expected the checkpoint's config.json"):
        segformer.export(str(bad), tmp_path / "s.onnx")
    notok = shutil.copytree(ckpts["clip"], tmp_path / "no tokenizer")
    (notok / "tokenizer.json").unlink()
    noproc = shutil.copytree(ckpts["segformer"], tmp_path / "no processor")
    (noproc / "preprocessor_config.json").unlink()
    with pytest.raises(ConfigError, match="preprocessor_config.json: expected the checkpoint's "
                       "image preprocessing"):
        segformer.export(str(noproc), tmp_path / "s.onnx")
    from vlrc_eval.export import maskclip
    with pytest.raises(ConfigError, match=r"tokenizer.json: expected the checkpoint's tokenizer "
                       r"\(tokenizer.json, or vocab.json \+ merges.txt\)"):
        maskclip.export(str(notok), tmp_path / "m.onnx")
    vocab = json.loads((ckpts["clip"] / "tokenizer.json").read_text())
    vocab["model"]["vocab"] = {k: v for k, v in vocab["model"]["vocab"].items() if v < 3}
    (notok / "tokenizer.json").write_text(json.dumps(vocab))
    with pytest.raises(ConfigError, match="expected a tokenizer that knows plain English words, "
                       "found only special or unknown ids"):
        maskclip.export(str(notok), tmp_path / "m.onnx")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf"))
    with pytest.raises(ConfigError, match="could not be loaded.*HF_HUB_OFFLINE is set"):
        segformer.export("nobody/no-such-model", tmp_path / "s.onnx")
    with pytest.raises(ModelError, match=r"parity with torch: max \|diff\| <= 0.0001 x the "
                       r"output range .*found max \|diff\| 0.01"):
        check_parity(np.array([0.0, 1.0]), np.array([0.0, 1.01]), "m.onnx")
    assert not (tmp_path / "s.onnx").exists()


def test_cli_export_prints_the_summary(ckpts, tmp_path, capsys):
    from vlrc_eval.cli.main import main

    with pytest.raises(SystemExit) as exc:
        main(["export", "segformer", "--weights", str(ckpts["segformer"]), "--tiling",
              "stretch", "-o", str(tmp_path / "seg.onnx")])
    assert exc.value.code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["tiling"] == "stretch" and Path(summary["model"]).is_file()
    assert read_sidecar(tmp_path / "seg.onnx", "labeler").slide is None
