"""On-disk cache of per-frame model outputs (docs/design.md section 4).

An entry is keyed by the model's sha256, its preprocessing and the image's content (sha256 of
the image file's bytes), never by the geometry under test: evaluating a second reconstruction
model on the same frames runs no network.

Entry file ``DIR/<key[:2]>/<key>.vlrc``::

    b"VLRCCACHE1\\n" + <header length, 8 bytes little-endian> + JSON header + payload

The header holds dtype, shape, payload length and its CRC-32; an entry whose length or CRC
disagrees (a partial or corrupt file) is treated as missing, recomputed and rewritten. Entries
are written to a temporary file beside the target and renamed onto it (atomic on POSIX and
Windows), so two runs sharing a cache never see half an entry; when both compute the same
entry, the second rename replaces an identical file.
"""
from __future__ import annotations

import hashlib
import json
import struct
import zlib
import os
import tempfile
from pathlib import Path
from typing import Callable

import numpy as np

MAGIC = b"VLRCCACHE1\n"
CACHE_VERSION = 1
CACHE_DTYPES = ("float16", "float32")  # how float model outputs are stored (--cache-dtype)


def cache_key(parts: dict, image_sha256: str) -> str:
    """Hex key from the model/preprocessing ``parts`` (JSON-able) and the image's digest."""
    blob = json.dumps({"v": CACHE_VERSION, "parts": parts, "image": image_sha256},
                      sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()


def image_digest(path: str | Path) -> str:
    """sha256 of an image file's bytes (its content, whatever the file's name or time)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class OutputCache:
    """The cache folder. ``hits``, ``misses`` and ``corrupt`` count this process's lookups.

    float_dtype: how :meth:`get_or_compute` stores floating-point values (``float16``, the
    default: half the disk, or ``float32``: the network's own values). The stored dtype is part
    of the entry's key, so a float32 run never reads a float16 entry (or the reverse).
    """

    def __init__(self, root: str | Path, float_dtype: str = "float16"):
        from ..errors import ConfigError

        if float_dtype not in CACHE_DTYPES:
            raise ConfigError(where="--cache-dtype", expected=f"one of {', '.join(CACHE_DTYPES)}",
                              found=repr(float_dtype), fix="pass float16 or float32")
        self.root = Path(root)
        self.float_dtype = np.dtype(float_dtype)
        self.hits = self.misses = self.corrupt = 0

    def __repr__(self) -> str:
        return f"OutputCache({str(self.root)!r})"

    def path(self, key: str) -> Path:
        return self.root / key[:2] / f"{key}.vlrc"

    def get(self, key: str) -> np.ndarray | None:
        """The stored array, or None when absent, partial or corrupt."""
        path = self.path(key)
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            self.misses += 1
            return None
        array = _decode(data)
        if array is None:
            self.corrupt += 1
            self.misses += 1
            return None
        self.hits += 1
        return array

    def put(self, key: str, array: np.ndarray) -> Path:
        """Store ``array`` atomically (any numeric dtype; float16 keeps logits small)."""
        path = self.path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as handle:
                handle.write(_encode(np.ascontiguousarray(array)))
                handle.flush()
                os.fsync(handle.fileno())
            os.replace(tmp, path)
        except BaseException:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
            raise
        return path

    def entry_dtype(self, dtype) -> np.dtype:
        """The dtype an array asked to be stored as ``dtype`` is stored as: floats as the
        cache's ``float_dtype``, anything else as it is."""
        dtype = np.dtype(dtype)
        return self.float_dtype if dtype.kind == "f" else dtype

    def entry_key(self, key: str, dtype) -> str:
        """The key of ``key``'s entry when stored as ``dtype``: float32 entries have their own
        (``key`` hashed with the dtype), so a float16 entry is never read for them."""
        dtype = self.entry_dtype(dtype)
        if dtype.kind == "f" and dtype != np.float16:
            return hashlib.sha256(f"{key}:{dtype.str}".encode()).hexdigest()
        return key

    def get_or_compute(self, key: str, compute: Callable[[], np.ndarray],
                       dtype=np.float16) -> tuple[np.ndarray, bool]:
        """(array, computed): the cached entry, or ``compute()`` stored as ``dtype`` (kept in
        float32 when float16 would overflow). A floating ``dtype`` is replaced by the cache's
        ``float_dtype``; an entry stored as float32 has its own key (``key`` hashed with the
        dtype), so a float16 entry (stored under ``key`` itself) is never read for it."""
        key, dtype = self.entry_key(key, dtype), self.entry_dtype(dtype)
        array = self.get(key)
        if array is not None:
            return array, False
        value = np.asarray(compute())
        with np.errstate(over="ignore"):
            stored = value.astype(dtype)
        if stored.dtype.kind == "f" and not np.isfinite(stored).all() \
                and np.isfinite(value).all():
            stored = value.astype(np.float32)
        self.put(key, stored)
        return stored, True


def _encode(array: np.ndarray) -> bytes:
    payload = array.tobytes()
    header = json.dumps({"dtype": array.dtype.str, "shape": list(array.shape),
                         "nbytes": len(payload), "crc32": zlib.crc32(payload)},
                        sort_keys=True).encode("utf-8")
    return MAGIC + struct.pack("<Q", len(header)) + header + payload


def _decode(data: bytes) -> np.ndarray | None:
    try:
        if not data.startswith(MAGIC):
            return None
        start = len(MAGIC)
        (hlen,) = struct.unpack("<Q", data[start:start + 8])
        header = json.loads(data[start + 8:start + 8 + hlen].decode("utf-8"))
        payload = memoryview(data)[start + 8 + hlen:]
        if len(payload) != header["nbytes"] or zlib.crc32(payload) != header["crc32"]:
            return None
        dtype = np.dtype(header["dtype"])
        if dtype.hasobject:
            return None
        shape = tuple(int(s) for s in header["shape"])
        if int(np.prod(shape)) * dtype.itemsize != len(payload):
            return None
        return np.frombuffer(payload, dtype=dtype).reshape(shape)
    except (ValueError, KeyError, TypeError, struct.error, UnicodeDecodeError):
        return None
