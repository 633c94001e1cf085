"""inst3d speed: instance AP of ScanNet-sized scenes against the script's own loops.

Synthetic ScanNet-sized scenes (benchmarks/_bench3d_scenes.py: ~150k vertices, ~45 instances,
~100 predicted masks each, ScanNet20 classes), in memory (no file parsing on either side):

    python benchmarks/bench_inst3d.py [--scenes 40] [--plain-scenes 8] [--repeats 3]

Prints, in one run (medians over repeats):
- seconds per scene of ``metrics.instance_ap.scene_matches`` (every intersection from one
  bincount over the masks' vertex indices) + the AP integration, the toolkit's path;
- the same for a plain port of the script's loops (tests/_scannet_reference.py:
  ``assign_instances_for_scan`` with ``count_nonzero`` per prediction and instance,
  ``evaluate_matches``), on ``--plain-scenes`` of the scenes;
- the same for a vectorised numpy version (masks as an (N, K) bool matrix, intersections of all
  predictions and instances as one matrix product, then the toolkit's greedy matching);
- the ratios, and that AP / AP50 / AP25 agree (to 1e-12) on the scenes both scored.
``--scenes 312`` is ScanNet's val split size (a few minutes for the plain loops).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import _scannet_reference as ref  # noqa: E402
from _bench3d_scenes import scannet_scenes, timed  # noqa: E402
from vlrc_eval.metrics import instance_ap as iap  # noqa: E402
from vlrc_eval.protocols.common.bench3d import benchmark  # noqa: E402


def toolkit(scenes, bench):
    ids = bench.instance_ids
    label_class = {i: k for k, i in enumerate(ids)}
    total = [iap.ClassMatches.empty(len(iap.OVERLAPS)) for _ in ids]
    for room, (masks, labels, scores) in scenes:
        pc = np.array([label_class.get(int(v), -1) for v in labels], dtype=np.int64)
        for acc, m in zip(total, iap.scene_matches(room.instances, label_class, masks, pc,
                                                   scores, len(ids))):
            acc.add(m)
    return iap.ap_summary(total, list(bench.instance_classes))[0]


def dense_numpy(scenes, bench):
    """Vectorised numpy without index arrays: masks as an (N, K) matrix, instances and void as
    an (N, G + 1) one-hot matrix, every intersection from their product; the toolkit's greedy
    matching (``match_scene``) afterwards."""
    ids = bench.instance_ids
    label_class = {i: k for k, i in enumerate(ids)}
    total = [iap.ClassMatches.empty(len(iap.OVERLAPS)) for _ in ids]
    for room, (masks, labels, scores) in scenes:
        n = len(room.instances)
        pc = np.array([label_class.get(int(v), -1) for v in labels], dtype=np.int64)
        sizes = np.array([len(v) for v in masks])
        keep = np.flatnonzero((pc >= 0) & (sizes >= iap.MIN_REGION_SIZE))
        dense = np.zeros((n, len(keep)), dtype=np.float32)
        for j, k in enumerate(keep):
            dense[masks[k], j] = 1.0
        g_ids, g_cls, g_count, vert_inst = iap.gt_instances(room.instances, label_class)
        onehot = np.zeros((n, len(g_ids) + 1), dtype=np.float32)
        onehot[np.arange(n), np.where(vert_inst >= 0, vert_inst, len(g_ids))] = 1.0
        both = np.rint(dense.T @ onehot).astype(np.int64)  # (K, G + 1), exact below 2^24
        for acc, m in zip(total, iap.match_scene(g_cls, g_count, pc[keep],
                                                 np.asarray(scores)[keep], sizes[keep],
                                                 both[:, :-1], both[:, -1], len(ids))):
            acc.add(m)
    return iap.ap_summary(total, list(bench.instance_classes))[0]


def plain(scenes, bench):
    data = {}
    for s, (room, (masks, labels, scores)) in enumerate(scenes):
        n = len(room.instances)
        preds = []
        for v, lab, conf in zip(masks, labels, scores):
            m = np.zeros(n, dtype=np.int64)
            m[v] = 1
            preds.append((m, int(lab), float(conf)))
        data[f"scene{s:04d}"] = (room.instances.astype(np.int64), preds)  # load_ids: int64
    avg, _ = ref.scannet_instance(data, list(bench.instance_ids), list(bench.instance_classes))
    return {"ap": avg["all_ap"], "ap50": avg["all_ap_50%"], "ap25": avg["all_ap_25%"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=40)
    ap.add_argument("--plain-scenes", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    bench = benchmark("scannet20")
    t0 = time.perf_counter()
    scenes = scannet_scenes(args.scenes, compact=True)
    n_v = np.mean([len(r.instances) for r, _ in scenes])
    n_p = np.mean([len(p[0]) for _, p in scenes])
    print(f"{args.scenes} scenes, {n_v:,.0f} vertices and {n_p:.0f} predictions each "
          f"(generated in {time.perf_counter() - t0:.1f} s)")
    few = scenes[:args.plain_scenes]
    ours_t, dense_t, plain_t = [], [], []
    for _ in range(args.repeats):
        t, ours_all = timed(toolkit, scenes, bench)
        ours_t.append(t / len(scenes))
        t, ours_few = timed(toolkit, few, bench)
        t, dense_few = timed(dense_numpy, few, bench)
        dense_t.append(t / len(few))
        t, plain_few = timed(plain, few, bench)
        plain_t.append(t / len(few))
    o, d, p = (statistics.median(x) for x in (ours_t, dense_t, plain_t))
    print(f"toolkit (sparse bincount):   {1e3 * o:8.2f} ms/scene   AP {ours_all['ap']:.4f} "
          f"AP50 {ours_all['ap50']:.4f} AP25 {ours_all['ap25']:.4f} ({args.scenes} scenes)")
    print(f"dense numpy (matrix product): {1e3 * d:7.2f} ms/scene   ratio {d / o:6.1f}x")
    print(f"script's loops (plain port):  {1e3 * p:7.2f} ms/scene   ratio {p / o:6.1f}x")
    for k in ("ap", "ap50", "ap25"):
        assert abs(ours_few[k] - plain_few[k]) <= 1e-12, (k, ours_few[k], plain_few[k])
        assert abs(ours_few[k] - dense_few[k]) <= 1e-12
    print(f"equal numbers on the {len(few)} scenes all three scored: AP {ours_few['ap']:.6f} "
          f"AP50 {ours_few['ap50']:.6f} AP25 {ours_few['ap25']:.6f}")
    print(f"ScanNet val (312 scenes) at these rates: toolkit {312 * o:.1f} s, script's loops "
          f"{312 * p:.1f} s")


if __name__ == "__main__":
    main()
