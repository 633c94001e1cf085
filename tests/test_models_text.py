"""models.text: prompts, npz text embeddings, ONNX text encoder + tokenizer.json, cos scores."""
import numpy as np
import pytest

from vlrc_eval.cityscapes import CLASSES
from vlrc_eval.errors import ConfigError, FileFormatError, ModelError
from vlrc_eval.models.text import (class_prompts, class_scores, encode_prompts,
                                   load_text_embeddings)


def test_prompts():
    p = class_prompts(CLASSES)
    assert p[0] == "a photo of a road." and p[6] == "a photo of a traffic light." and len(p) == 19
    assert class_prompts(["car"], "[CLASS] in the street") == ["car in the street"]
    with pytest.raises(ConfigError, match=r"template containing \[CLASS\]"):
        class_prompts(CLASSES, "a photo")


def test_npz_embeddings(tmp_path):
    rng = np.random.default_rng(0)
    emb = rng.standard_normal((19, 8))
    np.savez(tmp_path / "t.npz", prompts=np.array(class_prompts(CLASSES)), embeddings=emb)
    prompts, text = load_text_embeddings(tmp_path / "t.npz", 19)
    assert prompts[1] == "a photo of a sidewalk."
    np.testing.assert_allclose(text, emb / np.linalg.norm(emb, axis=1, keepdims=True), rtol=1e-6)
    np.savez(tmp_path / "bad.npz", embeddings=emb[:5])
    with pytest.raises(FileFormatError, match=r"embeddings of shape \(19, D\)"):
        load_text_embeddings(tmp_path / "bad.npz", 19)
    np.savez(tmp_path / "nokey.npz", feats=emb)
    with pytest.raises(FileFormatError, match="an 'embeddings' array"):
        load_text_embeddings(tmp_path / "nokey.npz", 19)
    with pytest.raises(FileFormatError, match="no such file"):
        load_text_embeddings(tmp_path / "none.npz", 19)
    np.savez(tmp_path / "nan.npz", embeddings=emb * np.nan)
    with pytest.raises(FileFormatError, match="finite embeddings"):
        load_text_embeddings(tmp_path / "nan.npz", 19)


def test_class_scores_are_scaled_cosines():
    rng = np.random.default_rng(0)
    f = rng.standard_normal((3, 4, 8))
    t = rng.standard_normal((5, 8))
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    s = class_scores(f, t.astype(np.float32), 100.0)
    for i in range(3):
        for j in range(4):
            ref = 100 * (t @ f[i, j]) / np.linalg.norm(f[i, j])
            np.testing.assert_allclose(s[i, j], ref, rtol=1e-4, atol=1e-4)


def _text_encoder(path, vocab_size, dim, length, with_mask):
    import onnx
    from onnx import TensorProto, helper, numpy_helper
    table = np.random.default_rng(1).standard_normal((vocab_size, dim)).astype(np.float32)
    inputs = [helper.make_tensor_value_info("input_ids", TensorProto.INT64, [1, length])]
    if with_mask:
        inputs.append(helper.make_tensor_value_info("attention_mask", TensorProto.INT64,
                                                    [1, length]))
    nodes = [helper.make_node("Gather", ["table", "input_ids"], ["g"], axis=0),
             helper.make_node("ReduceMean", ["g"], ["out"], axes=[1], keepdims=0)]
    graph = helper.make_graph(nodes, "text", inputs,
                              [helper.make_tensor_value_info("out", TensorProto.FLOAT, [1, dim])],
                              initializer=[numpy_helper.from_array(table, "table")])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.save(model, str(path))
    return table


@pytest.mark.parametrize("length, with_mask", [(None, False), (8, True)])
def test_onnx_text_encoder_with_tokenizer(tmp_path, length, with_mask):
    tokenizers = pytest.importorskip("tokenizers")
    words = sorted({w for p in class_prompts(CLASSES) for w in p.replace(".", " .").split()})
    vocab = {"[PAD]": 0, "[UNK]": 1, **{w: i + 2 for i, w in enumerate(words)}}
    tok = tokenizers.Tokenizer(tokenizers.models.WordLevel(vocab, unk_token="[UNK]"))
    tok.pre_tokenizer = tokenizers.pre_tokenizers.Whitespace()
    tok.save(str(tmp_path / "tokenizer.json"))
    table = _text_encoder(tmp_path / "text.onnx", len(vocab), 6, length or "L", with_mask)
    prompts = class_prompts(CLASSES)
    emb = encode_prompts(tmp_path / "text.onnx", tmp_path / "tokenizer.json", prompts)
    assert emb.shape == (19, 6)
    for i, p in enumerate(prompts):
        ids = [vocab[w] for w in p.replace(".", " .").split()]
        if length:
            ids = (ids + [0] * length)[:length]
        ref = table[ids].mean(0)
        np.testing.assert_allclose(emb[i], ref / np.linalg.norm(ref), rtol=1e-5, atol=1e-6)


