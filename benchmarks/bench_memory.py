"""Memory against sequence length: peak traced memory (tracemalloc) and peak RSS of
``depth --align-scope sequence``, ``kitti-seg`` and ``consistency`` on sequences of 100 and
1,000 frames (small frames, so that 1,000 of them generate in minutes), each run in a fresh
child process.

    python benchmarks/bench_memory.py [--frames 100,1000] [--commands depth,kitti-seg,consistency]

- depth: dense 96 x 320 GT and predictions (``.npy`` per frame), ``--preset kitti
  --align-scope sequence`` (median scaling over the whole sequence); also ``before``, the
  alignment as it was (every valid pixel of the sequence concatenated, then ``np.median``).
- kitti-seg and consistency: the synthetic street (``vlrc_eval.synth``) at 208 x 64 with its
  GT dump and its CLIP-like model (warm cache: a first run fills it); consistency with
  ``--photometric`` and ``--pairs adjacent`` (the window holds 10 frames either way).
Prints one line per (command, frames): MiB traced at the peak, MiB peak RSS, seconds. What a
result keeps per frame (its per-frame rows) grows with the frames by design; everything else
must not. The ``query`` figure (one KITTI-sized frame at D = 512) is benchmarks/bench_query.py.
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


def make_depth(root: Path, n: int) -> None:
    from _depth_data import make_frames, write_npy

    gts, preds = make_frames(n=n, h=96, w=320, seed=1, sparse=1.0)
    write_npy(root / "gt" / "seq", gts)
    write_npy(root / "pred" / "seq", preds)


STREET_HW = (64, 208)  # small frames: 1,000 of them generate in minutes


def make_street(root: Path, n: int) -> None:
    from vlrc_eval.protocols.synth import SynthConfig, SynthJob
    from vlrc_eval.protocols.synth import run as synth

    synth(SynthJob(root, SynthConfig(frames=n, width=STREET_HW[1], height=STREET_HW[0],
                                     lidar_azimuth=256)))


def old_sequence_alignment(gt_seq, pred_seq, frames, config):
    """depth's sequence alignment before StreamMedian (commit 36caf7f): concatenates."""
    from vlrc_eval.metrics import depth as dm
    from vlrc_eval.protocols.depth import _finite, _load_pair, _valid_mask

    gts, preds = [], []
    stats = {k: 0.0 for k in ("n", "p", "g", "pp", "pg")}
    for g_key, p_key in frames:
        gt, pred = _load_pair(gt_seq, pred_seq, g_key, p_key, config)
        mask = _valid_mask(gt, config)
        g, p = gt[mask].astype(np.float64), pred[mask]
        if config.align == "median":
            gts.append(g)
            preds.append(p)
        else:
            for k, v in dm.lsq_scale_stats(g, _finite(p)).items():
                stats[k] += v
    if config.align == "median":
        if not gts or sum(len(g) for g in gts) == 0:
            return 1.0, 0.0
        return dm.median_scale(np.concatenate(gts), np.concatenate(preds)), 0.0
    return dm.lsq_solve(stats, shift=config.align == "scale-shift")


def child(command: str, root: Path, variant: str) -> dict:
    import tracemalloc

    tracemalloc.start()
    t0 = time.perf_counter()
    if command == "depth":
        from vlrc_eval.protocols import depth

        if variant == "before":
            depth.sequence_alignment = old_sequence_alignment
        cfg = depth.DepthConfig.from_preset("kitti", align_scope="sequence")
        result = depth.run(depth.DepthJob(root / "gt", root / "pred", cfg))
        summary = {"abs_rel": result.metrics["abs_rel"],
                   "scale": result.state["sequences"]["seq"]["scale"]}
    elif command == "kitti-seg":
        from vlrc_eval.protocols.kitti_seg import KittiSegConfig, KittiSegJob, run

        result = run(KittiSegJob(kitti=root, pred=root / "gt",
                                 model=root / "models" / "synth_clip.onnx",
                                 text_embeddings=root / "models" / "synth_clip_text.npz",
                                 labels=root / "labels", cache=root / "cache",
                                 config=KittiSegConfig()))
        summary = {"miou": result.metrics["miou"], "model_runs": result.stats["model_runs"]}
    else:
        from vlrc_eval.protocols.consistency import ConsistencyConfig, ConsistencyJob, run

        result = run(ConsistencyJob(kitti=root, pred=root / "gt",
                                    model=root / "models" / "synth_clip.onnx",
                                    cache=root / "cache",
                                    config=ConsistencyConfig(photometric=True,
                                                             pairs="adjacent")))
        summary = {"vlrc": result.metrics["vlrc"], "photometric": result.metrics["photometric"]}
    seconds = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1] / 2 ** 20
    tracemalloc.stop()
    rss = peak_rss_mib()
    return {"traced_mib": peak, "rss_mib": rss, "seconds": seconds, **summary}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", default="100,1000")
    ap.add_argument("--commands", default="depth,kitti-seg,consistency")
    ap.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(args.child[0], Path(args.child[1]), args.child[2])))
        return
    print(f"load average at the start: {open('/proc/loadavg').read().split()[:3]}; "
          f"{os.cpu_count()} cores")
    env = dict(os.environ, PYTHONPATH=str(ROOT), VLRC_EVAL_THREADS="1")

    def measure(command, root, variant="after"):
        out = subprocess.run([sys.executable, __file__, "--child", command, str(root), variant],
                             env=env, capture_output=True, text=True, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])

    commands = args.commands.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(x) for x in args.frames.split(",")):
            if "depth" in commands:
                root = Path(tmp) / f"depth-{n}"
                make_depth(root, n)
                for variant in ("before", "after"):
                    r = measure("depth", root, variant)
                    print(f"depth --align-scope sequence, {n:5d} frames of 96x320 dense "
                          f"({variant:6s}): traced {r['traced_mib']:7.1f} MiB, RSS "
                          f"{r['rss_mib']:6.0f} MiB, {r['seconds']:6.1f} s, scale "
                          f"{r['scale']!r}", flush=True)
            street = Path(tmp) / f"street-{n}"
            if {"kitti-seg", "consistency"} & set(commands):
                t0 = time.perf_counter()
                make_street(street, n)
                print(f"(generated a {n}-frame {STREET_HW[1]}x{STREET_HW[0]} street in {time.perf_counter() - t0:.0f}"
                      " s)", flush=True)
            for command in ("kitti-seg", "consistency"):
                if command not in commands:
                    continue
                measure(command, street)  # fills the model cache
                r = measure(command, street)
                extra = {k: v for k, v in r.items()
                         if k not in ("traced_mib", "rss_mib", "seconds")}
                print(f"{command}, {n:5d} frames of {STREET_HW[1]}x{STREET_HW[0]} (warm cache): traced "
                      f"{r['traced_mib']:7.1f} MiB, RSS {r['rss_mib']:6.0f} MiB, "
                      f"{r['seconds']:6.1f} s, {extra}", flush=True)


if __name__ == "__main__":
    main()
