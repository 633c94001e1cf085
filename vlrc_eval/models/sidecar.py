"""The model sidecar ``NAME.json`` of docs/design.md section 4.

``{"output": "logits" | "embeddings", "classes": [...], "mean": [r, g, b], "std": [r, g, b],
"input_size": [H, W] | null, "logit_scale": 100.0}`` and the inference mode for wide images
(docs/design.md section 4): ``"resize": "stretch" | "keep-ratio"``, ``"scale": [long, short]``
(keep-ratio only), ``"slide": {"crop": [h, w], "stride": [sh, sw]}``; every key is optional,
unknown keys are rejected (a typo must not silently change the preprocessing).

Inference modes (all optional; docs/models.md):
- ``"resize": "stretch"`` (default): the whole image to ``input_size`` (null: the native size).
- ``"resize": "keep-ratio"`` with ``"scale": [long, short]``: the image is scaled by
  ``min(long / max(H, W), short / min(H, W))`` (mmseg's ``keep_ratio``); the model's input size
  is dynamic (``input_size`` null), or, with ``slide``, the crop.
- ``"slide"``: mmseg's ``slide_inference`` over the (resized) image; the network sees the
  windows, so ``input_size`` is null or equal to ``crop``.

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

SIDECAR_KEYS = ("output", "classes", "mean", "std", "input_size", "logit_scale", "resize",
               "scale", "slide", "note")
RESIZES = ("stretch", "keep-ratio")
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
    resize: "stretch" or "keep-ratio"; scale: (long, short) of keep-ratio, else None.
    slide: ((h, w) crop, (sh, sw) stride) in pixels of the resized image, or None.
    """

    output: str = "logits"
    classes: tuple[str, ...] = CLASSES
    mean: tuple[float, float, float] = CLIP_MEAN
    std: tuple[float, float, float] = CLIP_STD
    input_size: tuple[int, int] | None = None
    logit_scale: float = 100.0
    resize: str = "stretch"
    scale: tuple[int, int] | None = None
    slide: tuple[tuple[int, int], tuple[int, int]] | None = None

    def to_dict(self) -> dict:
        """The sidecar as JSON (the inference-mode keys only where they are not the default)."""
        out = asdict(self)
        out["classes"] = list(self.classes)
        out["mean"], out["std"] = list(self.mean), list(self.std)
        out["input_size"] = None if self.input_size is None else list(self.input_size)
        out.update(self.mode())
        for key in ("resize", "scale", "slide"):
            if key not in self.mode():
                del out[key]
        return out

    def mode(self) -> dict:
        """The inference-mode keys that differ from the default stretch (JSON form)."""
        out = {}
        if self.resize != "stretch":
            out["resize"] = self.resize
            out["scale"] = list(self.scale)
        if self.slide is not None:
            out["slide"] = {"crop": list(self.slide[0]), "stride": list(self.slide[1])}
        return out

    def preprocessing(self) -> dict:
        """The settings that change the network's input or how its outputs are put together
        (part of the cache key; a non-default inference mode adds its keys)."""
        out = {"mean": list(self.mean), "std": list(self.std),
               "input_size": None if self.input_size is None else list(self.input_size),
               "resize": "cv2.INTER_LINEAR" if self.input_size is not None else None,
               "layout": "NCHW float32 RGB"}
        mode = self.mode()
        if mode:
            out["mode"] = {**mode, "resize_interpolation": "cv2.INTER_LINEAR",
                           "window_outputs": "bilinear half-pixel to the window, mean over "
                                             "windows (mmseg slide_inference)"}
        return out

    def resized_hw(self, image_hw: tuple[int, int]) -> tuple[int, int]:
        """(H', W') the image of size ``image_hw`` is resized to before the network (or the
        windows). stretch: ``input_size`` (with slide, or null: the native size); keep-ratio:
        ``int(H * f + 0.5), int(W * f + 0.5)`` with mmseg's factor."""
        H, W = int(image_hw[0]), int(image_hw[1])
        if self.resize == "keep-ratio":
            long, short = self.scale
            f = min(long / max(H, W), short / min(H, W))
            return int(H * f + 0.5), int(W * f + 0.5)
        if self.input_size is not None and self.slide is None:
            return tuple(self.input_size)
        return H, W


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
    kw.update(_parse_mode(data, where, kw.get("input_size", base.input_size)))
    return Sidecar(**{**asdict(base), **kw}) if kw else base


def _pair(value, key: str, where) -> tuple[int, int]:
    if not (isinstance(value, list) and len(value) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in value)):
        raise ModelError(where=where, expected=f'"{key}" as two positive integers',
                         found=repr(value)[:60], fix="see docs/models.md, inference modes")
    return int(value[0]), int(value[1])


def _parse_mode(data: dict, where, input_size) -> dict:
    """The inference-mode keys (resize, scale, slide), checked together."""
    kw = {}
    resize = data.get("resize", "stretch")
    if resize not in RESIZES:
        raise ModelError(where=where, expected='"resize" "stretch" or "keep-ratio"',
                         found=repr(resize), fix="pick one of the two")
    kw["resize"] = resize
    if resize == "keep-ratio":
        if "scale" not in data:
            raise ModelError(where=where, expected='"scale": [long, short] with "resize": '
                             '"keep-ratio"', found="no scale",
                             fix='add e.g. "scale": [2048, 1024] (mmseg Cityscapes)')
        kw["scale"] = _pair(data["scale"], "scale [long, short]", where)
    elif "scale" in data:
        raise ModelError(where=where, expected='"scale" only with "resize": "keep-ratio"',
                         found=f'"resize": {resize!r}', fix='remove "scale" or set "resize": '
                         '"keep-ratio"')
    slide = data.get("slide")
    if slide is not None:
        if not isinstance(slide, dict) or set(slide) != {"crop", "stride"}:
            raise ModelError(where=where, expected='"slide" as {"crop": [h, w], "stride": '
                             '[sh, sw]}', found=repr(slide)[:60], fix="give both keys")
        crop = _pair(slide["crop"], "slide crop [h, w]", where)
        stride = _pair(slide["stride"], "slide stride [sh, sw]", where)
        if input_size is not None and tuple(input_size) != crop:
            raise ModelError(where=where, expected='"input_size" null or equal to the slide '
                             f'crop {list(crop)} (the network sees the windows)',
                             found=f"input_size {list(input_size)}",
                             fix=f'set "input_size": null or {list(crop)}')
        kw["slide"] = (crop, stride)
    elif resize == "keep-ratio" and input_size is not None:
        raise ModelError(where=where, expected='"input_size" null with "resize": "keep-ratio" '
                         '(the resized size varies with the image)',
                         found=f"input_size {list(input_size)}",
                         fix='set "input_size": null, or add "slide" with the crop')
    return kw
