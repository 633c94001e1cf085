"""Content fingerprints of what an evaluation read, recorded in ``inputs`` so that ``merge``
refuses shards of different datasets or predictions (docs/reproducibility.md).

A fingerprint is the sha256 of a sequence's small files in full and of samples of its large
ones (the first and last frame), so that every shard computes it cheaply and identically: two
datasets or two prediction dumps that differ anywhere a shard could notice in its small
files, frame list or end frames get different fingerprints. It is not a digest of every byte
(that would read the whole dataset in every shard); the caches are keyed by full content.
"""
from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Iterable

import numpy as np

WHOLE_FILE = 4 << 20  # files up to 4 MiB are hashed whole; larger ones by size, head and tail
SAMPLE = 1 << 20


def hash_file(h, path: Path) -> None:
    """Feed ``path``'s name, size and content (or head and tail when large) into ``h``."""
    path = Path(path)
    size = path.stat().st_size
    h.update(f"{path.name}\0{size}\0".encode())
    with open(path, "rb") as handle:
        if size <= WHOLE_FILE:
            h.update(handle.read())
        else:
            h.update(handle.read(SAMPLE))
            handle.seek(size - SAMPLE)
            h.update(handle.read(SAMPLE))


def hash_array(h, array: np.ndarray) -> None:
    """Feed an array's dtype, shape and bytes into ``h``."""
    array = np.ascontiguousarray(array)
    h.update(f"{array.dtype.str}{array.shape}\0".encode())
    h.update(array.tobytes())


def files_fingerprint(paths: Iterable[Path | None]) -> str:
    """sha256 over the files (None and missing paths recorded as absent)."""
    h = hashlib.sha256()
    for path in paths:
        if path is None or not Path(path).is_file():
            h.update(b"-\0")
        else:
            hash_file(h, Path(path))
    return h.hexdigest()
