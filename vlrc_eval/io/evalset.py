"""Evaluation-set files (``vlrc-eval make-evalset``): the format of one frame's points and of
the manifest.

A frame file is an npz::

    uv (M, 2) int32 (u = column, v = row, image pixels), labels (M,) uint8 trainIds (255
    already dropped), z (M,) float32 LiDAR depth in the image's camera (metres)

The manifest is JSON ``{"schema": "vlrc-eval/evalset", "schema_version": 1, "sequences":
{"SS": {"image_hw": [H, W], "frames": [...]}}, "source": {...}}``. Where the files lie in the
set's folder is datasets/evalset.py.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..cityscapes import IGNORE, NUM_CLASSES
from .._threads import NUMPY_FILE_LOCK
from ..errors import FileFormatError
from .atomic import atomic_path, write_text

SCHEMA = "vlrc-eval/evalset"
VERSION = 1


@dataclass(frozen=True)
class EvalPoints:
    """The scored points of one frame.

    uv: (M, 2) int64 image pixels (u = column, v = row). labels: (M,) uint8 trainIds 0..18.
    z: (M,) float32 metres, LiDAR depth in the image's camera (not used for scoring).
    """

    uv: np.ndarray
    labels: np.ndarray
    z: np.ndarray


def write_points(path: str | Path, points: EvalPoints) -> Path:
    """Atomically write one frame's points as the npz above."""
    path = Path(path)
    with atomic_path(path) as tmp:
        np.savez(tmp, uv=points.uv.astype(np.int32), labels=points.labels.astype(np.uint8),
                 z=points.z.astype(np.float32))
    return path


def read_points(path: str | Path, frame: int) -> EvalPoints:
    """One frame's points (255 dropped); a missing, damaged or malformed file is an error."""
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(where=path, expected=f"the evaluation points of frame {frame}",
                              found="no such file",
                              fix="rebuild the set with 'vlrc-eval make-evalset'")
    try:
        with NUMPY_FILE_LOCK, np.load(path, allow_pickle=False) as data:
            uv, labels, z = data["uv"], data["labels"], data["z"]
    except Exception as exc:  # zipfile/numpy raise many types on damaged archives
        raise FileFormatError(where=path, expected="an npz with uv, labels, z",
                              found=f"an unreadable file ({exc.__class__.__name__})",
                              fix="rebuild the set with 'vlrc-eval make-evalset'") from None
    if uv.ndim != 2 or uv.shape[1] != 2 or labels.shape != (uv.shape[0],) \
            or z.shape != (uv.shape[0],):
        raise FileFormatError(where=path, expected="uv (M, 2), labels (M,), z (M,)",
                              found=f"shapes {uv.shape}, {labels.shape}, {z.shape}",
                              fix="rebuild the set with 'vlrc-eval make-evalset'")
    if labels.size and ((labels >= NUM_CLASSES) & (labels != IGNORE)).any():
        raise FileFormatError(where=path, expected=f"labels 0..{NUM_CLASSES - 1}",
                              found="other values", fix="rebuild the set")
    keep = labels != IGNORE
    return EvalPoints(uv[keep].astype(np.int64), labels[keep].astype(np.uint8),
                      z[keep].astype(np.float32))


def write_manifest_file(path: str | Path, sequences: dict, source: dict) -> Path:
    data = {"schema": SCHEMA, "schema_version": VERSION, "sequences": sequences,
            "source": source}
    return write_text(Path(path), json.dumps(data, sort_keys=True, indent=2) + "\n")


def read_manifest_file(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(where=path, expected="an evaluation-set manifest",
                              found="no such file", fix="build it with 'vlrc-eval make-evalset'")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise FileFormatError(where=path, expected="JSON", found="invalid JSON",
                              fix="rebuild the set with 'vlrc-eval make-evalset'") from None
    if not isinstance(data, dict) or data.get("schema") != SCHEMA \
            or data.get("schema_version") != VERSION or not isinstance(data.get("sequences"),
                                                                         dict):
        raise FileFormatError(where=path, expected=f"schema {SCHEMA} version {VERSION}",
                              found=(f"schema {data.get('schema')!r} version "
                                     f"{data.get('schema_version')!r}" if isinstance(data, dict)
                                     else type(data).__name__),
                              fix="rebuild the set with 'vlrc-eval make-evalset'")
    return data
