"""Evaluation sets (``vlrc-eval make-evalset``): the scored LiDAR pixels and labels per frame.

Layout::

    EVALSET/manifest.json          {"schema": "vlrc-eval/evalset", "schema_version": 1,
                                    "sequences": {"SS": {"image_hw": [H, W], "frames": [...]}},
                                    "source": {...}}
    EVALSET/SS/%06d.npz            uv (M, 2) int32 (u = column, v = row, image_2 pixels),
                                   labels (M,) uint8 trainIds (255 already dropped),
                                   z (M,) float32 LiDAR depth in camera 2 (metres)

Built once from the Velodyne scans and the pseudo labels (docs/design.md section 5 step 2), it can
be
shared and versioned; ``kitti-seg --evalset`` scores exactly these points.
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
class FramePoints:
    """The scored points of one frame.

    uv: (M, 2) int64 image_2 pixels (u = column, v = row). labels: (M,) uint8 trainIds 0..18.
    z: (M,) float32 metres, LiDAR depth in camera 2 (not used for scoring).
    """

    uv: np.ndarray
    labels: np.ndarray
    z: np.ndarray


def frame_path(root: str | Path, seq: str, frame: int) -> Path:
    return Path(root) / seq / f"{frame:06d}.npz"


def write_frame(root: str | Path, seq: str, frame: int, points: FramePoints) -> Path:
    path = frame_path(root, seq, frame)
    with atomic_path(path) as tmp:
        np.savez(tmp, uv=points.uv.astype(np.int32), labels=points.labels.astype(np.uint8),
                 z=points.z.astype(np.float32))
    return path


def read_frame(root: str | Path, seq: str, frame: int) -> FramePoints:
    path = frame_path(root, seq, frame)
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
    return FramePoints(uv[keep].astype(np.int64), labels[keep].astype(np.uint8),
                       z[keep].astype(np.float32))


def check_points(points: FramePoints, image_hw, where) -> FramePoints:
    """FileFormatError unless every point lies inside the (H, W) image (a set made for
    another image size, or a damaged file, would otherwise read labels off the image)."""
    H, W = int(image_hw[0]), int(image_hw[1])
    uv = points.uv
    bad = (uv[:, 0] < 0) | (uv[:, 0] > W - 1) | (uv[:, 1] < 0) | (uv[:, 1] > H - 1)
    if bad.any():
        k = int(np.argmax(bad))
        raise FileFormatError(where=where, expected=f"points inside the {W}x{H} image",
                              found=f"{int(bad.sum())} outside (first: u={int(uv[k, 0])}, "
                              f"v={int(uv[k, 1])})",
                              fix="rebuild the set with 'vlrc-eval make-evalset' from this "
                              "KITTI root")
    return points


def check_manifest(root: str | Path, manifest: dict, seq: str, image_hw, frames,
                   fingerprint: str) -> None:
    """FileFormatError unless the evalset was made from this sequence: same image size, every
    evaluated frame listed, the same dataset fingerprint (io/kitti.py dataset_fingerprint of
    the sequence, recorded by make-evalset in ``source.sequences_sha256``)."""
    path = Path(root) / "manifest.json"
    entry = manifest["sequences"].get(seq)
    fix = "rebuild the set with 'vlrc-eval make-evalset' from this KITTI root"
    if not isinstance(entry, dict):
        raise FileFormatError(where=path, expected=f"sequence {seq}",
                              found=f"sequences {', '.join(sorted(manifest['sequences']))}",
                              fix=fix)
    hw = entry.get("image_hw")
    if hw is None or [int(x) for x in hw] != [int(x) for x in image_hw]:
        raise FileFormatError(where=path, expected=f"image size {image_hw[1]}x{image_hw[0]} "
                              f"(sequence {seq} of --kitti)",
                              found=f"{hw[1]}x{hw[0]}" if hw else "none", fix=fix)
    listed = set(int(f) for f in entry.get("frames", []))
    missing = [int(f) for f in frames if int(f) not in listed]
    if missing:
        raise FileFormatError(where=path, expected=f"the evaluated frames of {seq}",
                              found=f"frame {missing[0]} not in the set"
                              f"{f' ({len(missing)} missing)' if len(missing) > 1 else ''}",
                              fix="restrict --frames to the set's frames, or " + fix)
    recorded = (manifest.get("source") or {}).get("sequences_sha256", {}).get(seq)
    if recorded != fingerprint:
        raise FileFormatError(where=path, expected=f"a set made from sequence {seq} of "
                              "--kitti (the same calib, times, images and scans)",
                              found="another source" if recorded else "no source fingerprint",
                              fix=fix)


def write_manifest(root: str | Path, sequences: dict, source: dict) -> Path:
    data = {"schema": SCHEMA, "schema_version": VERSION, "sequences": sequences,
            "source": source}
    return write_text(Path(root) / "manifest.json",
                      json.dumps(data, sort_keys=True, indent=2) + "\n")


def read_manifest(root: str | Path) -> dict:
    path = Path(root) / "manifest.json"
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
