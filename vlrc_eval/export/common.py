"""What every exporter shares: checkpoints, the ONNX write, the parity and load checks.

Checkpoints: ``--weights`` is a local folder (``config.json`` + ``model.safetensors`` or
``pytorch_model.bin``) when such a folder exists, else a HuggingFace hub id that transformers
resolves from its cache or the hub (``HF_HUB_OFFLINE=1`` keeps it to the cache). A missing
file is one error line naming it and the fix.

Export: ``torch.onnx.export(dynamo=False, opset_version=17)`` into a temporary file beside the
target, then renamed onto it; external data is refused (one self-contained ``.onnx``). Parity:
onnxruntime against torch on a seeded random image, max |diff| <= ``PARITY_RTOL`` x the torch
output's range (max - min), else ExportError.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from .._version import __version__
from ..errors import ConfigError, ModelError
from ..io.atomic import atomic_path, write_text

OPSET = 17
PARITY_RTOL = 1e-4  # of the torch output's range (max - min)
WEIGHT_FILES = ("model.safetensors", "pytorch_model.bin")


def exporter_version(name: str) -> str:
    return f"vlrc-eval {__version__} export {name}"


def require_torch(weights: str | None = None):
    """(torch, transformers) or ConfigError with the install line; ``weights`` (a local
    folder) is checked first, so a wrong path is reported whatever is installed."""
    if weights is not None:
        resolve_weights(weights)
    try:
        import torch
        import transformers
    except ImportError:
        raise ConfigError(where="vlrc-eval export", expected="torch and transformers",
                          found="not installed",
                          fix="in a clone: pip install -e '.[export]' (a CPU torch first: pip "
                              "install torch --index-url https://download.pytorch.org/whl/cpu)"
                          ) from None
    torch.manual_seed(0)
    transformers.utils.logging.disable_progress_bar()
    return torch, transformers


def resolve_weights(weights: str) -> str:
    """A local checkpoint folder (checked) or a hub id (returned as given)."""
    path = Path(weights).expanduser()
    looks_local = path.exists() or weights.startswith((".", "/", "~")) \
        or weights.count("/") != 1  # a hub id is ORG/NAME
    if not path.is_dir():
        if looks_local:
            raise ConfigError(where="--weights", expected="a checkpoint folder or a hub id "
                              "(e.g. CIDAS/clipseg-rd64-refined)", found=f"no folder {weights}",
                              fix="check the path, or pass the hub id")
        return weights
    if not (path / "config.json").is_file():
        raise ConfigError(where=path / "config.json", expected="the checkpoint's config.json",
                          found="no such file",
                          fix="pass the folder save_pretrained wrote (config.json + weights)")
    if not any((path / f).is_file() for f in WEIGHT_FILES) \
            and not list(path.glob("model-*.safetensors")):
        raise ConfigError(where=path / WEIGHT_FILES[0], expected="the checkpoint's weights "
                          f"({' or '.join(WEIGHT_FILES)})", found="no such file",
                          fix="download the full checkpoint folder (huggingface-cli download "
                          "ID --local-dir DIR)")
    return str(path)


def from_pretrained(cls, weights: str, **kwargs):
    """``cls.from_pretrained`` with the toolkit's one-line errors."""
    source = resolve_weights(weights)
    try:
        return cls.from_pretrained(source, **kwargs)
    except OSError as exc:
        offline = os.environ.get("HF_HUB_OFFLINE", "") not in ("", "0")
        raise ConfigError(where="--weights", expected=f"a {cls.__name__} checkpoint",
                          found=f"{weights!r} could not be loaded ("
                                f"{' '.join(str(exc).split()).split('. ')[0][:160]})",
                          fix=("HF_HUB_OFFLINE is set: download it first (huggingface-cli "
                               "download ID) or pass a local folder") if offline else
                          "pass a local checkpoint folder or a hub id that exists") from None


PREPROCESSOR = "preprocessor_config.json"


def image_processor(weights: str) -> dict:
    """The checkpoint's image preprocessing, read from its ``preprocessor_config.json`` (the
    file transformers' image processors read): {"mean": (3,), "std": (3,), "size": (H, W) or
    None}. Missing file -> ConfigError: the normalisation decides the outputs and is never
    guessed."""
    source = resolve_weights(weights)
    if Path(source).is_dir():
        path = Path(source) / PREPROCESSOR
        if not path.is_file():
            raise ConfigError(where=path, expected="the checkpoint's image preprocessing "
                              "(image_mean, image_std, size)", found="no such file",
                              fix="download preprocessor_config.json with the checkpoint "
                                  "(huggingface-cli download ID --local-dir DIR)")
    else:
        try:
            from huggingface_hub import hf_hub_download

            path = Path(hf_hub_download(source, PREPROCESSOR))
        except Exception as exc:  # huggingface_hub raises many types (offline, missing)
            raise ConfigError(where="--weights", expected=f"{source}'s {PREPROCESSOR}",
                              found=" ".join(str(exc).split()).split(". ")[0][:160],
                              fix="download the checkpoint first, or pass a local folder") \
                from None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        mean = [float(v) for v in data["image_mean"]]
        std = [float(v) for v in data["image_std"]]
    except (ValueError, KeyError, TypeError, UnicodeDecodeError):
        raise ConfigError(where=path, expected="image_mean and image_std (three numbers each)",
                          found="other content", fix="use the checkpoint's own file") from None
    size = data.get("size")
    hw = None
    if isinstance(size, dict) and "height" in size and "width" in size:
        hw = (int(size["height"]), int(size["width"]))
    elif isinstance(size, int):
        hw = (size, size)
    return {"mean": mean, "std": std, "size": hw, "file": str(path)}


