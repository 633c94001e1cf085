"""``--frames START:STOP``: the frame range every sequence command takes (STOP exclusive)."""
from __future__ import annotations

from ...errors import ConfigError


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


def plan_frames(lengths: dict[str, int], frames: str | None, stride: int,
                shard: tuple[int, int]) -> dict[str, list[int]]:
    """Frames per sequence (``lengths``: sequence -> N, in order) after ``--frames
    START:STOP``, the stride and ``--shard I/N``: frames are dealt round-robin over
    (sequence, frame) in order, so shards are disjoint and together the whole plan."""
    start, stop = parse_frames(frames)
    index, count = shard
    plan, k = {}, 0
    for seq, n in lengths.items():
        mine = []
        for f in range(start or 0, min(stop if stop is not None else n, n), stride):
            if k % count == index:
                mine.append(f)
            k += 1
        plan[seq] = mine
    return plan
