"""Plain option values -> the fields of a protocol's Job, for both front ends.

The CLI (click) and the Python API (keywords) hand a protocol's ``job_from_options`` the same
plain values: strings or Paths for files, ``"I/N"`` for a shard, ``"WxH"`` for a size,
``"00,08"`` or a list for sequences. These readers turn them into Job fields and refuse what
does not parse with a ``ConfigError`` naming the option and the fix.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Iterable, Sequence

from ...errors import ConfigError


def as_path(value: str | Path | None) -> Path | None:
    """A path option (None stays None)."""
    return None if value is None else Path(value)


def parse_shard(value: str | Sequence[int] | None) -> tuple[int, int]:
    """``"I/N"`` (or (I, N)) -> (I, N) with 0 <= I < N; None -> (0, 1) (the whole run)."""
    if value is None:
        return 0, 1
    try:
        if isinstance(value, str):
            index, count = (int(x) for x in value.split("/"))
        else:
            index, count = (int(x) for x in value)
    except (TypeError, ValueError):
        raise ConfigError(where="--shard", expected="I/N such as 0/4", found=repr(value),
                          fix="give the shard index and the shard count") from None
    if count < 1 or not 0 <= index < count:
        raise ConfigError(where="--shard", expected="I/N with 0 <= I < N", found=repr(value),
                          fix="count shards from 0, e.g. 0/4 .. 3/4")
    return index, count


def parse_size(text: str | Sequence[int] | None, where: str,
               fix: str = "give the image size as WxH") -> tuple[int, int] | None:
    """``"1242x375"`` (or (W, H)) -> (W, H) pixels; None stays None."""
    if text is None:
        return None
    if not isinstance(text, str):
        text = "x".join(str(v) for v in text)
    match = re.fullmatch(r"\s*(\d+)\s*[xX,]\s*(\d+)\s*", text)
    if not match or int(match.group(1)) <= 0 or int(match.group(2)) <= 0:
        raise ConfigError(where=f"{where} {text}", expected="WIDTHxHEIGHT in pixels, "
                          "e.g. 1242x375", found=repr(text), fix=fix)
    return int(match.group(1)), int(match.group(2))


def parse_sequences(values: str | Iterable[str] | None) -> tuple[str, ...] | None:
    """``"00,08"``, ``["00", "08"]`` or ``["00,08"]`` -> ("00", "08"); nothing -> None
    (every sequence)."""
    if values is None:
        return None
    if isinstance(values, str):
        values = [values]
    names = [n for v in values for n in str(v).replace(",", " ").split()]
    return tuple(names) or None


def check_choice(where: str, value, allowed: Sequence[str]):
    """``value`` when it is one of ``allowed`` (or None), else a ConfigError."""
    if value is not None and value not in allowed:
        raise ConfigError(where=where, expected=f"one of {', '.join(allowed)}",
                          found=repr(value), fix="pick a listed value")
    return value
