"""Relative pose accuracy (``pose --auc``) over every pair of 1,000 frames (499,500 pairs):
vlrc-eval's metric (metrics/camera_auc.py) against a plain vectorised numpy version of VGGT's
test_co3d.py steps (per pair: both relative 4x4 poses by batched matmul and inverse, the
rotation angle from the trace, the translation angle from the normalised dot product, then
np.histogram), in the same run, alternating, ``--repeat`` times; medians and their ratio.
The two must agree (rotation and translation errors to 1e-6 degrees, every count exactly).

    python benchmarks/bench_pose_auc.py [--frames 1000] [--repeat 5]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def plain(T_gt, T_pred):
    n = len(T_gt)
    i, j = np.triu_indices(n, 1)
    E_g, E_p = np.linalg.inv(T_gt), np.linalg.inv(T_pred)  # world-to-camera, as VGGT
    rel_g = E_g[i] @ np.linalg.inv(E_g[j])
    rel_p = E_p[i] @ np.linalg.inv(E_p[j])
    M = np.swapaxes(rel_g[:, :3, :3], 1, 2) @ rel_p[:, :3, :3]
    rot = np.degrees(np.arccos(np.clip((np.trace(M, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    a, b = rel_g[:, :3, 3], rel_p[:, :3, 3]
    c = np.sum(a * b, 1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    tr = np.degrees(np.arccos(np.clip(c, -1, 1)))
    tr = np.minimum(tr, np.abs(180 - tr))
    m = np.maximum(rot, tr)
    out = {}
    for T in (30, 15, 5, 3):
        h, _ = np.histogram(m, bins=np.arange(T + 1))
        out[f"auc_{T}"] = float(np.mean(np.cumsum(h / len(m))))
    return rot, tr, out


def ours(T_gt, T_pred):
    from vlrc_eval.metrics import camera_auc as ca

    i, j = ca.pair_index(len(T_gt))
    rot, tr, nz = ca.relative_pose_errors(T_gt, T_pred, i, j)
    return rot, tr, ca.auc_metrics(ca.auc_state(rot, tr, nz))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    print(f"load average at start: {open('/proc/loadavg').read().split()[0]}")
    from test_camera_auc import _noisy

    gt, pred = _noisy(np.random.default_rng(0), args.frames)
    r_ref, t_ref, m_ref = plain(gt, pred)
    r, t, m = ours(gt, pred)
    assert np.max(np.abs(r - r_ref)) < 1e-6 and np.max(np.abs(t - t_ref)) < 1e-6
    assert all(abs(m[k] - m_ref[k]) < 1e-12 for k in m_ref), (m, m_ref)
    times = {"vlrc": [], "plain": []}
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        ours(gt, pred)
        times["vlrc"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        plain(gt, pred)
        times["plain"].append(time.perf_counter() - t0)
    med = {k: statistics.median(v) for k, v in times.items()}
    pairs = args.frames * (args.frames - 1) // 2
    print(f"pose AUC, {args.frames} frames, {pairs} pairs, median of {args.repeat}")
    print(f"  vlrc-eval (metrics/camera_auc.py)  {med['vlrc']:.3f} s")
    print(f"  plain vectorised numpy (VGGT steps) {med['plain']:.3f} s")
    print(f"  ratio plain / vlrc-eval            {med['plain'] / med['vlrc']:.2f}x")
    print(f"  AUC@30 {m['auc_30']:.4f} (both)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
