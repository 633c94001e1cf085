"""A small synthetic indoor scene for the 3D benchmarks (``vlrc-eval seg3d`` / ``inst3d``):
a box room (floor, four walls) with furniture and small objects, sampled as vertices with a
semantic label id and a ScanNet instance id (``label * 1000 + k``) each, and predictions with
known effects. Numpy only (the ScanNet-layout files are written by :mod:`.room_writer`)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np


@dataclass(frozen=True)
class Room:
    """xyz: (N, 3) float32 metres, z up. labels: (N,) int64 the benchmark's label ids
    (``unlabeled_id`` where unannotated). instances: (N,) int64 ``label * 1000 + k`` (k from 1),
    0 unannotated; stuff (wall, floor) carries ``label * 1000`` only when
    ``stuff_instances`` (ScanNet's instance GT gives walls and floors instance ids too)."""

    xyz: np.ndarray
    labels: np.ndarray
    instances: np.ndarray


def _box_surface(rng, lo, hi, n) -> np.ndarray:
    """n points uniformly on the faces of the axis-aligned box [lo, hi]."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    size = hi - lo
    areas = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]] * 2)
    face = rng.choice(6, size=n, p=areas / areas.sum())
    pts = lo + rng.random((n, 3)) * size
    axis = face % 3
    side = face // 3
    pts[np.arange(n), axis] = np.where(side == 0, lo[axis], hi[axis])
    return pts


def make_room(rng: np.random.Generator, stuff: Sequence[tuple[str, int]],
              things: Sequence[int], n_objects: int = 8,
              points_per_object: tuple[int, int] = (150, 600), n_stuff: int = 1500,
              n_small: int = 1, unlabeled_id: int = 0, unannotated: int = 200) -> Room:
    """A room. stuff: (name, id) of the floor and wall classes (name "floor" is the floor, the
    rest walls); things: label ids to draw the objects from; n_small objects get fewer than
    100 vertices (not targets of instance AP); ``unannotated`` vertices get no label."""
    xyz, labels, inst = [], [], []
    room = np.array([6.0, 5.0, 3.0])
    for name, sid in stuff:
        if name == "floor":
            p = np.column_stack([rng.random(n_stuff) * room[0], rng.random(n_stuff) * room[1],
                                 np.zeros(n_stuff)])
        else:
            p = np.column_stack([rng.random(n_stuff) * room[0], np.zeros(n_stuff),
                                 rng.random(n_stuff) * room[2]])
        xyz.append(p)
        labels.append(np.full(n_stuff, sid))
        inst.append(np.full(n_stuff, sid * 1000 + 1))
    counts: dict[int, int] = {}
    for j in range(n_objects + n_small):
        lab = int(things[rng.integers(len(things))])
        counts[lab] = counts.get(lab, 0) + 1
        n = int(rng.integers(20, 90)) if j >= n_objects else int(rng.integers(*points_per_object))
        lo = rng.random(3) * (room - 1.0)
        xyz.append(_box_surface(rng, lo, lo + 0.2 + rng.random(3) * 0.8, n))
        labels.append(np.full(n, lab))
        inst.append(np.full(n, lab * 1000 + counts[lab]))
    xyz.append(rng.random((unannotated, 3)) * room)
    labels.append(np.full(unannotated, unlabeled_id))
    inst.append(np.zeros(unannotated))
    order = rng.permutation(sum(len(x) for x in labels))
    return Room(np.concatenate(xyz).astype(np.float32)[order],
                np.concatenate(labels).astype(np.int64)[order],
                np.concatenate(inst).astype(np.int64)[order])


def noisy_labels(rng: np.random.Generator, labels: np.ndarray, valid_ids: Sequence[int],
                 flip: float) -> np.ndarray:
    """A semantic prediction: ``labels`` with a share ``flip`` of the vertices given another
    random valid id."""
    out = labels.copy()
    pick = rng.random(len(out)) < flip
    out[pick] = rng.choice(np.asarray(valid_ids), size=int(pick.sum()))
    return out


def instance_predictions(rng: np.random.Generator, instances: np.ndarray, keep_ids: Sequence[int],
                         jitter: float = 0.0, n_false: int = 0, n_duplicates: int = 0
                         ) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Masks (vertex index arrays), label ids and confidences: one mask per GT instance of
    ``keep_ids`` (its vertices, a share ``jitter`` of them swapped for random vertices), plus
    ``n_duplicates`` shrunken copies of random masks and ``n_false`` random masks."""
    n = len(instances)
    masks, labels, scores = [], [], []
    for iid in keep_ids:
        v = np.flatnonzero(instances == iid)
        if jitter:
            drop = rng.random(len(v)) < jitter
            v = np.union1d(v[~drop], rng.choice(n, size=int(drop.sum()), replace=False))
        masks.append(v)
        labels.append(int(iid) // 1000)
        scores.append(float(rng.random()))
    for _ in range(n_duplicates):
        j = int(rng.integers(len(masks)))
        v = masks[j]
        masks.append(np.sort(rng.choice(v, size=max(len(v) * 3 // 4, 1), replace=False)))
        labels.append(labels[j])
        scores.append(float(rng.random()))
    for _ in range(n_false):
        ref = labels[int(rng.integers(len(labels)))] if labels else 0
        masks.append(np.sort(rng.choice(n, size=int(rng.integers(100, 400)), replace=False)))
        labels.append(ref)
        scores.append(float(rng.random()))
    return masks, np.array(labels, dtype=np.int64), np.array(scores, dtype=np.float64)
