"""Per-frame class scores and pseudo labels from a model, through the output cache.

``ClassScorer``: a dense model (logits or embeddings) + text embeddings -> (h, w, C) float32
class logits at the model's output grid, classes in the evaluated order. A class may have
several names (synonyms, ``"person,pedestrian"``): its logit is the maximum over its names'
logits, as SCLIP does.
``Labeler``: a SegFormer-style logits model -> (H, W) uint8 trainIds at the image's size
(logits upsampled bilinearly to the image, half-pixel centres, then argmax; docs/design.md
section 3).

Both cache the network's output (float16 dense outputs, uint8 labels) under the model's
sha256 + preprocessing + the image's content; ``model_runs`` and ``seconds_network`` count
what this process actually ran. Throughput: ``expect(paths)`` announces the images that will
be asked for, in order; a miss then runs the network over up to ``batch`` of them at once
(where the model's batch axis is dynamic) while a thread decodes and prepares the next ones.
"""
from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import ConfigError, ModelError
from ..io.images import read_rgb
from .cache import OutputCache, cache_key, image_digest
from .onnx_model import DenseModel
from .text import class_scores


def class_synonyms(classes: Sequence[str]) -> list[tuple[str, ...]]:
    """The names of each class: an entry ``"person,pedestrian"`` -> ("person", "pedestrian").
    ConfigError on an empty name or a name given to two classes."""
    groups, seen = [], {}
    for k, entry in enumerate(classes):
        names = tuple(n.strip() for n in str(entry).split(","))
        if not all(names):
            raise ConfigError(where="--classes", expected="comma-separated class names",
                              found=f"an empty name in {entry!r}",
                              fix="write e.g. 'person,pedestrian' (no empty names)")
        for name in names:
            if name in seen and seen[name] != k:
                raise ConfigError(where="--classes", expected="each name in one class",
                                  found=f"{name!r} in classes {seen[name]} and {k}",
                                  fix="give every name to one class only")
            seen[name] = k
        groups.append(tuple(dict.fromkeys(names)))
    return groups


def flat_names(classes: Sequence[str]) -> list[str]:
    """Every name of every class, class by class (the prompts' order)."""
    return [n for names in class_synonyms(classes) for n in names]


def class_order(model_classes: Sequence[str], classes: Sequence[str], where) -> np.ndarray:
    """(C,) intp: output channel of each evaluated class (matched by name)."""
    index = {name: i for i, name in enumerate(model_classes)}
    missing = [c for c in classes if c not in index]
    if missing:
        raise ModelError(where=where, expected="the evaluated classes among the sidecar's "
                         "classes", found=f"missing {', '.join(missing[:4])}",
                         fix="list the model's classes (Cityscapes names) in the sidecar")
    return np.array([index[c] for c in classes], dtype=np.intp)


def max_over_synonyms(scores: np.ndarray, groups: Sequence[tuple[str, ...]]) -> np.ndarray:
    """scores: (h, w, N) float, one channel per name (class by class). Returns (h, w, C)
    float32, the maximum over each class's names."""
    out, start = [], 0
    for names in groups:
        out.append(scores[:, :, start:start + len(names)].max(axis=2))
        start += len(names)
    return np.stack(out, axis=2).astype(np.float32, copy=False)


class _Cached:
    """The network through the cache, with look-ahead batches and background decoding."""

    tag = ""
    dtype = np.float16

    def __init__(self, model: DenseModel, cache: OutputCache | None, batch: int = 1):
        if batch < 1:
            raise ConfigError(where="--batch", expected="a batch of at least 1 image",
                              found=str(batch), fix="pass --batch 1 (one image at a time)")
        self.model = model
        self.cache = cache
        self.batch = int(batch)
        self.model_runs = 0
        self.seconds_network = 0.0
        self._upcoming: list[Path] = []
        self._position: dict[Path, int] = {}
        self._ready: dict[Path, np.ndarray] = {}
        self._pending: dict[Path, object] = {}  # path -> Future of prepared network input
        self._pool: ThreadPoolExecutor | None = None
        self._digests: dict[Path, str] = {}

    def expect(self, paths: Sequence[str | Path]) -> None:
        """Announce the images that will be asked for next, in order (look-ahead)."""
        self._upcoming = [Path(p) for p in paths]
        self._position = {p: i for i, p in enumerate(self._upcoming)}

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        self._pending.clear()

    def __del__(self):  # the prefetch thread must not outlive the scorer
        try:
            self.close()
        except Exception:  # interpreter shutdown
            pass

    def _digest(self, path: Path) -> str:
        st = path.stat()
        memo = (path, st.st_size, st.st_mtime_ns)
        if memo not in self._digests:
            self._digests[memo] = image_digest(path)
        return self._digests[memo]

    def _key(self, path: Path) -> str:
        key = cache_key({**self.model.cache_key_parts(), "product": self.tag},
                        self._digest(path))
        return key if self.cache is None else self.cache.entry_key(key, self.dtype)

    def _missing(self, path: Path) -> bool:
        return path not in self._ready and (
            self.cache is None or not self.cache.path(self._key(path)).is_file())

    def _prepare(self, path: Path):
        rgb = read_rgb(path)
        return rgb.shape[:2], self.model.prepare(rgb)

    def _prefetch(self, paths: Sequence[Path]) -> None:
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="vlrc-prepare")
        for p in paths:
            if p not in self._pending:
                self._pending[p] = self._pool.submit(self._prepare, p)

    def _next_missing(self, after: Path, count: int) -> list[Path]:
        if count <= 0 or after not in self._position:
            return []
        out = []
        for p in self._upcoming[self._position[after] + 1:]:
            if len(out) >= count:
                break
            if p not in out and p != after and self._missing(p):
                out.append(p)
        return out

    def _postprocess(self, out: np.ndarray, image_hw) -> np.ndarray:
        raise NotImplementedError

    def _compute(self, path: Path, rgb: np.ndarray | None = None) -> np.ndarray:
        """The value of ``path``, computed with up to ``batch - 1`` upcoming misses; the
        others are stored (cache and memory) for when they are asked for."""
        lookahead = self.batch > 1 or bool(self._upcoming)
        group = [path] + (self._next_missing(path, self.batch - 1) if lookahead else [])
        prepared = []
        for p in group:
            if p in self._pending:
                prepared.append(self._pending.pop(p).result())
            else:
                image = read_rgb(p) if (rgb is None or p != path) else rgb
                prepared.append((image.shape[:2], self.model.prepare(image)))
        if lookahead and path in self._position:  # decode the next batch while this one runs
            after = group[-1]
            nxt = [p for p in self._next_missing(after, self.batch) if p not in group]
            self._prefetch(nxt)
        t0 = time.perf_counter()
        outs = self.model.run_prepared([x for _, x in prepared])
        self.seconds_network += time.perf_counter() - t0
        self.model_runs += len(group)
        values = []
        for p, (hw, _), out in zip(group, prepared, outs):
            value = self._store(p, self._postprocess(out, hw))
            values.append(value)
            if p != path:
                self._ready[p] = value
        while len(self._ready) > 4 * self.batch:
            self._ready.pop(next(iter(self._ready)))
        return values[0]

    def _store(self, path: Path, value: np.ndarray) -> np.ndarray:
        value = np.asarray(value)
        if self.cache is None:
            return value.astype(self.dtype)
        with np.errstate(over="ignore"):  # the cache's --cache-dtype for float outputs
            stored = value.astype(self.cache.entry_dtype(self.dtype))
        if stored.dtype.kind == "f" and not np.isfinite(stored).all() \
                and np.isfinite(value).all():
            stored = value.astype(np.float32)  # float16 would overflow
        self.cache.put(self._key(path), stored)
        return stored

    def _value(self, path: str | Path, rgb: np.ndarray | None = None) -> np.ndarray:
        path = Path(path)
        if path in self._ready:
            if self.cache is not None:
                self.cache.misses += 1  # it was missing when it was looked at
            return self._ready.pop(path)
        if self.cache is not None:
            value = self.cache.get(self._key(path))
            if value is not None:
                return value
        return self._compute(path, rgb)


