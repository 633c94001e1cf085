"""Bounded, ordered parallel map for per-frame work (decoding files, numpy math).

OpenCV's decoders and numpy's large operations release the GIL, so a couple of threads keep
both cores busy. At most ``ahead`` results are in flight, so memory does not grow with the
sequence length; results come back in input order, so outputs are deterministic.
"""
from __future__ import annotations

from collections import deque
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Iterable, Iterator, TypeVar

from .. import _threads

T = TypeVar("T")
R = TypeVar("R")


def default_workers() -> int:
    """``VLRC_EVAL_THREADS`` if set, else the CPU count, at most 4 (``vlrc_eval._threads``)."""
    return _threads.requested() or max(1, min(4, _threads.cpu_count()))


def ordered_map(fn: Callable[[T], R], items: Iterable[T], workers: int | None = None,
                ahead: int = 8) -> Iterator[R]:
    """Yield ``fn(item)`` for each item, in order, computing up to ``ahead`` concurrently."""
    workers = default_workers() if workers is None else workers
    if workers <= 1:
        for item in items:
            yield fn(item)
        return
    with ThreadPoolExecutor(max_workers=workers) as pool:
        pending: deque = deque()
        try:
            for item in items:
                pending.append(pool.submit(fn, item))
                if len(pending) >= ahead:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
        finally:
            for future in pending:
                future.cancel()
