"""The exact median of values that arrive in parts, in bounded memory. Numpy only.

``np.median(np.concatenate(parts))`` holds every value at once (every valid pixel of a
sequence for ``depth --align-scope sequence``: ~5 GB for 1,000 dense 640 x 480 frames).
:class:`StreamMedian` gives the same number, bit for bit, holding at most ``budget`` values:
the caller feeds the same parts, in any order, once per pass, until :attr:`done`.

- Pass 1 counts the values and keeps them while there are at most ``budget``: then the
  median is ``np.median`` of those (one pass, as before). Otherwise it keeps a histogram of
  the first 20 bits of an order-preserving 64-bit key of each float64 value (sign, exponent
  and 8 mantissa bits: 1,048,576 bins, each a 1/256 step of an octave).
- Each further pass looks only at the bin that holds the middle rank(s): it collects that
  bin's values when they fit in ``budget`` (the median is then selected among them) or takes
  a histogram of the key's next 16 bits inside the bin. After 64 bits a bin is one value.

Memory: at most ``budget`` values (twice that when the two middle ranks of an even count
fall in different bins) and the histogram (8 MiB). So a sequence of up to ``budget`` values
takes one pass; a larger one usually two (three when one bin of 1/256 octave holds more than
``budget`` values), at most five. Even counts give the mean of the two middle values as ``np.median`` does (``(a + b) / 2``); any NaN gives
NaN, as ``np.median`` does.
"""
from __future__ import annotations

import numpy as np

DEFAULT_BUDGET = 1 << 22  # values held at most (32 MiB of float64)
_LEVELS = (20, 16, 16, 12)  # key bits resolved by each histogram pass (sum 64)
_SIGN = np.uint64(1 << 63)
_BATCH = 1 << 20  # bin numbers counted per np.bincount


def order_key(values: np.ndarray) -> np.ndarray:
    """(N,) uint64 keys ordered as the float64 values are (-0.0 just below +0.0).

    values: (N,) float64, no NaN."""
    bits = np.ascontiguousarray(values, dtype=np.float64).view(np.uint64)
    negative = (bits & _SIGN) != 0
    return np.where(negative, ~bits, bits | _SIGN)


def key_value(key: int) -> float:
    """The float64 whose :func:`order_key` is ``key``."""
    key = np.uint64(key)
    bits = (key & ~_SIGN) if key & _SIGN else ~key
    return float(np.array([bits], dtype=np.uint64).view(np.float64)[0])


class _Histogram:
    """Counts of bin numbers, added in batches (one ``np.bincount`` per ``batch`` values, not
    one per part: a bincount over a million bins costs as much as a few million values)."""

    def __init__(self, bins: int, batch: int):
        self.bins, self.batch = int(bins), int(batch)
        self._counts = np.zeros(self.bins, np.int64)
        self._pending: list[np.ndarray] = []
        self._n = 0

    def add(self, bins: np.ndarray) -> None:
        self._pending.append(bins)
        self._n += bins.size
        if self._n >= self.batch:
            self._flush()

    def _flush(self) -> None:
        if self._pending:
            self._counts += np.bincount(np.concatenate(self._pending).astype(np.intp),
                                        minlength=self.bins)
        self._pending, self._n = [], 0

    def counts(self) -> np.ndarray:
        self._flush()
        return self._counts


class _Rank:
    """The search for the value of one 0-based rank: the key prefix found so far."""

    def __init__(self, rank: int):
        self.rank = int(rank)  # rank inside the current bin
        self.prefix = 0  # the bin's key prefix
        self.bits = 0  # bits of the key the prefix fixes
        self.bin_count = 0  # values in the bin
        self.value: float | None = None
        self.collect = False  # this pass collects the bin's values
        self.parts: list[np.ndarray] = []
        self.hist: _Histogram | None = None

    def in_bin(self, keys: np.ndarray) -> np.ndarray:
        return (keys >> np.uint64(64 - self.bits)) == np.uint64(self.prefix)

    def narrow(self, hist: np.ndarray, width: int) -> None:
        """Move into the sub-bin of ``hist`` (counts over the next ``width`` bits) holding
        the rank."""
        cum = np.cumsum(hist)
        b = int(np.searchsorted(cum, self.rank, side="right"))
        self.rank -= int(cum[b - 1]) if b else 0
        self.bin_count = int(hist[b])
        self.prefix = (self.prefix << width) | b
        self.bits += width
        if self.bits == 64:
            self.value = key_value(self.prefix)


