"""ScanNet-sized synthetic scenes for bench_inst3d.py / bench_seg3d.py (seeded): ~150k vertices
(walls and floor 60k, ~40 objects of 1,000-3,000 vertices, a few small ones, 10k unannotated)
and ~100 predicted masks (jittered instances, duplicates, false masks)."""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vlrc_eval.protocols.common.bench3d import benchmark  # noqa: E402
from vlrc_eval.synth.room import instance_predictions, make_room  # noqa: E402


def scannet_scenes(n_scenes: int, seed: int = 0, name: str = "scannet20", compact: bool = False):
    """[(room, (masks, labels, scores))] of ``n_scenes`` scenes. compact: keep only the
    instance ids (int32, no coordinates) and int32 masks, for ScanNet's 312 scenes in memory."""
    b = benchmark(name)
    ids = dict(zip(b.classes, b.ids))
    stuff = [("floor", ids["floor"]), ("wall", ids["wall"])]
    things = [i for c, i in zip(b.classes, b.ids) if c not in ("wall", "floor")]
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_scenes):
        room = make_room(rng, stuff, things, n_objects=45, points_per_object=(1000, 3000),
                         n_stuff=30000, n_small=3, unannotated=10000)
        gt = [int(i) for i in np.unique(room.instances) if i // 1000 in b.instance_ids]
        preds = instance_predictions(rng, room.instances, gt[:-4], jitter=0.15, n_false=25,
                                     n_duplicates=30)
        if compact:
            room = type(room)(np.zeros((0, 3), np.float32), room.labels.astype(np.int32),
                              room.instances.astype(np.int32))
            preds = ([m.astype(np.int32) for m in preds[0]], preds[1], preds[2])
        out.append((room, preds))
    return out


def timed(fn, *args):
    """(seconds, fn(*args)) of one call."""
    t0 = time.perf_counter()
    out = fn(*args)
    return time.perf_counter() - t0, out
