"""Per-frame class scores and pseudo labels from a model, through the output cache.

``ClassScorer``: a dense model (logits or embeddings) + text embeddings -> (h, w, C) float32
class logits at the model's output grid, classes in the evaluated order.
``Labeler``: a SegFormer-style logits model -> (H, W) uint8 trainIds at the image's size
(logits upsampled bilinearly to the image, half-pixel centres, then argmax; docs/design.md section
3).

Both cache the network's output (float16 dense outputs, uint8 labels) under the model's
sha256 + preprocessing + the image's content; ``model_runs`` and ``seconds_network`` count
what this process actually ran.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import ModelError
from ..io.images import read_rgb
from .cache import OutputCache, cache_key, image_digest
from .onnx_model import DenseModel
from .text import class_scores


def class_order(model_classes: Sequence[str], classes: Sequence[str], where) -> np.ndarray:
    """(C,) intp: output channel of each evaluated class (matched by name)."""
    index = {name: i for i, name in enumerate(model_classes)}
    missing = [c for c in classes if c not in index]
    if missing:
        raise ModelError(where=where, expected="the evaluated classes among the sidecar's "
                         "classes", found=f"missing {', '.join(missing[:4])}",
                         fix="list the model's classes (Cityscapes names) in the sidecar")
    return np.array([index[c] for c in classes], dtype=np.intp)


class _Cached:
    def __init__(self, model: DenseModel, cache: OutputCache | None):
        self.model = model
        self.cache = cache
        self.model_runs = 0
        self.seconds_network = 0.0

    def _run(self, rgb: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        out = self.model.run(rgb)
        self.seconds_network += time.perf_counter() - t0
        self.model_runs += 1
        return out

    def _cached(self, image_path: Path, tag: str, compute, dtype) -> np.ndarray:
        if self.cache is None:
            return np.asarray(compute()).astype(dtype)
        key = cache_key({**self.model.cache_key_parts(), "product": tag},
                        image_digest(image_path))
        value, _ = self.cache.get_or_compute(key, compute, dtype=dtype)
        return value


class ClassScorer(_Cached):
    """Class logits of the evaluated ``classes`` for one image at a time.

    text: (C, D) float32 unit text embeddings (embedding models), ignored for logits models.
    """

    def __init__(self, model: DenseModel, classes: Sequence[str],
                 cache: OutputCache | None = None, text: np.ndarray | None = None):
        super().__init__(model, cache)
        self.classes = list(classes)
        if model.output == "logits":
            self.order = class_order(model.sidecar.classes, self.classes, model.path)
            self.text = None
        else:
            if text is None:
                raise ModelError(where=model.path, expected="text embeddings for an "
                                 "embeddings model", found="none",
                                 fix="pass --text-embeddings E.npz or --text-encoder and "
                                 "--tokenizer")
            self.text = np.asarray(text, dtype=np.float32)
            self.order = None

    def raw(self, image_path: str | Path, rgb: np.ndarray | None = None) -> np.ndarray:
        """(h, w, C_out) model output (float16 from the cache), cell-major."""
        image_path = Path(image_path)

        def compute():
            image = read_rgb(image_path) if rgb is None else rgb
            return np.ascontiguousarray(self._run(image).transpose(1, 2, 0))

        return self._cached(image_path, "dense-hwc", compute, np.float16)

    def scores(self, image_path: str | Path) -> np.ndarray:
        """(h, w, C) float32 class logits, classes in the evaluated order."""
        raw = self.raw(image_path)
        if self.order is not None:
            if np.array_equal(self.order, np.arange(raw.shape[2])):
                return raw.astype(np.float32)
            return np.ascontiguousarray(raw[:, :, self.order], dtype=np.float32)
        return class_scores(raw, self.text, self.model.sidecar.logit_scale, self.model.path)


class Labeler(_Cached):
    """Pseudo labels (trainIds) of a SegFormer-style logits model."""

    def __init__(self, model: DenseModel, classes: Sequence[str],
                 cache: OutputCache | None = None):
        super().__init__(model, cache)
        if model.output != "logits":
            raise ModelError(where=model.path, expected='a labeler with "output": "logits"',
                             found=repr(model.output), fix="use a segmentation model")
        self.order = class_order(model.sidecar.classes, list(classes), model.path)

    def labels(self, image_path: str | Path) -> np.ndarray:
        """(H, W) uint8 trainIds at the image's size."""
        import cv2

        image_path = Path(image_path)

        def compute():
            rgb = read_rgb(image_path)
            logits = self._run(rgb)[self.order]  # (C, h, w) in trainId order
            H, W = rgb.shape[:2]
            up = np.stack([cv2.resize(c, (W, H), interpolation=cv2.INTER_LINEAR)
                           for c in logits], axis=0)
            return np.argmax(up, axis=0).astype(np.uint8)

        return self._cached(image_path, "labels-argmax-bilinear", compute, np.uint8)
