"""``--frames START:STOP``: the frame range every sequence command takes (STOP exclusive)."""
from __future__ import annotations

from ..errors import ConfigError


def parse_frames(value: str | None) -> tuple[int | None, int | None]:
    """'START:STOP' (either may be empty; STOP exclusive) -> (start, stop)."""
    if value is None or value in ("", ":"):
        return None, None
    parts = value.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        start = int(parts[0]) if parts[0].strip() else None
        stop = int(parts[1]) if parts[1].strip() else None
    except ValueError:
        raise ConfigError(where="--frames", expected="START:STOP (e.g. 0:100, 50:, :200)",
                          found=repr(value), fix="give two integers separated by ':'") from None
    if (start is not None and start < 0) or (stop is not None and stop < 0) or (
            start is not None and stop is not None and stop <= start):
        raise ConfigError(where="--frames", expected="0 <= START < STOP", found=repr(value),
                          fix="give a non-empty range of frame indices")
    return start, stop
