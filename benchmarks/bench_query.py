"""``vlrc-eval query`` memory and time for one KITTI-sized frame with 512-dim embeddings.

The synthetic street at 1241 x 376 (``vlrc_eval.synth``, 10 frames), a CLIP-like embeddings
model (16 x 16 average pool, then a random 1x1 conv to 512 channels: features at
1/16 of the image), 19 text rows of 512 dims; one target frame (``--frames 5:6``), window 10,
every pixel of the depth grid (``--pixel-stride 1``: ~466k pixels), ``depth`` visibility.

    python benchmarks/bench_query.py [--frames 5:6] [--repeats 1]

Side by side in one process (each in a fresh child process for the peak RSS):
- ``before``: the fusion as it was (``lift_window`` over all pixels of the frame at once, then
  one sparse sum over voxels), the (pixels, 512) fused features held at once;
- ``after``: the library (``protocols.query.fuse_frame``: chunks of pixels).
Prints the peak traced memory (tracemalloc) and peak RSS of the whole run (model runs cached
by a warm-up run), the seconds, and checks both give the same cloud scores.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from _memory import peak_rss_mib  # noqa: E402

DIM = 512
POOL = 16


def make_street(root: Path) -> dict:
    from _seg_scenes import make_conv_model
    from vlrc_eval.protocols.synth import SynthConfig, SynthJob
    from vlrc_eval.protocols.synth import run as synth

    synth(SynthJob(root, SynthConfig(frames=10, width=1241, height=376, lidar_azimuth=64)))
    rng = np.random.default_rng(0)
    weights = rng.standard_normal((DIM, 3)).astype(np.float32)
    bias = rng.standard_normal(DIM).astype(np.float32)
    model = make_conv_model(root / "clip512.onnx", out_channels=DIM, weights=weights, bias=bias,
                            pool=POOL, sidecar={"output": "embeddings", "mean": [0.0] * 3,
                                                "std": [1.0] * 3, "input_size": None})
    prompts = np.array(["car", "road", "building"])
    np.savez(root / "text512.npz", prompts=prompts,
             embeddings=rng.standard_normal((len(prompts), DIM)).astype(np.float32))
    return {"kitti": root, "model": model, "text": root / "text512.npz"}


def before(query) -> None:
    """The fusion before chunking (query.run's pass 2 as of commit 36caf7f): every pixel of
    a frame lifted at once, all voxels' sums in one array."""
    from vlrc_eval.geometry.lifting import lift_window
    from vlrc_eval.kernels.threaded import threaded_rows_sum
    from vlrc_eval.protocols.query.voxels import scatter_sum

    def fuse_frame(uv, voxel, target, views, features, config, sums):
        res = lift_window(uv, target, views, features, config.visibility, config.depth_ratio,
                          "mean-logits", rows_sum=threaded_rows_sum)
        sums += scatter_sum(voxel, res.scores, sums.shape[0])

    query.fuse_frame = fuse_frame
    query.VOXEL_SUMS_BYTES = 1 << 62


def one_run(root: Path, which: str, frames: str, out: Path) -> dict:
    import tracemalloc

    from vlrc_eval.protocols import query
    from vlrc_eval.protocols.query import QueryConfig, QueryJob, run

    if which == "before":
        before(query)
    job = QueryJob(kitti=root, sequence="00", pred=root / "gt", model=root / "clip512.onnx",
                   out=out, text_embeddings=root / "text512.npz", cache=root / "cache",
                   pictures=False, config=QueryConfig(queries=("car", "road"), frames=frames,
                                                      stride=1, visibility="depth"))
    tracemalloc.start()
    t0 = time.perf_counter()
    result = run(job)
    seconds = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1] / 2 ** 20
    tracemalloc.stop()
    rss = peak_rss_mib()
    return {"which": which, "traced_mib": peak, "rss_mib": rss, "seconds": seconds,
            "n_pixels": result.metrics["n_pixels"], "n_points": result.metrics["n_points"],
            "model_runs": result.stats["model_runs"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", default="5:6")
    ap.add_argument("--child", nargs=3, metavar=("ROOT", "WHICH", "OUT"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        root, which, out = args.child
        print(json.dumps(one_run(Path(root), which, args.frames, Path(out))))
        return
    print(f"load average at the start: {open('/proc/loadavg').read().split()[:3]}; "
          f"{os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        make_street(tmp / "street")
        print(f"generated the 1241x376 street in {time.perf_counter() - t0:.0f} s")
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        runs = {}
        for which in ("warm-up", "before", "after"):
            kind = "after" if which == "warm-up" else which
            out = subprocess.run([sys.executable, __file__, "--frames", args.frames, "--child",
                                  str(tmp / "street"), kind, str(tmp / which)], env=env,
                                 capture_output=True, text=True, check=True)
            runs[which] = json.loads(out.stdout.strip().splitlines()[-1])
        before = np.load(tmp / "before" / "cloud.npz")["scores"]
        after = np.load(tmp / "after" / "cloud.npz")["scores"]
        diff = float(np.abs(before - after).max())
        assert diff <= 1e-6, diff
        b, a = runs["before"], runs["after"]
        assert a["model_runs"] == b["model_runs"] == 0
        print(f"one frame ({args.frames}), {a['n_pixels']} pixels lifted, {a['n_points']} "
              f"voxels, {DIM}-dim features at 1/{POOL}, depth visibility:")
        for r in (b, a):
            print(f"  {r['which']:6s}: peak traced {r['traced_mib']:6.0f} MiB, peak RSS "
                  f"{r['rss_mib']:6.0f} MiB, {r['seconds']:.1f} s")
        print(f"  max |score after - score before| = {diff:.1e}")


if __name__ == "__main__":
    main()