class StreamMedian:
    """Exact ``np.median`` of every value passed to :meth:`add`, in passes (module docstring).

    Use::

        med = StreamMedian()
        while not med.done:
            med.start_pass()
            for part in parts:   # the same parts every pass, any order
                med.add(part)
            med.finish_pass()
        value = med.median       # None when there was no value

    budget: values held at most by each of the (one or two) middle ranks; None for
    ``DEFAULT_BUDGET``.
    """

    def __init__(self, budget: int | None = None):
        self.budget = max(2, int(DEFAULT_BUDGET if budget is None else budget))
        self.passes = 0
        self.done = False
        self.median: float | None = None
        self._n = 0
        self._nan = False
        self._held: list[np.ndarray] | None = []
        self._held_n = 0
        self._hist: _Histogram | None = None
        self._ranks: list[_Rank] = []

    def start_pass(self) -> None:
        if self.done:
            raise RuntimeError("the median is known: no pass is needed")
        for r in self._ranks:
            if r.value is None:
                r.collect = r.bin_count <= self.budget
                r.parts = []
                r.hist = None if r.collect else _Histogram(1 << self._width(r), _BATCH)

    def _width(self, r: _Rank) -> int:
        return _LEVELS[_LEVELS_INDEX[r.bits]]

    def add(self, values: np.ndarray) -> None:
        """values: (M,) float, one part (any M, cast to float64)."""
        v = np.asarray(values, dtype=np.float64).reshape(-1)
        if not v.size:
            return
        if self.passes == 0:
            self._first_pass(v)
            return
        keys = order_key(v)
        for r in self._ranks:
            if r.value is not None:
                continue
            inside = r.in_bin(keys)
            if r.collect:
                r.parts.append(v[inside])
            else:
                width = self._width(r)
                sub = (keys[inside] >> np.uint64(64 - r.bits - width)) & np.uint64(
                    (1 << width) - 1)
                r.hist.add(sub.astype(np.uint32))

    def _first_pass(self, v: np.ndarray) -> None:
        self._n += v.size
        nan = np.isnan(v)
        if nan.any():
            self._nan = True
            v = v[~nan]
        if self._held is not None:
            if self._held_n + v.size <= self.budget:
                self._held.append(v.copy())
                self._held_n += v.size
                return
            held, self._held = self._held, None  # over budget: histogram from here on
            for part in held:
                self._histogram(part)
        self._histogram(v)

    def _histogram(self, v: np.ndarray) -> None:
        if self._hist is None:
            self._hist = _Histogram(1 << _LEVELS[0], _BATCH)
        if v.size:
            self._hist.add((order_key(v) >> np.uint64(64 - _LEVELS[0])).astype(np.uint32))

    def finish_pass(self) -> None:
        first = self.passes == 0
        self.passes += 1
        if first:
            if self._n == 0:
                self.done, self.median = True, None
                return
            if self._nan:
                self.done, self.median = True, float("nan")
                return
            if self._held is not None:
                self.median = float(np.median(np.concatenate(self._held)))
                self.done, self._held = True, None
                return
            n = self._n
            self._ranks = [_Rank((n - 1) // 2)] + ([_Rank(n // 2)] if n % 2 == 0 else [])
            for r in self._ranks:
                r.narrow(self._hist.counts(), _LEVELS[0])
            self._hist = None
        else:
            for r in self._ranks:
                if r.value is not None:
                    continue
                if r.collect:
                    part = np.concatenate(r.parts) if r.parts else np.zeros(0)
                    r.value = float(np.partition(part, r.rank)[r.rank])
                    r.parts = []
                else:
                    r.narrow(r.hist.counts(), self._width(r))
                    r.hist = None
        if all(r.value is not None for r in self._ranks):
            values = [r.value for r in self._ranks]
            self.median = values[0] if len(values) == 1 else (values[0] + values[1]) / 2
            self.done = True


_LEVELS_INDEX = {sum(_LEVELS[:i]): i for i in range(len(_LEVELS))}
