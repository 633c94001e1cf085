"""A small dense "vision-language" ONNX model for the synthetic street (docs/design.md section 4).

It recognises the synthetic colours, not language. Each cell of its output grid (stride 4,
like SegFormer's) reads the mean of the central 2 x 2 pixels of its 4 x 4 block (the cell's
centre, docs/design.md section 1), takes the chromaticity ``rgb / (r + g + b)`` (the generator's
shading and texture scale brightness only, :mod:`vlrc_eval.synth.palette`), and the squared
distance ``d_k`` to the chromaticity of each class's surface colour gives

- ``logits``: ``-d_k / sigma^2`` (1, 19, H/4, W/4), a SegFormer-style labeler;
- ``embeddings``: ``Q softmax(-d / sigma^2)`` (1, 32, H/4, W/4) with Q a fixed (32, 19) matrix
  of orthonormal columns, and text embeddings ``t_k = Q e_k`` for the 19 Cityscapes prompts
  ``"a photo of a [CLASS]."``; ``cos(f, t_k)`` is largest for the nearest colour. The prompt
  strings are labels of the rows, nothing reads them: free-form text is not understood.

Both take ``(rgb / 255 - mean) / std`` NCHW float32 of any size (dynamic axes) and undo the
normalisation first, so a wrong mean/std in the caller shows up as wrong classes. The graph
uses only Mul, Add, Slice, AveragePool, Conv, Div, Concat and Softmax (opset 17, IR 8).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..cityscapes import DEFAULT_PROMPT
from ..errors import ConfigError
from ..models.sidecar import CLIP_MEAN, CLIP_STD, IMAGENET_MEAN, IMAGENET_STD
from ..io.atomic import write_bytes, write_text
from .palette import CITYSCAPES_CLASSES, N_CLASSES, chromaticities
from .writer import write_npz

SIGMA = 0.02  # chromaticity units; the classes' colours are >= 0.05 apart
EMBED_DIM = 32
PROMPT = DEFAULT_PROMPT
NOTE = ("vlrc-eval synth colour model: recognises the synthetic street's surface colours by "
        "their chromaticity, not language; for testing the toolkit only")


def text_embeddings() -> tuple[list[str], np.ndarray]:
    """Prompts (19,) and their embeddings (19, 32) float32, unit rows (``Q e_k``)."""
    Q = _basis()
    prompts = [PROMPT.replace("[CLASS]", name) for name in CITYSCAPES_CLASSES]
    return prompts, np.ascontiguousarray(Q.T, dtype=np.float32)


def _basis() -> np.ndarray:
    """(32, 19) float64 with orthonormal columns (fixed: QR of a seeded Gaussian)."""
    rng = np.random.default_rng(20240531)
    Q, R = np.linalg.qr(rng.standard_normal((EMBED_DIM, N_CLASSES)))
    return Q * np.sign(np.diag(R))[None, :]


def build_model(output: str = "embeddings", proto: np.ndarray | None = None,
                basis: np.ndarray | None = None):
    """The ONNX ModelProto (``output`` "embeddings" or "logits").

    proto: (C, 3) float64 chromaticities of the classes (default: the street's 19,
    :func:`~vlrc_eval.synth.palette.chromaticities`); basis: (D, C) float64 orthonormal
    columns, the classes' embeddings (default: :func:`_basis`)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    if output not in ("embeddings", "logits"):
        raise ConfigError(where="model output", expected="embeddings or logits",
                          found=repr(output), fix="pick one of the two")
    mean, std = (CLIP_MEAN, CLIP_STD) if output == "embeddings" else (IMAGENET_MEAN, IMAGENET_STD)
    proto = chromaticities() if proto is None else np.asarray(proto, np.float64)  # (C, 3)
    n_classes = len(proto)
    w = np.concatenate([np.ones((n_classes, 3)), -2.0 * proto], axis=1) / -(SIGMA ** 2)
    b = (proto ** 2).sum(axis=1) / -(SIGMA ** 2)

    def const(name, array):
        return numpy_helper.from_array(np.asarray(array, dtype=np.float32), name)

    inits = [const("std", np.reshape(std, (1, 3, 1, 1))),
             const("mean", np.reshape(mean, (1, 3, 1, 1))),
             const("ones", np.ones((1, 3, 1, 1))), const("eps", np.array(1e-6)),
             const("w_dist", w.reshape(n_classes, 6, 1, 1)), const("b_dist", b),
             numpy_helper.from_array(np.array([1, 1], np.int64), "crop_starts"),
             numpy_helper.from_array(np.array([2**62, 2**62], np.int64), "crop_ends"),
             numpy_helper.from_array(np.array([2, 3], np.int64), "crop_axes")]
    nodes = [
        helper.make_node("Mul", ["image", "std"], ["scaled"]),
        helper.make_node("Add", ["scaled", "mean"], ["rgb01"]),
        helper.make_node("Slice", ["rgb01", "crop_starts", "crop_ends", "crop_axes"],
                         ["shifted"]),
        helper.make_node("AveragePool", ["shifted"], ["pooled"], kernel_shape=[2, 2],
                         strides=[4, 4]),
        helper.make_node("Conv", ["pooled", "ones"], ["brightness"]),
        helper.make_node("Add", ["brightness", "eps"], ["brightness_eps"]),
        helper.make_node("Div", ["pooled", "brightness_eps"], ["chroma"]),
        helper.make_node("Mul", ["chroma", "chroma"], ["chroma_sq"]),
        helper.make_node("Concat", ["chroma_sq", "chroma"], ["features"], axis=1),
    ]
    if output == "logits":
        nodes.append(helper.make_node("Conv", ["features", "w_dist", "b_dist"], ["logits"]))
        out_name, out_dim = "logits", n_classes
    else:
        Q = _basis() if basis is None else np.asarray(basis, np.float64)
        inits.append(const("w_embed", Q.reshape(Q.shape[0], n_classes, 1, 1)))
        nodes += [helper.make_node("Conv", ["features", "w_dist", "b_dist"], ["class_logits"]),
                  helper.make_node("Softmax", ["class_logits"], ["probs"], axis=1),
                  helper.make_node("Conv", ["probs", "w_embed"], ["embeddings"])]
        out_name, out_dim = "embeddings", Q.shape[0]
    graph = helper.make_graph(
        nodes, f"vlrc_synth_{output}",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, "H", "W"])],
        [helper.make_tensor_value_info(out_name, TensorProto.FLOAT, [1, out_dim, "h", "w"])],
        initializer=inits, doc_string=NOTE)
    model = helper.make_model(graph, producer_name="vlrc-eval synth", producer_version="1",
                              opset_imports=[helper.make_opsetid("", 17)], doc_string=NOTE)
    model.ir_version = 8
    helper.set_model_props(model, {"note": NOTE})
    onnx.checker.check_model(model)
    return model


