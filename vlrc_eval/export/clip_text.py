"""``vlrc-eval export clip-text``: the text tower + projection of a transformers ``CLIPModel``
(``get_text_features``), for ``query`` and ``kitti-seg --text-encoder``.

Input ``input_ids`` (1, L) int64, L dynamic (the prompt's own tokens, bos ... eos, no
padding); output (1, D) float32. Written beside it: ``NAME_tokenizer.json``, the checkpoint's
fast tokenizer (its own name, so two encoders in one folder never share a tokenizer).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from . import common

PARITY_PROMPTS = ("a photo of a car.", "a photo of a traffic light.")


def export(weights: str, out: Path) -> dict:
    from ..io.atomic import atomic_path

    torch, transformers = common.require_torch(weights)
    model = common.from_pretrained(transformers.CLIPModel, weights,
                                   attn_implementation="eager").eval()
    tokenizer = common.load_tokenizer(weights)

    class Text(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.model = model

        def forward(self, input_ids):
            return self.model.get_text_features(input_ids=input_ids).pooler_output

    out = Path(out)
    ids = torch.tensor([common.token_ids(tokenizer, PARITY_PROMPTS[0])])
    common.export_onnx(Text().eval(), (ids,), out, ["input_ids"], ["text_embeds"],
                       {"input_ids": {1: "length"}}, common.metadata(weights, "clip-text"))
    tok_path = out.with_name(out.stem + "_tokenizer.json")
    with atomic_path(tok_path) as tmp:
        tokenizer.backend_tokenizer.save(str(tmp))
    parity = _parity(model, tokenizer, out, tok_path)
    return common.summary(out, [out, tok_path], parity)


def _parity(model, tokenizer, out: Path, tok_path: Path) -> dict:
    """get_text_features (unit rows) against the toolkit's own encoder path
    (``models.text.encode_prompts``: tokenizer.json + onnxruntime)."""
    import torch

    from ..metrics.similarity import unit_rows
    from ..models.text import encode_prompts

    got = encode_prompts(out, tok_path, list(PARITY_PROMPTS))
    with torch.no_grad():
        want = np.stack([model.get_text_features(
            input_ids=torch.tensor([common.token_ids(tokenizer, p)])).pooler_output[0].numpy()
            for p in PARITY_PROMPTS])
    return common.check_parity(unit_rows(want), got, out)
