"""``vlrc-eval export clipseg``: CLIPSeg (``CLIPSegForImageSegmentation``) as a 19-class
logits model.

transformers' forward (``modeling_clipseg.py``) needs one copy of the image per prompt: the
vision tower runs once per prompt. This graph runs it once per image, only up to the deepest
layer the decoder reads (``config.extract_layers``, rd64: 3, 6, 9, so layers 0..9), and the
decoder for every prompt as one batch; the FiLM conditionings ``film_mul(t_k)``,
``film_add(t_k)`` of the prompts' text embeddings ``t_k`` (the CLIP text tower + projection)
are computed here, once, and stored in the graph as constants. Same arithmetic as the stock
forward, in the same order: the parity check compares it with the stock forward.

Input (N, 3, S, S) float32 with the checkpoint's image processor settings
(``preprocessor_config.json``: rd64 resizes to S = 352 and normalises with ImageNet's mean/std;
its vision config says 224, and the 14 x 14 positional embeddings are resized bicubically to
22 x 22 in the graph, as the stock forward does); output (N, P, S, S) float32 logits, one
channel per prompt. Sidecar: stretch to S x S (the processor's resize), or ``--tiling slide``:
keep-ratio to a short side of S, S x S windows, stride round(2 S / 3).
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ..cityscapes import CLASSES, DEFAULT_PROMPT
from ..errors import ConfigError
from . import common

TILINGS = ("stretch", "slide")


def _module(model, film_mul, film_add):
    import torch
    from torch import nn

    class CLIPSegDense(nn.Module):
        def __init__(self):
            super().__init__()
            vision = model.clip.vision_model
            self.extract = [int(i) for i in model.extract_layers]
            self.embeddings = vision.embeddings
            self.pre_layrnorm = vision.pre_layrnorm
            self.layers = nn.ModuleList(vision.encoder.layers[:max(self.extract) + 1])
            decoder = model.decoder
            self.conditional_layer = decoder.conditional_layer
            self.reduces = decoder.reduces
            self.decoder_layers = decoder.layers
            self.transposed_convolution = decoder.transposed_convolution
            self.patch = model.config.vision_config.patch_size
            self.register_buffer("film_mul", film_mul)  # (P, R)
            self.register_buffer("film_add", film_add)

        def forward(self, pixel_values):
            n, _, height, width = pixel_values.shape
            hidden = self.embeddings(pixel_values, interpolate_pos_encoding=True)
            hidden = self.pre_layrnorm(hidden)
            activations = []
            for i, layer in enumerate(self.layers):
                hidden = layer(hidden, None)
                if i in self.extract:
                    activations.append(hidden)
            prompts = self.film_mul.shape[0]
            output = None
            for i, (act, layer, reduce) in enumerate(zip(activations[::-1],
                                                         self.decoder_layers, self.reduces)):
                r = reduce(act)  # (n, L, R), once per image
                tokens, dim = r.shape[1], r.shape[2]
                r = r.unsqueeze(1).expand(n, prompts, tokens, dim).reshape(-1, tokens, dim)
                output = r if output is None else r + output
                if i == self.conditional_layer:
                    mul = self.film_mul.repeat(n, 1).unsqueeze(1)  # (n P, 1, R)
                    add = self.film_add.repeat(n, 1).unsqueeze(1)
                    output = mul * output + add
                output = layer(output, None)
            output = output[:, 1:, :].transpose(1, 2)
            output = output.reshape(-1, output.shape[1], height // self.patch,
                                    width // self.patch)
            logits = self.transposed_convolution(output)  # (n P, 1, H, W)
            return logits.reshape(n, prompts, logits.shape[2], logits.shape[3])

    return CLIPSegDense()


def conditionings(model, tokenizer, prompts: Sequence[str]):
    """(P, projection_dim) text embeddings of the prompts (the CLIP text tower + projection,
    one prompt at a time, no padding)."""
    import torch

    rows = []
    with torch.no_grad():
        for prompt in prompts:
            ids = torch.tensor([common.token_ids(tokenizer, prompt)])
            rows.append(model.clip.get_text_features(input_ids=ids).pooler_output[0])
    return torch.stack(rows)


def export(weights: str, out: Path, classes: Sequence[str] = CLASSES,
           prompt: str = DEFAULT_PROMPT, tiling: str = "stretch") -> dict:
    """Write ``out`` (.onnx) and its sidecar; returns the summary (files, parity)."""
    from ..models.scoring import flat_names
    from ..models.text import class_prompts

    torch, transformers = common.require_torch(weights)
    if tiling not in TILINGS:
        raise ConfigError(where="--tiling", expected="stretch or slide", found=repr(tiling),
                          fix="pick one of the two")
    model = common.from_pretrained(transformers.CLIPSegForImageSegmentation, weights,
                                   attn_implementation="eager").eval()
    tokenizer = common.load_tokenizer(weights)
    names = flat_names(classes)
    prompts = class_prompts(names, prompt)
    proc = common.image_processor(weights)
    size = int(model.config.vision_config.image_size)
    if proc["size"] is not None:
        if proc["size"][0] != proc["size"][1]:
            raise ConfigError(where=proc["file"], expected="a square processor size (CLIPSeg's "
                              "decoder is trained on square images)",
                              found=f"{proc['size']}", fix="use the checkpoint's own file")
        size = proc["size"][0]
    patch = int(model.config.vision_config.patch_size)
    if size % patch:
        raise ConfigError(where=proc["file"], expected=f"a size that is a multiple of the "
                          f"patch size {patch}", found=str(size), fix="use the checkpoint's own "
                          "file")
    with torch.no_grad():
        cond = conditionings(model, tokenizer, prompts)
        film_mul = model.decoder.film_mul(cond)
        film_add = model.decoder.film_add(cond)
    module = _module(model, film_mul, film_add).eval()
    out = Path(out)
    dummy = torch.zeros(1, 3, size, size)
    common.export_onnx(module, (dummy,), out, ["image"], ["logits"],
                       {"image": {0: "batch"}, "logits": {0: "batch"}},
                       common.metadata(weights, "clipseg"))
    sidecar = {"output": "logits", "classes": names, "mean": proc["mean"],
               "std": proc["std"], "input_size": [size, size]}
    if tiling == "slide":
        stride = int(round(2 * size / 3))
        sidecar.update({"resize": "keep-ratio", "scale": [100000, size],
                        "slide": {"crop": [size, size], "stride": [stride, stride]}})
    sidecar["note"] = common.note(weights, "clipseg", f"CLIPSeg, one logit channel per prompt "
                                  f"('{prompt}' over the classes); vision tower layers "
                                  f"0..{max(model.extract_layers)}, FiLM conditionings as "
                                  "constants.")
    side = common.write_sidecar(out, sidecar)
    parity = _parity(model, module, tokenizer, prompts, out, size)
    return common.summary(out, [out, side], parity, {"prompts": prompts, "tiling": tiling})


def _parity(model, module, tokenizer, prompts, out: Path, size: int) -> dict:
    """The stock transformers forward (one image copy per prompt) against the ONNX file,
    opened and run by the toolkit's own loader (DenseModel)."""
    import torch

    from ..models.onnx_model import DenseModel

    dense = DenseModel.open(out)
    rgb = common.random_image((size, size))
    x = dense.preprocess(rgb)  # (1, 3, S, S), the toolkit's preprocessing
    got = dense.run(rgb)  # (P, S, S)
    batch = tokenizer(list(prompts), padding=True, return_tensors="pt")
    with torch.no_grad():
        stock = model(input_ids=batch["input_ids"], attention_mask=batch["attention_mask"],
                      pixel_values=torch.from_numpy(x).repeat(len(prompts), 1, 1, 1)).logits
    want = stock.reshape(len(prompts), size, size).numpy()
    return common.check_parity(want, got, out)