def sidecar(output: str) -> dict:
    """The docs/design.md section 4 sidecar of :func:`build_model` (``output``)."""
    mean, std = (CLIP_MEAN, CLIP_STD) if output == "embeddings" else (IMAGENET_MEAN, IMAGENET_STD)
    return {"output": output, "classes": list(CITYSCAPES_CLASSES), "mean": list(mean),
            "std": list(std), "input_size": None, "logit_scale": 100.0, "note": NOTE}


def write_models(folder: str | Path) -> dict[str, Path]:
    """Write the two models, their sidecars, the text embeddings and a README into ``folder``.

    Returns name -> path: "embeddings" (synth_clip.onnx), "text_embeddings"
    (synth_clip_text.npz), "labeller" (synth_segformer.onnx), "readme". The keys become
    synth's ``inputs`` keys (``model_labeller``); they keep the spelling of stored results.
    """
    folder = Path(folder)
    out = {}
    for output, stem, key in (("embeddings", "synth_clip", "embeddings"),
                              ("logits", "synth_segformer", "labeller")):
        path = folder / f"{stem}.onnx"
        write_bytes(path, build_model(output).SerializeToString(deterministic=True))
        write_text(folder / f"{stem}.json", json.dumps(sidecar(output), indent=2) + "\n")
        out[key] = path
    prompts, emb = text_embeddings()
    out["text_embeddings"] = folder / "synth_clip_text.npz"
    write_npz(out["text_embeddings"], {"prompts": np.array(prompts), "embeddings": emb})
    out["readme"] = folder / "README.txt"
    write_text(out["readme"], README)
    return out


README = f"""Models written by `vlrc-eval synth`.

{NOTE}.

synth_clip.onnx (+ .json sidecar): output "embeddings" (1, {EMBED_DIM}, H/4, W/4), CLIP
  mean/std, dynamic input size. Text embeddings of the 19 Cityscapes prompts
  "{PROMPT}" are in synth_clip_text.npz (prompts, embeddings ({N_CLASSES}, {EMBED_DIM})).
  Class scores are 100 * cos(feature, text embedding).
synth_segformer.onnx (+ .json sidecar): output "logits" (1, {N_CLASSES}, H/4, W/4), ImageNet
  mean/std: usable as the pseudo labeler (--labeler).

Each output cell's class comes from the chromaticity of the central 2 x 2 pixels of its
4 x 4 block, matched to the colours the generator paints each class with. On real images the
output is meaningless.
"""
