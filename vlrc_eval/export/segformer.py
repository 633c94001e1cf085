"""``vlrc-eval export segformer``: a SegFormer (``SegformerForSemanticSegmentation``)
Cityscapes labeler.

The graph is transformers' forward unchanged (``modeling_segformer.py``: MiT encoder, all-MLP
decoder), ``logits`` (N, 19, H/4, W/4), with dynamic batch, height and width. Sidecar: ImageNet
mean/std (the SegFormer processor's) and mmseg's Cityscapes test pipeline, keep-ratio to
(2048, 1024) then ``slide_inference`` with 1024 x 1024 windows, stride 768
(``configs/_base_/datasets/cityscapes_1024x1024.py``, ``segformer_mit-b5_8xb1-160k_
cityscapes-1024x1024.py``); ``--tiling stretch`` feeds the native image instead. Mean/std
from the checkpoint's ``preprocessor_config.json`` (nvidia's: ImageNet's, as mmseg's). Its
``size`` (1024 x 1024, a stretch) is not used: the paper's labeller follows mmseg.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from ..cityscapes import CLASSES
from ..errors import ConfigError
from . import common

TILINGS = ("slide", "stretch")
PARITY_HW = (128, 192)


def class_names(config, classes: Sequence[str] | None, where) -> list[str]:
    """The output channels' names: ``--classes``, else the checkpoint's id2label when it
    names the 19 Cityscapes classes."""
    n = int(config.num_labels)
    if classes is not None:
        if len(classes) != n:
            raise ConfigError(where="--classes", expected=f"{n} names (the checkpoint's "
                              "num_labels)", found=f"{len(classes)}",
                              fix="list one name per output channel, in order")
        return list(classes)
    names = [str(config.id2label[i]).strip().lower() for i in range(n)]
    if sorted(names) != sorted(CLASSES):
        raise ConfigError(where=where, expected="id2label naming the 19 Cityscapes classes",
                          found=f"{', '.join(names[:3])}, ...",
                          fix="pass --classes cityscapes when the outputs are the 19 trainIds "
                              "in order")
    return names


def export(weights: str, out: Path, classes: Sequence[str] | None = None,
           tiling: str = "slide") -> dict:
    torch, transformers = common.require_torch(weights)
    if tiling not in TILINGS:
        raise ConfigError(where="--tiling", expected="slide or stretch", found=repr(tiling),
                          fix="pick one of the two")
    model = common.from_pretrained(transformers.SegformerForSemanticSegmentation,
                                   weights).eval()
    names = class_names(model.config, classes, "--weights " + str(weights))
    proc = common.image_processor(weights)

    class Logits(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.model = model

        def forward(self, pixel_values):
            return self.model(pixel_values=pixel_values).logits

    out = Path(out)
    module = Logits().eval()
    common.export_onnx(module, (torch.zeros(1, 3, *PARITY_HW),), out, ["image"], ["logits"],
                       {"image": {0: "batch", 2: "height", 3: "width"},
                        "logits": {0: "batch", 2: "h", 3: "w"}},
                       common.metadata(weights, "segformer"))
    sidecar = {"output": "logits", "classes": names, "mean": proc["mean"],
               "std": proc["std"], "input_size": None}
    if tiling == "slide":
        sidecar.update({"resize": "keep-ratio", "scale": [2048, 1024],
                        "slide": {"crop": [1024, 1024], "stride": [768, 768]}})
    sidecar["note"] = common.note(weights, "segformer", "SegFormer labeler, transformers' "
                                  "forward unchanged; mmseg's Cityscapes test pipeline."
                                  if tiling == "slide" else "SegFormer labeler, transformers' "
                                  "forward unchanged; native image.")
    side = common.write_sidecar(out, sidecar)
    parity = _parity(model, out)
    return common.summary(out, [out, side], parity, {"tiling": tiling})


def _parity(model, out: Path) -> dict:
    """transformers' forward against the ONNX file run by the toolkit's loader, on a random
    image at the native size (the network alone, no resize or windows)."""
    import torch

    from ..models.onnx_model import DenseModel
    from ..models.sidecar import read_sidecar, Sidecar

    side = read_sidecar(out, "labeler")
    DenseModel.open(out, role="labeler")  # the toolkit opens the file with its sidecar
    plain = Sidecar(**{**side.__dict__, "resize": "stretch", "scale": None, "slide": None})
    dense = DenseModel.open(out, role="labeler", sidecar=plain)
    rgb = common.random_image(PARITY_HW)
    x = dense.preprocess(rgb)
    got = dense.run(rgb)
    with torch.no_grad():
        want = model(pixel_values=torch.from_numpy(x)).logits[0].numpy()
    return common.check_parity(want, got, out)
