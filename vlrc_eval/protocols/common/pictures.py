"""Which frames ``--save-vis`` draws (``--vis-frames``) and drawing them off the main loop.

``--vis-frames N`` draws N evenly spaced target frames of each sequence (the first and the last
among them), ``--vis-frames 3,40,99`` those frames (a list needs a comma: ``--vis-frames 7,``
is frame 7 alone), ``--vis-frames all`` every target frame. The default is
:data:`DEFAULT_VIS_FRAMES` frames: one picture a frame costs about a second, so drawing every
frame of a long sequence costs more than evaluating it.

:class:`PictureQueue` draws on one worker thread while the evaluation goes on (matplotlib's
Agg canvases are used by that thread alone) and records the seconds spent drawing, which the
commands report as ``stats.seconds_pictures``.
"""
from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Callable, Sequence

from ...errors import ConfigError

DEFAULT_VIS_FRAMES = 5
VIS_FRAMES_HELP = (f"With --save-vis: N evenly spaced target frames a sequence (default "
                   f"{DEFAULT_VIS_FRAMES}), a comma-separated list of frame numbers (7, for one "
                   "frame) or 'all'.")


def parse_vis_frames(value) -> int | tuple[int, ...] | str:
    """``"5"`` -> 5 frames; ``"3,40"`` / ``"7,"`` / a list -> those frame numbers; ``"all"``;
    None -> DEFAULT_VIS_FRAMES."""
    if value is None:
        return DEFAULT_VIS_FRAMES
    if isinstance(value, int) and not isinstance(value, bool):
        text = str(value)
    elif isinstance(value, (list, tuple)):
        text = ",".join(str(v) for v in value) + ","
    else:
        text = str(value).strip()
    if text == "all":
        return "all"
    try:
        if "," in text:
            frames = tuple(int(x) for x in text.split(",") if x.strip())
            if frames and min(frames) >= 0:
                return frames
        elif int(text) >= 1:
            return int(text)
    except ValueError:
        pass
    raise ConfigError(where="--vis-frames", expected="a count N >= 1, frame numbers such as "
                      "3,40,99 (7, for one frame) or all", found=repr(value),
                      fix="e.g. --vis-frames 5")


def pick_frames(targets: Sequence[int], spec) -> list[int]:
    """The target frames to draw, in order. targets: the evaluated frames of one sequence."""
    targets = list(targets)
    if spec == "all":
        return targets
    if isinstance(spec, tuple):
        wanted = set(spec)
        return [t for t in targets if _number(t) in wanted]
    n = int(spec)
    if n >= len(targets):
        return targets
    if n == 1:
        return [targets[len(targets) // 2]]
    idx = sorted({round(i * (len(targets) - 1) / (n - 1)) for i in range(n)})
    return [targets[i] for i in idx]


def _number(frame) -> int | None:
    """A frame key as its number (an int, or a name such as "000012"); None otherwise."""
    try:
        return int(frame)
    except (TypeError, ValueError):
        return None


class PictureQueue:
    """Draw pictures on one worker thread; ``close()`` waits for them and re-raises the first
    error. ``seconds`` is the drawing time (the worker's wall time inside the calls)."""

    def __init__(self, max_pending: int = 4) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="vlrc-pictures")
        self._pending: list[Future] = []
        self._max_pending = max_pending
        self.seconds = 0.0
        self.count = 0

    def _timed(self, fn: Callable, args, kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - t0
            self.count += 1

    def submit(self, fn: Callable, *args, **kwargs) -> None:
        """Queue one picture; waits when ``max_pending`` are queued (their inputs stay in
        memory until drawn)."""
        self._pending = [f for f in self._pending if not f.done() or f.exception()]
        for f in self._pending:
            if f.done():
                f.result()  # raise the drawing error now
        while len(self._pending) >= self._max_pending:
            self._pending.pop(0).result()
        self._pending.append(self._pool.submit(self._timed, fn, args, kwargs))

    def close(self) -> None:
        try:
            for f in self._pending:
                f.result()
        finally:
            self._pending = []
            self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> "PictureQueue":
        return self

    def __exit__(self, *exc) -> None:
        if exc[0] is None:
            self.close()
        else:  # the evaluation failed: stop drawing, keep its error
            self._pool.shutdown(wait=True, cancel_futures=True)