class ClassScorer(_Cached):
    """Class logits of the evaluated ``classes`` for one image at a time.

    classes: class entries, each one name or several comma-separated synonyms.
    text: (N, D) float32 unit text embeddings of every name (``flat_names(classes)`` order),
    embedding models only; ignored for logits models.
    """

    tag = "dense-hwc"
    dtype = np.float16

    def __init__(self, model: DenseModel, classes: Sequence[str],
                 cache: OutputCache | None = None, text: np.ndarray | None = None,
                 batch: int = 1):
        super().__init__(model, cache, batch)
        self.classes = list(classes)
        self.groups = class_synonyms(self.classes)
        self.names = [n for g in self.groups for n in g]
        self.synonyms = any(len(g) > 1 for g in self.groups)
        if model.output == "logits":
            self.order = class_order(model.sidecar.classes, self.names, model.path)
            self.text = None
        else:
            if text is None:
                raise ModelError(where=model.path, expected="text embeddings for an "
                                 "embeddings model", found="none",
                                 fix="pass --text-embeddings E.npz or --text-encoder and "
                                 "--tokenizer")
            self.text = np.asarray(text, dtype=np.float32)
            self.order = None

    def _postprocess(self, out: np.ndarray, image_hw) -> np.ndarray:
        return np.ascontiguousarray(out.transpose(1, 2, 0))

    def raw(self, image_path: str | Path, rgb: np.ndarray | None = None) -> np.ndarray:
        """(h, w, C_out) model output (float16 from the cache), cell-major."""
        return self._value(image_path, rgb)

    def scores(self, image_path: str | Path) -> np.ndarray:
        """(h, w, C) float32 class logits, classes in the evaluated order."""
        raw = self.raw(image_path)
        if self.order is not None:
            if np.array_equal(self.order, np.arange(raw.shape[2])):
                per_name = raw.astype(np.float32)
            else:
                per_name = np.ascontiguousarray(raw[:, :, self.order], dtype=np.float32)
        else:
            per_name = class_scores(raw, self.text, self.model.sidecar.logit_scale,
                                    self.model.path)
        return max_over_synonyms(per_name, self.groups) if self.synonyms else per_name


class Labeler(_Cached):
    """Pseudo labels (trainIds) of a SegFormer-style logits model."""

    tag = "labels-argmax-bilinear"
    dtype = np.uint8

    def __init__(self, model: DenseModel, classes: Sequence[str],
                 cache: OutputCache | None = None, batch: int = 1):
        super().__init__(model, cache, batch)
        if model.output != "logits":
            raise ModelError(where=model.path, expected='a labeler with "output": "logits"',
                             found=repr(model.output), fix="use a segmentation model")
        self.order = class_order(model.sidecar.classes, list(classes), model.path)

    def _postprocess(self, out: np.ndarray, image_hw) -> np.ndarray:
        from .tiling import resize_hwc

        hwc = np.asarray(out, np.float32).transpose(1, 2, 0)  # cell-major, no copy after stitch
        if not np.array_equal(self.order, np.arange(hwc.shape[2])):
            hwc = hwc[:, :, self.order]  # trainId order
        return np.argmax(resize_hwc(hwc, image_hw), axis=2).astype(np.uint8)

    def labels(self, image_path: str | Path) -> np.ndarray:
        """(H, W) uint8 trainIds at the image's size."""
        return self._value(image_path)

