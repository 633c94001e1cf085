"""``vlrc-eval export maskclip``: dense CLIP features of a transformers ``CLIPModel``, the
MaskCLIP way (Zhou, Loy, Dai, "Extract Free Dense Labels from CLIP", ECCV 2022).

The vision tower runs unchanged up to its last block; the last block keeps only its value
path: ``out_proj(v_proj(layer_norm1(x)))`` (no query-key attention, no residual, no MLP), then
``post_layernorm`` and ``visual_projection`` on every token. The positional embeddings are
resized bicubically in the graph (transformers' ``interpolate_pos_encoding``), so the input
size is dynamic; the activation is the checkpoint's own (``hidden_act``: QuickGELU for OpenAI
weights), since the graph is made of the checkpoint's modules. Output (N, D, H/p, W/p).

Also written: ``NAME_text.npz`` (``prompts``, ``embeddings`` (C, D)): the text tower +
projection of each prompt (one name per channel of ``flat_names(classes)``).
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ..cityscapes import CLASSES, DEFAULT_PROMPT
from . import common

PARITY_HW = (64, 96)  # non-square: the positional embeddings are resized


def _module(model):
    import torch
    from torch import nn

    class MaskCLIPDense(nn.Module):
        def __init__(self):
            super().__init__()
            vision = model.vision_model
            self.embeddings = vision.embeddings
            self.pre_layrnorm = vision.pre_layrnorm
            self.layers = vision.encoder.layers
            self.post_layernorm = vision.post_layernorm
            self.proj = model.visual_projection
            self.patch = model.config.vision_config.patch_size

        def forward(self, pixel_values):
            n, _, height, width = pixel_values.shape
            hidden = self.embeddings(pixel_values, interpolate_pos_encoding=True)
            hidden = self.pre_layrnorm(hidden)
            for layer in self.layers[:-1]:
                hidden = layer(hidden, None)
            return dense_head(self.layers[-1], self.post_layernorm, self.proj, hidden,
                              height // self.patch, width // self.patch)

    return MaskCLIPDense()


def dense_head(last, post_layernorm, proj, hidden, h: int, w: int):
    """hidden: (N, 1 + h w, width), the last block's input -> (N, D, h, w) features."""
    attn = last.self_attn
    v = attn.out_proj(attn.v_proj(last.layer_norm1(hidden)))
    f = proj(post_layernorm(v))[:, 1:, :]
    return f.transpose(1, 2).reshape(f.shape[0], f.shape[2], h, w)


def text_embeddings(model, tokenizer, prompts: Sequence[str]) -> np.ndarray:
    """(P, D) float32 ``get_text_features`` of each prompt (one at a time, no padding)."""
    import torch

    rows = []
    with torch.no_grad():
        for prompt in prompts:
            ids = torch.tensor([common.token_ids(tokenizer, prompt)])
            rows.append(model.get_text_features(input_ids=ids).pooler_output[0].numpy())
    return np.stack(rows).astype(np.float32)


def export(weights: str, out: Path, classes: Sequence[str] = CLASSES,
           prompt: str = DEFAULT_PROMPT, short_side: int = 448) -> dict:
    from ..io.atomic import atomic_path
    from ..models.scoring import flat_names
    from ..models.text import class_prompts

    torch, transformers = common.require_torch(weights)
    model = common.from_pretrained(transformers.CLIPModel, weights,
                                   attn_implementation="eager").eval()
    tokenizer = common.load_tokenizer(weights)
    proc = common.image_processor(weights)
    out = Path(out)
    module = _module(model).eval()
    common.export_onnx(module, (torch.zeros(1, 3, *PARITY_HW),), out, ["image"],
                       ["embeddings"], {"image": {0: "batch", 2: "height", 3: "width"},
                                        "embeddings": {0: "batch", 2: "h", 3: "w"}},
                       common.metadata(weights, "maskclip"))
    act = model.config.vision_config.hidden_act
    logit_scale = float(model.logit_scale.exp().item())
    sidecar = {"output": "embeddings", "classes": list(flat_names(classes)),
               "mean": proc["mean"], "std": proc["std"], "input_size": None,
               "logit_scale": logit_scale, "resize": "keep-ratio",
               "scale": [100000, int(short_side)],
               "note": common.note(weights, "maskclip", f"MaskCLIP dense features (value "
                                   f"path of the last block, ln_post, proj), activation "
                                   f"{act}.")}
    side = common.write_sidecar(out, sidecar)
    names = flat_names(classes)
    prompts = class_prompts(names, prompt)
    emb = text_embeddings(model, tokenizer, prompts)
    text_path = out.with_name(out.stem + "_text.npz")
    with atomic_path(text_path) as tmp:
        np.savez(tmp, prompts=np.array(prompts), embeddings=emb)
    parity = _parity(model, out)
    from ..models.text import load_text_embeddings

    load_text_embeddings(text_path, len(names))  # the toolkit reads what it wrote
    return common.summary(out, [out, side, text_path], parity,
                          {"prompts": prompts, "hidden_act": act, "logit_scale": logit_scale})


def _parity(model, out: Path) -> dict:
    """The stock vision tower's hidden states + the last block's modules (eager) against the
    ONNX file run by the toolkit's loader, at a non-square native size."""
    import torch

    from ..models.onnx_model import DenseModel
    from ..models.sidecar import Sidecar, read_sidecar

    side = read_sidecar(out)
    DenseModel.open(out)
    plain = Sidecar(**{**side.__dict__, "resize": "stretch", "scale": None, "slide": None})
    dense = DenseModel.open(out, sidecar=plain)
    rgb = common.random_image(PARITY_HW)
    x = torch.from_numpy(dense.preprocess(rgb))
    got = dense.run(rgb)
    p = model.config.vision_config.patch_size
    with torch.no_grad():
        states = model.vision_model(pixel_values=x, interpolate_pos_encoding=True,
                                    output_hidden_states=True).hidden_states
        vision = model.vision_model
        want = dense_head(vision.encoder.layers[-1], vision.post_layernorm,
                          model.visual_projection, states[-2], PARITY_HW[0] // p,
                          PARITY_HW[1] // p)[0].numpy()
    return common.check_parity(want, got, out)
