"""Memory-mapped access to members of uncompressed ``.npz`` archives.

``np.load`` reads a whole member into memory; a 4,541-frame KITTI depth member is 8 GB. For a
member stored without compression (``np.savez``) we map it in place; for a compressed member
(``np.savez_compressed``) we fall back to reading it.
"""
from __future__ import annotations

import struct
import zipfile
from pathlib import Path

import numpy as np

from .._threads import NUMPY_FILE_LOCK
from ..errors import FileFormatError


def npz_keys(path: str | Path) -> list[str]:
    """Member names (without ``.npy``) of an npz archive."""
    try:
        with zipfile.ZipFile(path) as zf:
            return [n[:-4] for n in zf.namelist() if n.endswith(".npy")]
    except Exception as exc:  # zipfile raises many types on damaged archives
        raise FileFormatError(where=path, expected="a NumPy .npz archive",
                              found=f"an unreadable file ({exc.__class__.__name__})",
                              fix="re-save it with numpy.savez") from None


def load_member(path: str | Path, key: str) -> np.ndarray:
    """Return member ``key``: a read-only memmap when stored uncompressed, else an array."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as zf:
            info = zf.getinfo(key + ".npy")
            stored = info.compress_type == zipfile.ZIP_STORED
            if not stored:
                with NUMPY_FILE_LOCK, zf.open(info) as handle:
                    return np.lib.format.read_array(handle, allow_pickle=False)
        with open(path, "rb") as handle:
            handle.seek(info.header_offset)
            local = handle.read(30)
            if local[:4] != b"PK\x03\x04":
                raise ValueError("bad local header")
            name_len, extra_len = struct.unpack("<HH", local[26:30])
            handle.seek(info.header_offset + 30 + name_len + extra_len)
            with NUMPY_FILE_LOCK:
                version = np.lib.format.read_magic(handle)
                if version == (1, 0):
                    shape, fortran, dtype = np.lib.format.read_array_header_1_0(handle)
                else:
                    shape, fortran, dtype = np.lib.format.read_array_header_2_0(handle)
            offset = handle.tell()
        if dtype.hasobject:
            raise ValueError("object arrays are not allowed")
        if int(np.prod(shape)) * dtype.itemsize + offset > path.stat().st_size:
            raise ValueError("member is truncated")
        if int(np.prod(shape)) == 0:
            return np.zeros(shape, dtype)
        return np.memmap(path, dtype=dtype, mode="r", offset=offset, shape=shape,
                         order="F" if fortran else "C")
    except KeyError:
        raise FileFormatError(where=path, expected=f"a member '{key}'",
                              found=f"members {npz_keys(path)}",
                              fix=f"save the array under the name '{key}'") from None
    except Exception as exc:  # zipfile/numpy raise many types on damaged archives
        raise FileFormatError(where=path, expected=f"a readable .npz member '{key}'",
                              found=f"a damaged archive ({' '.join(str(exc).split())[:60]})",
                              fix="re-save it with numpy.savez") from None


def load_npy(path: str | Path, expected: str, mmap: bool = False,
             fix: str = "re-save it with numpy.save") -> np.ndarray:
    """``np.load`` of one ``.npy`` (memory-mapped when ``mmap``); a file numpy cannot read
    (numpy raises many exception types on damaged headers) becomes one FileFormatError:
    ``<path>: expected <expected>, found an unreadable file. Fix: <fix>``."""
    try:
        with NUMPY_FILE_LOCK:
            return np.load(path, mmap_mode="r" if mmap else None, allow_pickle=False)
    except Exception:  # ValueError, EOFError, SyntaxError, TokenError, OSError, ...
        raise FileFormatError(where=path, expected=expected, found="an unreadable file",
                              fix=fix) from None
