"""seg3d speed: per-point semantic scoring of ScanNet-sized scenes against the script's loops.

Synthetic ScanNet-sized scenes (benchmarks/_bench3d_scenes.py, ~160k vertices, ScanNet20 ids),
predictions with 30 % of the vertices relabelled, in memory:

    python benchmarks/bench_seg3d.py [--scenes 40] [--plain-scenes 1] [--repeats 3]
                                     [--benchmark scannet20|scannet200]

Prints, in one run (medians over repeats): seconds per scene of the toolkit (the benchmark's
id -> class look-up, one bincount into the (C + 1)^2 confusion, metrics/seg3d.py), of a
vectorised numpy version (one bincount over the raw ids into the script's (max_id + 1)^2
confusion, ``get_iou`` per class), and of a plain port of ``evaluate_semantic_label.py``'s
per-vertex loop (tests/_scannet_reference.py) on ``--plain-scenes``; the ratios; and that the
per-class IoUs agree to 1e-12.
"""
from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import _scannet_reference as ref  # noqa: E402
from _bench3d_scenes import scannet_scenes, timed  # noqa: E402
from vlrc_eval.metrics.seg3d import semantic_scores  # noqa: E402
from vlrc_eval.protocols.common.bench3d import benchmark  # noqa: E402
from vlrc_eval.protocols.seg3d import score_scene  # noqa: E402
from vlrc_eval.io.scannet3d import PointPrediction  # noqa: E402
from vlrc_eval.synth.room import noisy_labels  # noqa: E402


def toolkit(pairs, bench):
    C = len(bench.classes)
    cm = np.zeros((C + 1, C + 1), dtype=np.int64)
    for gt, pred in pairs:
        cm += score_scene(bench, gt, PointPrediction(path="bench", labels=pred), None, "bench")
    return [r["iou"] for r in semantic_scores(cm, bench.classes)[1]]


def vectorised(pairs, bench):
    ids = np.asarray(bench.ids)
    n = int(ids.max()) + 1
    cm = np.zeros((n, n), dtype=np.int64)
    for gt, pred in pairs:
        keep = np.isin(gt, ids)
        cm += np.bincount(gt[keep] * n + pred[keep], minlength=n * n).reshape(n, n)
    out = []
    for i in ids:
        tp = cm[i, i]
        denom = cm[i, :].sum() + cm[ids, i].sum() - tp
        out.append(float(tp / denom) if denom else None)
    return out


def plain(pairs, bench):
    ious, _, _ = ref.scannet_semantic([(p, g) for g, p in pairs], bench.ids)
    return [None if np.isnan(ious[i]) else ious[i] for i in bench.ids]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=40)
    ap.add_argument("--plain-scenes", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--benchmark", default="scannet20", choices=("scannet20", "scannet200"))
    args = ap.parse_args()
    bench = benchmark(args.benchmark)
    rng = np.random.default_rng(1)
    pairs = [(room.labels, noisy_labels(rng, room.labels, bench.ids, 0.3))
             for room, _ in scannet_scenes(args.scenes, name=args.benchmark)]
    n_v = np.mean([len(g) for g, _ in pairs])
    print(f"{args.benchmark}: {args.scenes} scenes, {n_v:,.0f} vertices each")
    few = pairs[:args.plain_scenes]
    ours_t, vec_t, plain_t = [], [], []
    for _ in range(args.repeats):
        t, _ = timed(toolkit, pairs, bench)
        ours_t.append(t / len(pairs))
        t, vec = timed(vectorised, pairs, bench)
        vec_t.append(t / len(pairs))
        t, slow = timed(plain, few, bench)
        plain_t.append(t / len(few))
    o, v, p = (statistics.median(x) for x in (ours_t, vec_t, plain_t))
    print(f"toolkit:                        {1e3 * o:9.2f} ms/scene")
    print(f"vectorised numpy (raw ids):     {1e3 * v:9.2f} ms/scene   ratio {v / o:7.1f}x")
    print(f"script's per-vertex loop:       {1e3 * p:9.2f} ms/scene   ratio {p / o:7.1f}x")
    ours_all, ours_few = toolkit(pairs, bench), toolkit(few, bench)
    for a, b in zip(ours_all, vec):
        assert (a is None and b is None) or abs(a - b) <= 1e-12
    for a, b in zip(ours_few, slow):
        assert (a is None and b is None) or abs(a - b) <= 1e-12
    print(f"equal per-class IoU (to 1e-12): all scenes vs vectorised, {len(few)} vs the loop; "
          f"mean IoU {np.mean([x for x in ours_all if x is not None]):.6f}")


if __name__ == "__main__":
    main()
