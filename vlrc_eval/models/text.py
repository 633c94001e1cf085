"""Text embeddings of class prompts and the class scores of embedding models (docs/design.md
section 4).

Prompts default to ``"a photo of a [CLASS]."`` over the 19 Cityscapes classes. Embeddings come
from an ``.npz`` (``prompts`` (C,) str, ``embeddings`` (C, D) float) or from an ONNX text
encoder with its HuggingFace ``tokenizer.json`` (the optional extra ``text``: ``pip install
vlrc-eval[text]``; ``tokenizers`` is imported only here, only when used).

Class scores of a (D, h, w) embedding map are ``logit_scale * cos(f, t_k)``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from .._lazy import onnxruntime
from ..cityscapes import DEFAULT_PROMPT
from ..errors import ConfigError, FileFormatError, ModelError
from ..metrics.similarity import unit_rows


def class_prompts(classes: Sequence[str], template: str = DEFAULT_PROMPT) -> list[str]:
    """One prompt per class: ``template`` with ``[CLASS]`` replaced by the class name."""
    if "[CLASS]" not in template:
        raise ConfigError(where="--prompt", expected="a template containing [CLASS]",
                          found=repr(template), fix='use e.g. "a photo of a [CLASS]."')
    return [template.replace("[CLASS]", name) for name in classes]


def load_text_embeddings(path: str | Path, n_classes: int) -> tuple[list[str], np.ndarray]:
    """Read ``prompts`` and ``embeddings`` (C, D) from an npz. Returns (prompts, (C, D) float32
    unit rows), rows in class order."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            keys = set(data.files)
            if "embeddings" not in keys:
                raise FileFormatError(where=path, expected="an 'embeddings' array (C, D)",
                                      found=f"keys {sorted(keys)}",
                                      fix="save prompts and embeddings with numpy.savez")
            emb = np.asarray(data["embeddings"])
            prompts = [str(p) for p in data["prompts"]] if "prompts" in keys else []
    except FileFormatError:
        raise
    except FileNotFoundError:
        raise FileFormatError(where=path, expected="a text-embedding .npz", found="no such file",
                              fix="check --text-embeddings") from None
    except Exception as exc:  # zipfile/numpy raise many types on damaged archives
        raise FileFormatError(where=path, expected="a text-embedding .npz",
                              found=f"an unreadable file ({exc.__class__.__name__})",
                              fix="save prompts and embeddings with numpy.savez") from None
    if emb.ndim != 2 or emb.shape[0] != n_classes or emb.dtype.kind not in "fiu":
        raise FileFormatError(where=path, expected=f"embeddings of shape ({n_classes}, D)",
                              found=f"shape {tuple(emb.shape)}, dtype {emb.dtype}",
                              fix="write one embedding per evaluated class, in class order")
    if not np.isfinite(emb).all():
        raise FileFormatError(where=path, expected="finite embeddings", found="NaN or inf",
                              fix="recompute the text embeddings")
    if prompts and len(prompts) != n_classes:
        raise FileFormatError(where=path, expected=f"{n_classes} prompts",
                              found=f"{len(prompts)}", fix="one prompt per class")
    return prompts, unit_rows(emb)


