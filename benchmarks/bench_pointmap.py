"""``pointmap`` on two 1M-point clouds: vlrc-eval's nearest neighbours (scipy cKDTree both ways)
and metrics against the plain vectorised numpy reference (brute-force distances in chunks), in
the same run. Brute force over 1M x 1M points takes hours, so the reference is timed on
``--sample`` query points of each direction against the whole other cloud and scaled by
1M / sample (brute force is linear in the number of queries: the scaling is exact up to cache
effects); the distances of those queries must equal vlrc-eval's to 1e-9. The whole
evaluation (Sim(3), Open3D normals of both clouds, nearest neighbours, metrics) is timed once
on ``--full-points`` points (Open3D's normal estimation dominates it). Medians of ``--repeat``
runs.

    python benchmarks/bench_pointmap.py [--points 1000000] [--sample 200] [--repeat 3]
                                        [--full-points 100000]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np


def brute(ref, queries, chunk=16):
    out = np.empty(len(queries))
    for s in range(0, len(queries), chunk):
        q = queries[s:s + chunk]
        d2 = (np.sum(q * q, 1)[:, None] - 2.0 * q @ ref.T) + np.sum(ref * ref, 1)[None]
        k = np.argmin(d2, axis=1)
        out[s:s + chunk] = np.linalg.norm(ref[k] - q, axis=1)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=1_000_000)
    parser.add_argument("--sample", type=int, default=200)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--full-points", type=int, default=100_000)
    args = parser.parse_args()
    print(f"load average at start: {open('/proc/loadavg').read().split()[0]}")
    from vlrc_eval.metrics.pointmap import reconstruction_metrics
    from vlrc_eval.protocols.pointmap import PointmapConfig, evaluate_clouds, nearest

    rng = np.random.default_rng(0)
    n = args.points
    # a wavy surface sampled twice, the prediction noisy
    uv = rng.uniform(0, 10, size=(n, 2))
    gt = np.column_stack([uv, np.sin(uv[:, 0]) * np.cos(uv[:, 1])])
    uv = rng.uniform(0, 10, size=(n, 2))
    pred = np.column_stack([uv, np.sin(uv[:, 0]) * np.cos(uv[:, 1])]) + rng.normal(
        scale=0.01, size=(n, 3))
    qa = rng.choice(n, args.sample, replace=False)
    acc, _ = nearest(gt, pred)
    comp, _ = nearest(pred, gt)
    assert np.max(np.abs(brute(gt, pred[qa]) - acc[qa])) < 1e-9
    assert np.max(np.abs(brute(pred, gt[qa]) - comp[qa])) < 1e-9
    t_nn, t_ref = [], []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        a, _ = nearest(gt, pred)
        c, _ = nearest(pred, gt)
        reconstruction_metrics(a, c, None, None, 0.05)
        t_nn.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        brute(gt, pred[qa])
        brute(pred, gt[qa])
        t_ref.append((time.perf_counter() - t0) * n / args.sample)
    m = args.full_points
    t0 = time.perf_counter()
    evaluate_clouds(pred[:m], gt[:m], True, PointmapConfig(align="sim3"), "bench")
    full = time.perf_counter() - t0
    nn, ref = (statistics.median(t) for t in (t_nn, t_ref))
    print(f"pointmap, two clouds of {n} points, median of {args.repeat}")
    print(f"  vlrc-eval nearest neighbours both ways + metrics (cKDTree)  {nn:.2f} s")
    print(f"  plain brute-force numpy, scaled from {args.sample} queries each way {ref:.0f} s")
    print(f"  ratio plain / vlrc-eval: {ref / nn:.0f}x")
    print(f"  whole evaluation of {m} points (sim3, Open3D normals, NN, metrics), one run: "
          f"{full:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