TOKENIZER_FILES = (("tokenizer.json",), ("vocab.json", "merges.txt"))


def load_tokenizer(weights: str):
    """The checkpoint's fast tokenizer (transformers AutoTokenizer). A local folder must hold
    its files (transformers would otherwise build an empty CLIP tokenizer that maps every word
    to one id, and the prompts' embeddings would be silently wrong); any tokenizer that maps
    a plain prompt to unknown ids only is refused."""
    from transformers import AutoTokenizer

    source = resolve_weights(weights)
    folder = Path(source) if Path(source).is_dir() else None
    if folder is not None and not any(all((folder / f).is_file() for f in group)
                                      for group in TOKENIZER_FILES):
        raise ConfigError(where=folder / "tokenizer.json", expected="the checkpoint's tokenizer "
                          "(tokenizer.json, or vocab.json + merges.txt)", found="no such file",
                          fix="download the tokenizer files with the checkpoint "
                              "(huggingface-cli download ID --local-dir DIR)")
    try:
        tok = AutoTokenizer.from_pretrained(source)
    except (OSError, ValueError, TypeError) as exc:
        raise ConfigError(where=folder / "tokenizer.json" if folder else "--weights",
                          expected="the checkpoint's tokenizer",
                          found=" ".join(str(exc).split())[:120],
                          fix="download the tokenizer files with the checkpoint") from None
    ids = token_ids(tok, "a photo of a car.")
    special = set(getattr(tok, "all_special_ids", []) or [])
    if not [i for i in ids if i not in special]:
        raise ConfigError(where=folder / "tokenizer.json" if folder else "--weights",
                          expected="a tokenizer that knows plain English words",
                          found=f"only special or unknown ids for 'a photo of a car.' ({ids})",
                          fix="use the checkpoint's own tokenizer files")
    return tok


def token_ids(tokenizer, prompt: str) -> list[int]:
    """The prompt's token ids as the checkpoint's tokenizer makes them (bos/eos included)."""
    return list(tokenizer(prompt)["input_ids"])


def export_onnx(module, args: tuple, out: Path, input_names: Sequence[str],
                output_names: Sequence[str], dynamic_axes: dict,
                metadata: dict | None = None) -> Path:
    """torch -> one self-contained .onnx at ``out`` (atomic), ``metadata`` in its
    metadata_props (checkpoint, exporter)."""
    import warnings

    import onnx
    import torch

    out = Path(out)
    module.eval()
    with atomic_path(out) as tmp, torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # tracer warnings about python-int shapes
        torch.onnx.export(module, args, str(tmp), dynamo=False, opset_version=OPSET,
                          input_names=list(input_names), output_names=list(output_names),
                          dynamic_axes=dynamic_axes, do_constant_folding=True)
        if list(tmp.parent.glob(tmp.name + ".data")) or tmp.stat().st_size == 0:
            raise ModelError(where=out, expected="one self-contained ONNX file",
                             found="external data", fix="report this exporter bug")
        if metadata:
            proto = onnx.load(str(tmp))
            for key, value in metadata.items():
                entry = proto.metadata_props.add()
                entry.key, entry.value = str(key), str(value)
            tmp.write_bytes(proto.SerializeToString())
    return out


def write_sidecar(out: Path, sidecar: dict) -> Path:
    """``NAME.json`` beside ``NAME.onnx`` (validated by the toolkit's own parser first)."""
    from ..models.sidecar import parse_sidecar, sidecar_path

    parse_sidecar(sidecar, sidecar_path(out))
    path = sidecar_path(out)
    write_text(path, json.dumps(sidecar, indent=2) + "\n")
    return path


def check_parity(want: np.ndarray, got: np.ndarray, where: Path,
                 rtol: float = PARITY_RTOL) -> dict:
    """{"max_abs_diff", "range", "tolerance"}; ModelError when ONNX and torch disagree."""
    want = np.asarray(want, np.float64)
    got = np.asarray(got, np.float64)
    if want.shape != got.shape:
        raise ModelError(where=where, expected=f"the torch output's shape {want.shape}",
                         found=f"{got.shape}", fix="report this exporter bug")
    span = float(want.max() - want.min())
    diff = float(np.abs(want - got).max())
    tol = rtol * max(span, 1e-12)
    if not np.isfinite(diff) or diff > tol:
        raise ModelError(where=where, expected=f"parity with torch: max |diff| <= {rtol:g} x "
                         f"the output range ({tol:.3g})", found=f"max |diff| {diff:.3g}",
                         fix="report this exporter bug (the file was written but is wrong)")
    return {"max_abs_diff": diff, "range": span, "tolerance": tol}


def random_image(hw: tuple[int, int], seed: int = 0) -> np.ndarray:
    """(H, W, 3) uint8 RGB seeded noise, the parity check's image."""
    return np.random.default_rng(seed).integers(0, 256, (int(hw[0]), int(hw[1]), 3)).astype(
        np.uint8)


def metadata(checkpoint: str, exporter: str) -> dict:
    return {"checkpoint": checkpoint, "exporter": exporter_version(exporter)}


def note(checkpoint: str, exporter: str, what: str) -> str:
    return f"{what} Exported from {checkpoint} by {exporter_version(exporter)}."


def summary(out: Path, files: Sequence[Path], parity: dict, extra: dict | None = None) -> dict:
    return {"model": str(out), "files": [str(f) for f in files],
            "bytes": {str(f): Path(f).stat().st_size for f in files}, "parity": parity,
            **(extra or {})}