def encode_prompts(encoder_path: str | Path, tokenizer_path: str | Path,
                   prompts: Sequence[str], device: str = "cpu") -> np.ndarray:
    """Embed prompts with an ONNX text encoder. Returns (C, D) float32 unit rows.

    The encoder takes ``input_ids`` (1, L) int (and ``attention_mask`` when it has a second
    input) and returns (1, D). L is the encoder's fixed sequence length (CLIP: 77; ids padded
    with the tokenizer's pad id, else 0) or the prompt's own length when dynamic.
    """
    from .onnx_model import providers_for

    try:
        from tokenizers import Tokenizer
    except ImportError:
        raise ConfigError(where="--tokenizer", expected="the 'tokenizers' package",
                          found="not installed", fix="pip install 'vlrc-eval[text]'") from None
    tokenizer_path, encoder_path = Path(tokenizer_path), Path(encoder_path)
    try:
        tokenizer = Tokenizer.from_file(str(tokenizer_path))
    except Exception:  # tokenizers raises its own Exception subclass
        raise FileFormatError(where=tokenizer_path, expected="a HuggingFace tokenizer.json",
                              found="an unreadable file",
                              fix="pass the tokenizer.json of the text encoder") from None
    if not encoder_path.is_file():
        raise ModelError(where=encoder_path, expected="an ONNX text encoder", found="no such file",
                         fix="check --text-encoder")
    ort = onnxruntime()
    try:
        session = ort.InferenceSession(str(encoder_path), providers=providers_for(device))
    except Exception as exc:
        raise ModelError(where=encoder_path, expected="an ONNX model onnxruntime can load",
                         found=" ".join(str(exc).split())[:120], fix="re-export it") from None
    inputs = session.get_inputs()
    if not 1 <= len(inputs) <= 2 or len(inputs[0].shape) != 2:
        raise ModelError(where=encoder_path, expected="inputs input_ids (1, L) [and "
                         "attention_mask (1, L)]",
                         found=", ".join(f"{i.name} {i.shape}" for i in inputs),
                         fix="export the text encoder with token-id inputs")
    length = inputs[0].shape[1] if isinstance(inputs[0].shape[1], int) else None
    pad_id = 0
    if tokenizer.padding is not None:
        pad_id = int(tokenizer.padding.get("pad_id", 0))
    int_type = np.int32 if "int32" in inputs[0].type else np.int64
    rows = []
    for prompt in prompts:
        ids = list(tokenizer.encode(prompt).ids)
        L = length or len(ids)
        ids = ids[:L]
        mask = [1] * len(ids) + [0] * (L - len(ids))
        ids = ids + [pad_id] * (L - len(ids))
        feed = {inputs[0].name: np.asarray([ids], dtype=int_type)}
        if len(inputs) == 2:
            feed[inputs[1].name] = np.asarray([mask], dtype=int_type)
        out = np.asarray(session.run(None, feed)[0])
        if out.ndim != 2 or out.shape[0] != 1:
            raise ModelError(where=encoder_path, expected="a text embedding of shape (1, D)",
                             found=f"shape {tuple(out.shape)}",
                             fix="export the pooled, projected text features")
        rows.append(out[0])
    emb = np.stack(rows)
    if not np.isfinite(emb).all():
        raise ModelError(where=encoder_path, expected="finite embeddings", found="NaN or inf",
                         fix="check the text encoder")
    return unit_rows(emb)


def check_text_dimension(dim: int, text: np.ndarray, where=None) -> None:
    """ModelError (naming ``where``, the image model) unless the image embeddings' dimension
    ``dim`` equals the text embeddings' D. text: (C, D) float."""
    if dim != text.shape[1]:
        raise ModelError(where=where, expected=f"image embeddings of dimension {text.shape[1]} "
                         "(the text embeddings')", found=f"dimension {dim}",
                         fix="use text embeddings of the same vision-language model")


def class_scores(embeddings: np.ndarray, text: np.ndarray, logit_scale: float,
                 where=None) -> np.ndarray:
    """``logit_scale * cos(f, t_k)`` at every cell.

    embeddings: (h, w, D) float, dense image features. text: (C, D) float32 unit rows.
    where: the image model's path, named in the error when the dimensions differ.
    Returns (h, w, C) float32 class scores.
    """
    f = np.asarray(embeddings, dtype=np.float32)
    check_text_dimension(f.shape[-1], text, where)
    h, w, d = f.shape
    flat = unit_rows(f.reshape(h * w, d))
    return (np.float32(logit_scale) * (flat @ text.T)).reshape(h, w, -1)
