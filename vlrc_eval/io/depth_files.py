"""Per-frame depth files: KITTI / NYU / Bonn 16-bit PNG, Sintel ``.dpt``, ``.pfm``, ``.npy``,
``.npz``.

Every reader returns depth: (H, W) float32, metres (or the file's own unit for npy/npz/pfm/dpt),
z-depth; 0 (and NaN/inf) mean invalid, untouched. A file that cannot be read raises
FileFormatError naming it, what was expected and the fix.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from .._threads import NUMPY_FILE_LOCK
from ..errors import FileFormatError

DEPTH_SUFFIXES = (".png", ".npy", ".npz", ".dpt", ".pfm")
SINTEL_TAG = 202021.25


def read_depth(path: str | Path, png_scale: float | None = None,
               scale_fix: str = "pass the PNG value per metre (--gt-png-scale / "
               "--pred-png-scale; KITTI 256, NYU 1000, Bonn 5000)") -> np.ndarray:
    """Read one depth map. png_scale: PNG value per metre (KITTI 256, NYU 1000, Bonn 5000);
    a PNG read without one is an error (a 16-bit PNG does not say its unit): ``scale_fix``
    says where the caller takes it from."""
    path = Path(path)
    suffix = path.suffix.lower()
    if not path.is_file():
        raise FileFormatError(where=path, expected="a depth file", found="no such file",
                              fix="check the path and the frame names")
    if suffix == ".png":
        if png_scale is None:
            raise FileFormatError(where=path, expected="the PNG depth scale (value per metre)",
                                  found="none stated", fix=scale_fix)
        return _read_png(path, png_scale)
    if suffix == ".npy":
        return _as_map(_load_npy(path), path)
    if suffix == ".npz":
        return _as_map(_load_npz_depth(path), path)
    if suffix == ".dpt":
        return _read_dpt(path)
    if suffix == ".pfm":
        return _read_pfm(path)
    raise FileFormatError(where=path, expected=f"a depth file ({', '.join(DEPTH_SUFFIXES)})",
                          found=f"suffix {suffix!r}", fix="convert it to .npy or 16-bit .png")


def _as_map(array: np.ndarray, path: Path) -> np.ndarray:
    array = np.asarray(array)
    if array.ndim == 3 and 1 in (array.shape[0], array.shape[-1]):
        array = array.reshape(array.shape[1:] if array.shape[0] == 1 else array.shape[:-1])
    if array.ndim != 2:
        raise FileFormatError(where=path, expected="a depth map of shape (H, W)",
                              found=f"shape {tuple(array.shape)}",
                              fix="save one (H, W) map per frame")
    if array.dtype.kind not in "biuf":
        raise FileFormatError(where=path, expected="numeric depth values",
                              found=f"dtype {array.dtype}", fix="save it as float32")
    return np.asarray(array, dtype=np.float32)


def _load_npy(path: Path) -> np.ndarray:
    try:
        with NUMPY_FILE_LOCK:
            return np.load(path, mmap_mode="r", allow_pickle=False)
    except Exception as exc:  # numpy raises many types on damaged headers
        raise FileFormatError(where=path, expected="a NumPy .npy array",
                              found=f"an unreadable file ({_short(exc)})",
                              fix="re-save it with numpy.save") from None


def _load_npz_depth(path: Path) -> np.ndarray:
    try:
        with NUMPY_FILE_LOCK, np.load(path, allow_pickle=False) as data:
            keys = list(data.keys())
            if "depth" in keys:
                return data["depth"]
    except Exception as exc:  # numpy raises many types on damaged archives
        raise FileFormatError(where=path, expected="a NumPy .npz archive",
                              found=f"an unreadable file ({_short(exc)})",
                              fix="re-save it with numpy.savez") from None
    raise FileFormatError(where=path, expected="an .npz with a 'depth' array",
                          found=f"members {keys}", fix="save the map under the name 'depth' "
                          "(numpy.savez(path, depth=d)): another member is not taken for depth")


def _read_png(path: Path, scale: float) -> np.ndarray:
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise FileFormatError(where=path, expected="a 16-bit PNG depth map",
                              found="a file OpenCV cannot decode",
                              fix="re-export the depth as a 16-bit single-channel PNG")
    if image.ndim != 2 or image.dtype != np.uint16:
        raise FileFormatError(where=path, expected="a 16-bit single-channel PNG depth map",
                              found=f"{image.dtype} with shape {tuple(image.shape)}",
                              fix="save depth * scale as uint16 PNG (KITTI: metres * 256)")
    return image.astype(np.float32) / np.float32(scale)


def _read_dpt(path: Path) -> np.ndarray:
    raw = path.read_bytes()
    if len(raw) < 12:
        raise FileFormatError(where=path, expected="a Sintel .dpt file (12-byte header)",
                              found=f"{len(raw)} bytes", fix="re-download or re-export it")
    tag = np.frombuffer(raw, "<f4", 1, 0)[0]
    width, height = (int(x) for x in np.frombuffer(raw, "<i4", 2, 4))
    if tag != np.float32(SINTEL_TAG) or width <= 0 or height <= 0 or width * height > 1 << 28:
        raise FileFormatError(where=path, expected=f"a Sintel .dpt header (tag {SINTEL_TAG})",
                              found=f"tag {tag}, size {width}x{height}",
                              fix="check that this is a Sintel depth file")
    if len(raw) != 12 + 4 * width * height:
        raise FileFormatError(where=path, expected=f"{12 + 4 * width * height} bytes for "
                              f"{width}x{height}", found=f"{len(raw)} bytes",
                              fix="the file is truncated; re-export it")
    return np.frombuffer(raw, "<f4", width * height, 12).reshape(height, width).copy()


_PFM_HEADER = re.compile(rb"^(PF|Pf)\s+(\d+)\s+(\d+)\s+(-?[\d.eE+-]+)\s")


def _read_pfm(path: Path) -> np.ndarray:
    raw = path.read_bytes()
    match = _PFM_HEADER.match(raw)
    if not match:
        raise FileFormatError(where=path, expected="a PFM header 'Pf W H scale'",
                              found="something else", fix="check that this is a .pfm file")
    channels = 3 if match.group(1) == b"PF" else 1
    width, height = int(match.group(2)), int(match.group(3))
    try:
        scale = float(match.group(4))
    except ValueError:  # the pattern admits '-.', '1e', ...
        raise FileFormatError(where=path, expected="a PFM scale (a number)",
                              found=repr(match.group(4).decode("ascii")),
                              fix="check that this is a .pfm file") from None
    count = width * height * channels
    start = match.end()
    if len(raw) - start < 4 * count:
        raise FileFormatError(where=path, expected=f"{4 * count} data bytes",
                              found=f"{len(raw) - start}", fix="the file is truncated")
    data = np.frombuffer(raw, "<f4" if scale < 0 else ">f4", count, start)
    data = data.reshape(height, width, channels)[::-1, :, 0]  # PFM rows run bottom to top
    return np.ascontiguousarray(data, dtype=np.float32)


def write_pfm(path: str | Path, depth: np.ndarray) -> None:
    """Write a single-channel little-endian PFM (used by tests and converters), atomically."""
    from .atomic import write_bytes

    depth = np.asarray(depth, dtype="<f4")
    header = f"Pf\n{depth.shape[1]} {depth.shape[0]}\n-1.0\n".encode()
    write_bytes(path, header + depth[::-1].tobytes())


def write_dpt(path: str | Path, depth: np.ndarray) -> None:
    """Write a Sintel .dpt file (used by tests), atomically."""
    from .atomic import write_bytes

    depth = np.asarray(depth, dtype="<f4")
    header = np.array([SINTEL_TAG], "<f4").tobytes() + np.array(
        [depth.shape[1], depth.shape[0]], "<i4").tobytes()
    write_bytes(path, header + depth.tobytes())


def _short(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text[:80] if text else exc.__class__.__name__
