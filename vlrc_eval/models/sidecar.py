"""The model sidecar ``NAME.json`` of docs/design.md section 4.

``{"output": "logits" | "embeddings", "classes": [...], "mean": [r, g, b], "std": [r, g, b],
"input_size": [H, W] | null, "logit_scale": 100.0}``; every key is optional, unknown keys are
rejected (a typo must not silently change the preprocessing).

Defaults where the sidecar is absent or silent: ``output`` "logits", ``classes`` the 19
Cityscapes classes, ``input_size`` null (native size), ``logit_scale`` 100 (CLIP's), and the
normalisation of the model's family: CLIP's mean/std for dense vision-language models, ImageNet's
for labelers (SegFormer is trained with ImageNet statistics).
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

from ..cityscapes import CLASSES
from ..errors import ModelError

SIDECAR_KEYS = ("output", "classes", "mean", "std", "input_size", "logit_scale", "note")
# "note": free text for people (what the model is, what it is not); never read by the code
OUTPUTS = ("logits", "embeddings")
CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass(frozen=True)
class Sidecar:
    """What the model expects and returns.

    mean, std: (3,) RGB, applied as ``(rgb / 255 - mean) / std``.
    input_size: (H, W) the image is resized to, or None for the native size.
    classes: class names of a logits output, in output-channel order.
    """

    output: str = "logits"
    classes: tuple[str, ...] = CLASSES
    mean: tuple[float, float, float] = CLIP_MEAN
    std: tuple[float, float, float] = CLIP_STD
    input_size: tuple[int, int] | None = None
    logit_scale: float = 100.0

    def to_dict(self) -> dict:
        out = asdict(self)
        out["classes"] = list(self.classes)
        out["mean"], out["std"] = list(self.mean), list(self.std)
        out["input_size"] = None if self.input_size is None else list(self.input_size)
        return out

    def preprocessing(self) -> dict:
        """The settings that change the network's input (part of the cache key)."""
        return {"mean": list(self.mean), "std": list(self.std),
                "input_size": None if self.input_size is None else list(self.input_size),
                "resize": "cv2.INTER_LINEAR" if self.input_size is not None else None,
                "layout": "NCHW float32 RGB"}


def sidecar_path(model_path: str | Path) -> Path:
    return Path(model_path).with_suffix(".json")


def read_sidecar(model_path: str | Path, role: str = "dense") -> Sidecar:
    """The sidecar beside ``model_path`` (``NAME.json``), or the defaults of ``role``.

    role: "dense" (CLIP normalisation by default) or "labeler" (ImageNet normalisation).
    """
    base = Sidecar() if role == "dense" else Sidecar(mean=IMAGENET_MEAN, std=IMAGENET_STD)
    path = sidecar_path(model_path)
    if not path.is_file():
        return base
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise ModelError(where=path, expected="a JSON sidecar", found="invalid JSON",
                         fix='write {"output": "logits", "mean": [...], "std": [...]}') from None
    return parse_sidecar(data, path, base)


def parse_sidecar(data, where: str | Path, base: Sidecar | None = None) -> Sidecar:
    """Validate a sidecar dict; ModelError names the key and the fix."""
    base = base or Sidecar()
    if not isinstance(data, dict):
        raise ModelError(where=where, expected="a JSON object", found=type(data).__name__,
                         fix="write the sidecar as in docs/design.md section 4")
    unknown = sorted(set(data) - set(SIDECAR_KEYS))
    if unknown:
        raise ModelError(where=where, expected=f"only the keys {', '.join(SIDECAR_KEYS)}",
                         found=f"unknown key(s) {', '.join(unknown)}",
                         fix="remove or correct them (docs/design.md section 4)")
    if "note" in data and not isinstance(data["note"], str):
        raise ModelError(where=where, expected='"note" as a string', found=repr(data["note"]),
                         fix="write the note as one JSON string")
    kw = {}
    if "output" in data:
        if data["output"] not in OUTPUTS:
            raise ModelError(where=where, expected='"output" "logits" or "embeddings"',
                             found=repr(data["output"]), fix="pick one of the two")
        kw["output"] = data["output"]
    if "classes" in data and data["classes"] is not None:
        classes = data["classes"]
        if not (isinstance(classes, list) and classes and all(isinstance(c, str) for c in classes)):
            raise ModelError(where=where, expected='"classes" as a list of names',
                             found=repr(classes)[:60], fix="list the output channels' classes")
        if len(set(classes)) != len(classes):
            raise ModelError(where=where, expected="distinct class names",
                             found="repeated names", fix="name each output channel once")
        kw["classes"] = tuple(classes)
    for key in ("mean", "std"):
        if key in data:
            vals = data[key]
            if not (isinstance(vals, list) and len(vals) == 3
                    and all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals)):
                raise ModelError(where=where, expected=f'"{key}" as three numbers [r, g, b]',
                                 found=repr(vals)[:60], fix="give the RGB normalisation on 0..1")
            if key == "std" and min(vals) <= 0:
                raise ModelError(where=where, expected='"std" > 0', found=repr(vals),
                                 fix="give positive standard deviations")
            kw[key] = tuple(float(v) for v in vals)
    if "input_size" in data:
        size = data["input_size"]
        if size is not None:
            if not (isinstance(size, list) and len(size) == 2
                    and all(isinstance(v, int) and not isinstance(v, bool) and v > 0
                            for v in size)):
                raise ModelError(where=where, expected='"input_size" as [H, W] or null',
                                 found=repr(size)[:60], fix="give positive integers or null")
            size = (size[0], size[1])
        kw["input_size"] = size
    if "logit_scale" in data:
        scale = data["logit_scale"]
        if not (isinstance(scale, (int, float)) and not isinstance(scale, bool)
                and math.isfinite(scale) and scale > 0):
            raise ModelError(where=where, expected='"logit_scale" > 0', found=repr(scale),
                             fix="use CLIP's 100.0")
        kw["logit_scale"] = float(scale)
    return Sidecar(**{**asdict(base), **kw}) if kw else base
