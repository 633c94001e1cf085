"""The fixed cost of one process: what a kitti-seg run spends before and around its first frame.

A synthetic street (``vlrc-eval synth``, 12 frames of 320x96, its colour model and label folder)
is evaluated once to fill a cache; then, in fresh processes, ``vlrc-eval --help`` (the CLI's
import), ``python -c "import onnx"`` (what opening a model used to import), and ``kitti-seg``
on one target frame with the warm cache (every network output is read from the cache, so what
remains is the interpreter, the imports, opening the model, loading the compiled kernels,
reading one frame and writing the result). Prints the median wall time of ``--repeats`` runs
of each, the load (/proc/loadavg) and the cores.

    python benchmarks/bench_startup.py [--repeats 5]
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def loadavg() -> str:
    try:
        return Path("/proc/loadavg").read_text().strip()
    except OSError:
        return "unknown"


def timed(args: list[str], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run(args, check=True, capture_output=True)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    py = [sys.executable]
    with tempfile.TemporaryDirectory() as tmp:
        st = Path(tmp) / "street"
        subprocess.run(py + ["-m", "vlrc_eval", "synth", str(st), "--n-frames", "12",
                             "--width", "320", "--height", "96"], check=True,
                       capture_output=True)
        seg = py + ["-m", "vlrc_eval", "kitti-seg", "--kitti", str(st), "--pred",
                    str(st / "gt"), "--labels", str(st / "labels"), "--model",
                    str(st / "models" / "synth_clip.onnx"), "--text-embeddings",
                    str(st / "models" / "synth_clip_text.npz"), "--cache",
                    str(Path(tmp) / "cache"), "-q", "--format", "json"]
        subprocess.run(seg, check=True, capture_output=True)  # fills the cache
        print(f"load before: {loadavg()}  cores: {os.cpu_count()}")
        rows = [("vlrc-eval --help", timed(py + ["-m", "vlrc_eval", "--help"], args.repeats)),
                ("import onnx", timed(py + ["-c", "import onnx"], args.repeats)),
                ("kitti-seg, 1 frame, warm cache",
                 timed(seg + ["--frames", "5:6"], args.repeats))]
    for name, seconds in rows:
        print(f"{name:32s} {seconds:6.2f} s (median of {args.repeats})")
    print(f"load after: {loadavg()}")


if __name__ == "__main__":
    main()