def test_text_encoder_errors(tmp_path):
    pytest.importorskip("tokenizers")
    (tmp_path / "tokenizer.json").write_text("{}")
    with pytest.raises(FileFormatError, match="HuggingFace tokenizer.json"):
        encode_prompts(tmp_path / "t.onnx", tmp_path / "tokenizer.json", ["a"])
    import tokenizers
    tok = tokenizers.Tokenizer(tokenizers.models.WordLevel({"a": 0, "[UNK]": 1},
                                                           unk_token="[UNK]"))
    tok.save(str(tmp_path / "tokenizer.json"))
    with pytest.raises(ModelError, match="an ONNX text encoder"):
        encode_prompts(tmp_path / "t.onnx", tmp_path / "tokenizer.json", ["a"])
    from _seg_scenes import make_conv_model
    make_conv_model(tmp_path / "conv.onnx")
    with pytest.raises(ModelError, match="inputs input_ids"):
        encode_prompts(tmp_path / "conv.onnx", tmp_path / "tokenizer.json", ["a"])


class _Encoding:
    def __init__(self, ids):
        self.ids = ids


class _TokenizerV0:
    """The tokenizers 0.x shape: encode on the Tokenizer, padding a dict."""

    padding = {"pad_id": 7}

    def encode(self, text):
        return _Encoding([len(w) for w in text.split()])


class _Compiled:
    def encode(self, text):
        return _Encoding([len(w) for w in text.split()])


class _Padding:
    pad_id = 3


class _TokenizerV1:
    """The tokenizers 1.x shape: encode on the compiled tokenizer, padding an object."""

    padding = _Padding()

    def compile(self):
        return _Compiled()


@pytest.mark.parametrize("tok, pad_id", [(_TokenizerV0(), 7), (_TokenizerV1(), 3)])
def test_tokenizer_api_of_both_major_versions(tok, pad_id):
    from vlrc_eval.models.text import tokenizer_api

    encode, pad = tokenizer_api(tok)
    assert encode("a photo of") == [1, 5, 2]
    assert pad == pad_id


def test_tokenizer_api_without_padding_pads_with_zero():
    from vlrc_eval.models.text import tokenizer_api

    tok = _TokenizerV1()
    tok.padding = None
    assert tokenizer_api(tok)[1] == 0


def test_tokenizer_that_does_not_compile_is_one_line_error():
    from vlrc_eval.models.text import tokenizer_api

    class Broken(_TokenizerV1):
        def compile(self):
            raise ValueError("unknown  normalizer type\n 'Frobnicate'")

    with pytest.raises(FileFormatError, match=r"t\.json: expected a tokenizer.json tokenizers "
                       r"can compile, found unknown normalizer type 'Frobnicate'"):
        tokenizer_api(Broken(), "t.json")


def test_tokenizer_of_another_api_is_one_line_error():
    from vlrc_eval.models.text import tokenizer_api

    class Other:  # neither encode nor compile: a tokenizers release outside the bounds
        padding = None

    with pytest.raises(ConfigError, match=r"tokenizers .* without either.*pip install "
                       r"'tokenizers>=0.15,<2'"):
        tokenizer_api(Other())


def test_installed_tokenizers_pads_to_the_encoder_length(tmp_path):
    """With the installed tokenizers (0.x or 1.x), a tokenizer whose padding sets pad_id pads
    a fixed-length encoder with that id."""
    tokenizers = pytest.importorskip("tokenizers")
    vocab = {"[PAD]": 0, "[UNK]": 1, "a": 2, "photo": 3, "[X]": 4}
    tok = tokenizers.Tokenizer(tokenizers.models.WordLevel(vocab, unk_token="[UNK]"))
    tok.pre_tokenizer = tokenizers.pre_tokenizers.Whitespace()
    try:
        tok.padding = tokenizers.Padding(pad_id=4, pad_token="[X]")  # 1.x
    except AttributeError:
        tok.enable_padding(pad_id=4, pad_token="[X]")  # 0.x
    tok.save(str(tmp_path / "tokenizer.json"))
    table = _text_encoder(tmp_path / "text.onnx", len(vocab), 5, 6, False)
    emb = encode_prompts(tmp_path / "text.onnx", tmp_path / "tokenizer.json", ["a photo"])
    ref = table[[2, 3, 4, 4, 4, 4]].mean(0)
    np.testing.assert_allclose(emb[0], ref / np.linalg.norm(ref), rtol=1e-5, atol=1e-6)
