"""Dense ONNX models (docs/design.md section 4): one float32 NCHW RGB image in, one map out.

``DenseModel.open(path, device)`` reads ``NAME.onnx`` and its sidecar, starts an onnxruntime
session (CPU, or CUDA where onnxruntime-gpu is installed) and checks what can be checked
before running: one image input of rank 4 with 3 channels, a fixed input size that agrees
with the sidecar, an output of rank 4 whose channel count agrees with the sidecar's classes.
``run(rgb)`` preprocesses ``(rgb / 255 - mean) / std`` of the image resized by the sidecar's
inference mode (stretch to ``input_size``, or keep-ratio by mmseg's factor), runs the network on
it or on its slide windows (stitched as mmseg's ``slide_inference``, ``models.tiling``) and
returns the (C, h, w) map, checked again on the real tensor. ``prepare`` + ``run_prepared``
split the same work so that images are decoded and prepared while the network runs, and
several images go through the network as one batch where its batch axis is dynamic.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from .. import _threads
from .._lazy import onnxruntime
from ..errors import ConfigError, ModelError
from .sidecar import Sidecar, read_sidecar

DEVICES = ("cpu", "cuda")


@lru_cache(maxsize=64)
def _sha256_cached(path: str, size: int, mtime_ns: int) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def file_sha256(path: str | Path) -> str:
    """sha256 hex digest of a file (memoised by path, size and modification time)."""
    st = Path(path).stat()
    return _sha256_cached(str(Path(path).resolve()), st.st_size, st.st_mtime_ns)


def external_data_digests(path: str | Path) -> dict[str, str]:
    """{relative location: sha256} of the external-data files an ONNX model's tensors live in
    (onnxruntime loads them from beside the model); {} for a self-contained file. The model's
    own digest does not cover them, so they enter the cache key. Read without importing onnx
    (models/onnx_external.py)."""
    from .onnx_external import MalformedProto, external_data_locations

    try:
        locations = external_data_locations(path)
    except (MalformedProto, OSError):  # the session reports unreadable models itself
        return {}
    base = Path(path).parent
    out = {}
    for loc in sorted(locations):
        target = base / loc
        if not target.is_file():
            raise ModelError(where=target, expected="the model's external data file",
                             found="no such file", fix="keep NAME.onnx.data beside NAME.onnx")
        out[loc] = file_sha256(target)
    return out


def providers_for(device: str) -> list[str]:
    """onnxruntime execution providers for ``device`` ("cpu" | "cuda")."""
    if device not in DEVICES:
        raise ConfigError(where="--device", expected="cpu or cuda", found=repr(device),
                          fix="pass --device cpu or --device cuda")
    if device == "cpu":
        return ["CPUExecutionProvider"]
    available = onnxruntime().get_available_providers()
    if "CUDAExecutionProvider" not in available:
        raise ConfigError(where="--device cuda", expected="onnxruntime's CUDAExecutionProvider",
                          found=f"providers {', '.join(available)}",
                          fix="pip install onnxruntime-gpu (matching your CUDA), or use "
                          "--device cpu")
    return ["CUDAExecutionProvider", "CPUExecutionProvider"]


def _static(dim) -> int | None:
    return dim if isinstance(dim, int) and dim > 0 else None


@dataclass
class DenseModel:
    """A dense model: ``run(rgb)`` -> (C, h, w) float32 logits or (D, h, w) embeddings.

    path: the .onnx file; sha256: its digest (cache key); sidecar: docs/design.md section 4
    settings;
    providers: the onnxruntime providers the session uses.
    """

    path: Path
    sha256: str
    sidecar: Sidecar
    providers: list
    session: object = field(repr=False)
    input_name: str = ""
    output_name: str = ""
    fixed_batch: int | None = 1  # the input's fixed batch size, None when dynamic
    fixed_hw: tuple[int, int] | None = None  # the input's fixed (h, w), None when dynamic
    external_data: dict = field(default_factory=dict)  # location -> sha256 of its file

    @classmethod
    def open(cls, path: str | Path, device: str = "cpu", role: str = "dense",
             sidecar: Sidecar | None = None) -> "DenseModel":
        """Open ``path`` (``NAME.onnx`` with optional ``NAME.json``) on ``device``.

        role: "dense" or "labeler" (sidecar defaults, see ``models.sidecar``).
        """
        path = Path(path)
        if not path.is_file():
            raise ModelError(where=path, expected="an ONNX model file", found="no such file",
                             fix="check the model path")
        sidecar = sidecar or read_sidecar(path, role)
        external = external_data_digests(path)
        providers = providers_for(device)
        ort = onnxruntime()
        options = ort.SessionOptions()
        options.log_severity_level = 3
        threads = _threads.requested()
        if threads is not None:  # else onnxruntime's default (one thread per core)
            options.intra_op_num_threads = threads
            options.inter_op_num_threads = 1
        try:
            session = ort.InferenceSession(str(path), sess_options=options, providers=providers)
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ModelError(where=path, expected="an ONNX model onnxruntime can load",
                             found=" ".join(str(exc).split())[:120],
                             fix="re-export the model (opset >= 11)") from None
        inputs, outputs = session.get_inputs(), session.get_outputs()
        if len(inputs) != 1:
            raise ModelError(where=path, expected="one image input (1, 3, H, W)",
                             found=f"{len(inputs)} inputs ({', '.join(i.name for i in inputs)})",
                             fix="export the model with a single image input")
        shape = list(inputs[0].shape)
        if len(shape) != 4 or _static(shape[1]) not in (None, 3):
            raise ModelError(where=path, expected="an input of shape (1, 3, H, W)",
                             found=f"shape {shape}", fix="export an NCHW RGB input")
        fixed = (_static(shape[2]), _static(shape[3]))
        if all(fixed):
            if sidecar.input_size is None:
                raise ModelError(where=path, expected="a dynamic input size (sidecar "
                                 "input_size null)", found=f"a fixed input {fixed[0]}x{fixed[1]}",
                                 fix=f'set "input_size": [{fixed[0]}, {fixed[1]}] in the '
                                 "sidecar")
            if tuple(sidecar.input_size) != fixed:
                raise ModelError(where=path, expected=f"the sidecar's input_size "
                                 f"{list(sidecar.input_size)}",
                                 found=f"a fixed input {fixed[0]}x{fixed[1]}",
                                 fix="make the sidecar's input_size match the model")
        model = cls(path=path, sha256=file_sha256(path), sidecar=sidecar, providers=providers,
                    external_data=external,
                    session=session, input_name=inputs[0].name, output_name=outputs[0].name,
                    fixed_batch=_static(shape[0]),
                    fixed_hw=(fixed[0], fixed[1]) if all(fixed) else None)
        out_shape = list(outputs[0].shape) if outputs[0].shape is not None else None
        if out_shape is not None:
            model._check_output_shape(out_shape, static=True)
        return model

    @property
    def output(self) -> str:
        return self.sidecar.output

    def cache_key_parts(self) -> dict:
        """What decides the output besides the image: model digest and preprocessing."""
        parts = {"model_sha256": self.sha256, "output": self.sidecar.output,
                 "preprocessing": self.sidecar.preprocessing()}
        if self.external_data:  # weights outside the .onnx decide the output too
            parts["external_data_sha256"] = dict(self.external_data)
        return parts

    def setup_sha256(self) -> str:
        """sha256 of everything besides the image that decides the outputs (``cache_key_parts``:
        the model file and its external data, the output kind, the preprocessing and inference
        mode of the sidecar). Results record it, so shards run with different sidecars of one
        .onnx never merge."""
        import json

        blob = json.dumps(self.cache_key_parts(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode("utf-8")).hexdigest()

    def _check_output_shape(self, shape, static: bool = False, batch: int = 1) -> None:
        if len(shape) != 4:
            raise ModelError(where=self.path, expected=f"an output of rank 4 (1, "
                             f"{'C' if self.output == 'logits' else 'D'}, h, w)",
                             found=f"rank {len(shape)} (shape {list(shape)})",
                             fix="export the dense map before any flatten/pooling")
        channels = _static(shape[1]) if static else int(shape[1])
        if self.output == "logits" and channels is not None \
                and channels != len(self.sidecar.classes):
            raise ModelError(where=self.path, expected=f"{len(self.sidecar.classes)} logit "
                             "channels (the sidecar's classes)", found=f"{channels} channels",
                             fix="list the model's classes in the sidecar, in output order")
        if not static and int(shape[0]) != batch:
            raise ModelError(where=self.path, expected=f"batch size {batch} in the output",
                             found=f"batch {shape[0]}",
                             fix="export one output map per input image")

    @property
    def batchable(self) -> bool:
        """Whether the model takes several images at once (a dynamic batch axis)."""
        return self.fixed_batch is None

    def preprocess(self, rgb: np.ndarray) -> np.ndarray:
        """rgb: (H, W, 3) uint8 RGB. Returns the network inputs, (n, 3, h, w) float32
        ``(rgb'/255 - mean) / std`` of the image resized by the sidecar's mode (rgb'): n = 1,
        or the n slide windows (all of one size)."""
        return self.prepare(rgb)[0]

    def prepare(self, rgb: np.ndarray) -> tuple[np.ndarray, list | None, tuple[int, int]]:
        """(inputs (n, 3, h, w) float32, slide windows or None, resized (H', W'))."""
        import cv2

        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3:
            raise ModelError(where=self.path, expected="an (H, W, 3) RGB image",
                             found=f"shape {rgb.shape}", fix="pass colour images")
        h, w = self.sidecar.resized_hw(rgb.shape[:2])
        if rgb.shape[:2] != (h, w):
            rgb = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_LINEAR)
        x = rgb.astype(np.float32) / np.float32(255.0)
        x = (x - np.asarray(self.sidecar.mean, np.float32)) / np.asarray(self.sidecar.std,
                                                                           np.float32)
        x = x.transpose(2, 0, 1)
        if self.sidecar.slide is None:
            return np.ascontiguousarray(x[None]), None, (h, w)
        from .tiling import slide_windows

        boxes = slide_windows((h, w), *self.sidecar.slide)
        y1, y2, x1, x2 = boxes[0]
        if self.fixed_hw is not None and (y2 - y1, x2 - x1) != self.fixed_hw:
            raise ModelError(where=self.path, expected=f"slide windows of the model's fixed "
                             f"input {self.fixed_hw[0]}x{self.fixed_hw[1]}",
                             found=f"a resized image of {h}x{w}, smaller than the crop",
                             fix="export the model with a dynamic input size, or a scale "
                             "that makes the image at least the crop")
        windows = np.stack([x[:, a:b, c:d] for a, b, c, d in boxes])
        return np.ascontiguousarray(windows), boxes, (h, w)

    def run(self, rgb: np.ndarray) -> np.ndarray:
        """rgb: (H, W, 3) uint8 RGB. Returns (C, h, w) float32 logits (sidecar class order) or
        (D, h, w) float32 embeddings; the map covers the whole image (docs/design.md section
        1): the network's output, or the stitched windows at the resized image's size."""
        return self.run_prepared([self.prepare(rgb)])[0]

    def run_prepared(self, prepared: list) -> list[np.ndarray]:
        """The maps of several ``prepare``d images, run as one batch where the model allows it
        (a dynamic batch axis and inputs of one size), else one network call each."""
        if not prepared:
            return []
        groups: dict = {}
        for i, (x, _, _) in enumerate(prepared):
            key = x.shape[1:] if self.batchable else i
            groups.setdefault(key, []).append(i)
        outs: list = [None] * len(prepared)
        for members in groups.values():
            if self.batchable:
                x = np.concatenate([prepared[i][0] for i in members])
                y = self._forward(x)
                start = 0
                for i in members:
                    n = prepared[i][0].shape[0]
                    outs[i] = y[start:start + n]
                    start += n
            else:
                for i in members:
                    x = prepared[i][0]
                    outs[i] = np.concatenate([self._forward(x[k:k + 1])
                                              for k in range(x.shape[0])])
        result = []
        for (_, boxes, hw), y in zip(prepared, outs):
            if boxes is None:
                result.append(y[0].astype(np.float32, copy=False))
            else:
                from .tiling import stitch

                result.append(stitch(list(y), boxes, hw))
        return result

    def _forward(self, x: np.ndarray) -> np.ndarray:
        """x: (n, 3, h, w) float32 -> (n, C, h', w') float32, checked."""
        try:
            out = self.session.run([self.output_name], {self.input_name: x})[0]
        except ModelError:
            raise
        except Exception as exc:
            raise ModelError(where=self.path, expected="a model that runs on an (1, 3, H, W) "
                             "float32 image", found=" ".join(str(exc).split())[:120],
                             fix="check the sidecar's input_size and the model's input") from None
        out = np.asarray(out)
        self._check_output_shape(out.shape, batch=x.shape[0])
        if not np.isfinite(out).all():
            raise ModelError(where=self.path, expected="finite outputs",
                             found="NaN or inf values", fix="check the model and its input "
                             "normalisation")
        return out.astype(np.float32, copy=False)
