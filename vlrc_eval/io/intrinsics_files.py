"""Intrinsics inputs of ``vlrc-eval intrinsics`` (docs/design.md section 3).

Ground truth: Sintel ``.cam`` files (one per frame, in a sequence folder), a KITTI
calibration file (K of P2 by default), ``.npy`` (3, 3) or (N, 3, 3), or text (``fx fy cx cy``
or 9 values a line). Predictions: a prediction dump (K of its depth grid, one per entry) or
text / npy. Which file of a KITTI root or sequence folder holds the calibration, and the image
size beside it, is the dataset's (protocols/intrinsics/sources.py with datasets/kitti.py).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ConfigError, FileFormatError, ShapeError
from .dumps import PredictionDump
from .kitti import read_calib
from .npz_members import load_npy
from .numeric_rows import as_K_stack, read_K_text

SINTEL_TAG = 202021.25
SINTEL_SIZE = (1024, 436)  # every MPI Sintel frame (W, H)
INTRINSICS_FORMATS = ("sintel", "kitti-calib", "npy", "text", "dump")


@dataclass
class IntrinsicsSeries:
    """Intrinsics of one sequence.

    K: (N, 3, 3) float64, pixels (N = 1: one K for every frame).
    frames: (N,) int64 frame index of each K, or None for a single shared K.
    size: (W, H) of the image K is for, or None when the file does not say.
    crop: (x0, y0, w, h) of a dump's meta.json (the grid was cut from the image), else None.
    fmt: one of INTRINSICS_FORMATS. path: where it came from.
    """

    K: np.ndarray
    frames: np.ndarray | None
    size: tuple[int, int] | None
    fmt: str
    path: Path
    crop: tuple[float, float, float, float] | None = None


def read_sintel_cam(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a Sintel ``.cam``: float32 tag 202021.25, then K (3, 3) and the (3, 4) extrinsic
    (world-to-camera), float64 little-endian. Returns (K, T_cam_world (3, 4))."""
    path = Path(path)
    data = path.read_bytes()
    if len(data) < 4 + 21 * 8:
        raise FileFormatError(where=path, expected="a Sintel .cam file (172 bytes)",
                              found=f"{len(data)} bytes", fix="pass the camdata_left .cam file")
    tag = struct.unpack("<f", data[:4])[0]
    if tag != SINTEL_TAG:
        raise FileFormatError(where=path, expected=f"the Sintel tag {SINTEL_TAG}",
                              found=f"{tag!r}", fix="pass a Sintel .cam file (little-endian)")
    values = np.frombuffer(data[4:4 + 21 * 8], dtype="<f8")
    return values[:9].reshape(3, 3).copy(), values[9:].reshape(3, 4).copy()


def _check_K(K: np.ndarray, where: Path) -> np.ndarray:
    """as_K_stack, and positive focal lengths."""
    K = as_K_stack(K, where)
    if np.any(K[:, 0, 0] <= 0) or np.any(K[:, 1, 1] <= 0):
        bad = int(np.argmax((K[:, 0, 0] <= 0) | (K[:, 1, 1] <= 0)))
        raise ShapeError(where=where, expected="positive focal lengths fx, fy (pixels)",
                         found=f"fx={K[bad, 0, 0]:g}, fy={K[bad, 1, 1]:g} (entry {bad})",
                         fix="write K in pixels (fx fy cx cy)")
    return K


def detect_intrinsics_format(path: Path) -> str:
    if path.is_dir():
        if any(f.suffix == ".cam" for f in path.iterdir()):
            return "sintel"
        return "dump"
    suffix = path.suffix.lower()
    if suffix == ".cam":
        return "sintel"
    if suffix == ".npz":
        return "dump"
    if suffix == ".npy":
        return "npy"
    try:
        head = path.read_text(encoding="utf-8")[:4096]
    except (UnicodeDecodeError, OSError):
        raise FileFormatError(where=path, expected="intrinsics (.cam, KITTI calibration, .npy, "
                              "text)", found="an unreadable or binary file",
                              fix="pass a Sintel .cam, KITTI calibration, .npy or text file"
                              ) from None
    return "kitti-calib" if "P2:" in head or "P0:" in head else "text"


def read_intrinsics(path: str | Path, fmt: str | None = None,
                    camera: str = "P2") -> IntrinsicsSeries:
    """Read one sequence's intrinsics in any INTRINSICS_FORMATS (``fmt`` None: detected).

    camera: the KITTI projection whose K is used for a KITTI calibration file (P2 = camera 2).
    A KITTI calibration's image size is not in the file: ``size`` is None (the caller knows
    where the images lie).
    """
    from .dumps import resolve_dump_path

    path = resolve_dump_path(Path(path))
    if not path.exists():
        raise FileFormatError(where=path, expected="an intrinsics file or folder",
                              found="no such path", fix="check the path")
    fmt = fmt or detect_intrinsics_format(path)
    if fmt == "sintel":
        files = sorted(f for f in path.iterdir() if f.suffix == ".cam") if path.is_dir() \
            else [path]
        if not files:
            raise FileFormatError(where=path, expected="Sintel .cam files", found="none",
                                  fix="pass a camdata_left/<sequence> folder")
        K = np.stack([read_sintel_cam(f)[0] for f in files])
        frames = np.arange(len(files), dtype=np.int64) if path.is_dir() else None
        return IntrinsicsSeries(_check_K(K, path), frames, SINTEL_SIZE, fmt, path)
    if fmt == "kitti-calib":
        K = read_calib(path).K(camera)
        return IntrinsicsSeries(_check_K(K, path), None, None, fmt, path)
    if fmt == "npy":
        K = load_npy(path, "an .npy of (3, 3) or (N, 3, 3) K")
        if K.dtype.kind not in "iuf":
            raise ShapeError(where=path, expected="a numeric K array", found=f"dtype {K.dtype}",
                             fix="save K as float64")
        single = K.ndim == 2
        K = _check_K(K, path)
        return IntrinsicsSeries(K, None if single else np.arange(len(K), dtype=np.int64), None,
                                fmt, path)
    if fmt == "text":
        K = _check_K(read_K_text(path), path)
        return IntrinsicsSeries(K, None if len(K) == 1 else np.arange(len(K), dtype=np.int64),
                                None, fmt, path)
    if fmt == "dump":
        dump = PredictionDump.open(path)
        K = _check_K(dump.intrinsics, path)
        size = None
        if dump.has_depth:
            h, w = dump.depth_shape
            size = (int(w), int(h))
        crop = dump.meta.get("crop")
        return IntrinsicsSeries(K, np.asarray(dump.frames, dtype=np.int64), size, fmt, path,
                                tuple(float(c) for c in crop) if crop else None)
    raise ConfigError(where="--gt-format/--pred-format", expected=f"one of "
                      f"{', '.join(INTRINSICS_FORMATS)}", found=repr(fmt),
                      fix="pick a listed format")
