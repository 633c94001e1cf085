"""Small synthetic ScanNet-style scenes for the seg3d / inst3d tests (seeded)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from vlrc_eval.protocols.common.bench3d import benchmark
from vlrc_eval.synth.room import instance_predictions, make_room, noisy_labels
from vlrc_eval.synth.room_writer import write_ids, write_instance_npz, write_instance_txt


def stuff_and_things(name: str, n_things: int | None = None, seed: int = 0):
    b = benchmark(name)
    ids = dict(zip(b.classes, b.ids))
    stuff = [("floor", ids["floor"]), ("wall", ids["wall"])]
    things = [i for c, i in zip(b.classes, b.ids) if c not in ("wall", "floor")]
    if n_things is not None:
        things = list(np.random.default_rng(seed).choice(things, size=n_things, replace=False))
    return stuff, things


def rooms(name: str, n_scenes: int = 3, seed: int = 0, n_things: int | None = None, **kw):
    rng = np.random.default_rng(seed)
    stuff, things = stuff_and_things(name, n_things, seed)
    return {f"scene{k:04d}_00": make_room(rng, stuff, things, **kw) for k in range(n_scenes)}


def write_gt(folder: Path, scenes: dict, instances: bool = False) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for s, r in scenes.items():
        write_ids(folder / f"{s}.txt", r.instances if instances else r.labels)
    return folder


def semantic_preds(scenes: dict, name: str, flip: float, seed: int = 1) -> dict:
    rng = np.random.default_rng(seed)
    ids = list(benchmark(name).ids)
    return {s: noisy_labels(rng, r.labels, ids, flip) for s, r in scenes.items()}


def instance_preds(scenes: dict, seed: int = 2, jitter: float = 0.2, n_false: int = 3,
                   n_duplicates: int = 3, drop: int = 1) -> dict:
    """scene -> (masks, labels, scores): GT instances (stuff too: the wall/floor masks must be
    dropped by label), jittered, duplicated, false ones, ``drop`` instances missed."""
    rng = np.random.default_rng(seed)
    out = {}
    for s, r in scenes.items():
        ids = [int(i) for i in np.unique(r.instances) if i != 0]
        keep = ids[: len(ids) - drop] if drop else ids
        out[s] = instance_predictions(rng, r.instances, keep, jitter, n_false, n_duplicates)
    return out


def write_instance_preds(folder: Path, scenes: dict, preds: dict, fmt: str = "txt") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for s, (masks, labels, scores) in preds.items():
        n = len(scenes[s].instances)
        if fmt == "txt":
            write_instance_txt(folder, s, n, masks, labels, scores)
        else:
            write_instance_npz(folder, s, n, masks, scores, labels=labels)
    return folder


def dense(mask_vertices: np.ndarray, n: int) -> np.ndarray:
    m = np.zeros(n, dtype=np.int64)
    m[mask_vertices] = 1
    return m
