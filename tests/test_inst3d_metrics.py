"""metrics/instance_ap.py against a plain port of ScanNet's evaluate_semantic_instance.py
(tests/_scannet_reference.py: its loops, per-vertex masks, count_nonzero intersections), to
1e-9, for ScanNet20, ScanNet200 (head / common / tail) and class-agnostic."""
from __future__ import annotations

import math

import numpy as np
import pytest

import _rooms
import _scannet_reference as ref
from vlrc_eval.metrics.instance_ap import (OVERLAPS, ClassMatches, ap_summary,
                                           average_precision, scene_matches)
from vlrc_eval.protocols.common.bench3d import benchmark


def ours(scenes, preds, bench, agnostic=False, min_region_size=100):
    ids = bench.instance_ids
    classes = ["object"] if agnostic else list(bench.instance_classes)
    label_class = {i: (0 if agnostic else k) for k, i in enumerate(ids)}
    total = [ClassMatches.empty(len(OVERLAPS)) for _ in classes]
    for s, room in scenes.items():
        masks, labels, scores = preds[s]
        pc = np.zeros(len(labels), dtype=np.int64) if agnostic else \
            np.array([label_class.get(int(v), -1) for v in labels])
        for acc, m in zip(total, scene_matches(room.instances, label_class, masks, pc, scores,
                                               len(classes), OVERLAPS, min_region_size)):
            acc.add(m)
    return total, classes


def reference(scenes, preds, bench, agnostic=False, min_region_size=100):
    ids, labels = list(bench.instance_ids), list(bench.instance_classes)
    data = {}
    for s, room in scenes.items():
        gt = room.instances.copy()
        masks, plabels, scores = preds[s]
        if agnostic:
            # one class: every instance of an instance class gets label 9999 (distinct k),
            # every prediction that label; void stays void
            inst = gt // 1000
            valid = np.isin(inst, ids) & (gt != 0)
            uniq = np.unique(gt[valid])
            remap = {int(u): 9999 * 1000 + j + 1 for j, u in enumerate(uniq)}
            gt = np.array([remap.get(int(v), v) for v in gt], dtype=np.int64)
            plabels = np.full(len(plabels), 9999)
        n = len(gt)
        data[s] = (gt, [(_rooms.dense(v, n), int(l), float(c))
                        for v, l, c in zip(masks, plabels, scores)])
    if agnostic:
        ids, labels = [9999], ["object"]
    return ref.scannet_instance(data, ids, labels, min_region_size)


def check(scenes, preds, bench, agnostic=False, groups=None):
    total, classes = ours(scenes, preds, bench, agnostic)
    metrics, rows = ap_summary(total, classes, OVERLAPS, groups)
    avg, aps = reference(scenes, preds, bench, agnostic)
    for key, rkey in (("ap", "all_ap"), ("ap50", "all_ap_50%"), ("ap25", "all_ap_25%")):
        assert metrics[key] == pytest.approx(avg[rkey], abs=1e-9)
    for c, row in zip(classes, rows):
        for key, rkey in (("ap", "ap"), ("ap50", "ap50%"), ("ap25", "ap25%")):
            want = avg["classes"][c][rkey]
            if math.isnan(want):
                assert row[key] is None
            else:
                assert row[key] == pytest.approx(want, abs=1e-9)
    return metrics, rows, aps


def test_scannet20_equals_the_script():
    b = benchmark("scannet20")
    scenes = _rooms.rooms("scannet20", n_scenes=4, n_objects=10, n_small=2)
    preds = _rooms.instance_preds(scenes, jitter=0.25, n_false=4, n_duplicates=4)
    metrics, rows, aps = check(scenes, preds, b)
    assert 0.1 < metrics["ap"] < 0.95  # not trivial


def test_scannet200_with_groups_equals_the_script():
    b = benchmark("scannet200")
    scenes = _rooms.rooms("scannet200", n_scenes=4, n_things=25, n_objects=14, n_small=2)
    preds = _rooms.instance_preds(scenes, jitter=0.3, n_false=5, n_duplicates=5)
    groups = {g: [n for n in names if n in b.instance_classes] for g, names in b.groups}
    metrics, rows, aps = check(scenes, preds, b, groups=groups)
    index = {r["class"]: r for r in rows}
    for g, names in groups.items():
        vals = [index[n]["ap"] for n in names if index[n]["ap"] is not None]
        want = float(np.mean(vals)) if vals else None
        assert metrics[f"{g}_ap"] == (pytest.approx(want, abs=1e-12) if want is not None
                                      else None)


def test_class_agnostic_equals_the_script():
    b = benchmark("scannet20")
    scenes = _rooms.rooms("scannet20", n_scenes=3, seed=5, n_objects=9, n_small=2)
    preds = _rooms.instance_preds(scenes, seed=6, jitter=0.35, n_false=4, n_duplicates=3)
    metrics, _, _ = check(scenes, preds, b, agnostic=True)
    assert 0 < metrics["ap"] < 1


def test_exact_masks_score_one_and_a_missed_instance_costs_its_share():
    b = benchmark("scannet20")
    scenes = _rooms.rooms("scannet20", n_scenes=1, seed=3, n_objects=6, n_small=0)
    room = next(iter(scenes.values()))
    things = [int(i) for i in np.unique(room.instances) if i // 1000 in b.instance_ids]
    masks = [np.flatnonzero(room.instances == i) for i in things]
    labels = np.array([i // 1000 for i in things])
    perfect = {next(iter(scenes)): (masks, labels, np.ones(len(masks)))}
    total, classes = ours(scenes, perfect, b)
    metrics, rows = ap_summary(total, classes)
    assert metrics["ap"] == metrics["ap50"] == metrics["ap25"] == 1.0
    # miss the first instance of a class with n instances: that class's AP is (n - 1) / n
    lab = labels[0]
    n = int((labels == lab).sum())
    keep = [k for k in range(len(masks)) if k != 0]
    missed = {next(iter(scenes)): ([masks[k] for k in keep], labels[keep], np.ones(len(keep)))}
    total, classes = ours(scenes, missed, b)
    _, rows = ap_summary(total, classes)
    row = rows[classes.index(b.classes[b.ids.index(lab)])]
    assert row["ap"] == pytest.approx((n - 1) / n, abs=1e-12)


def test_merge_order_does_not_matter():
    b = benchmark("scannet20")
    scenes = _rooms.rooms("scannet20", n_scenes=4, seed=7)
    preds = _rooms.instance_preds(scenes, seed=8)
    names = list(scenes)
    a, classes = ours({s: scenes[s] for s in names[:2]}, preds, b)
    c, _ = ours({s: scenes[s] for s in names[2:]}, preds, b)
    whole, _ = ours(scenes, preds, b)
    for x, y in zip(c, a):
        x.add(y)
    assert ap_summary(c, classes)[0] == ap_summary(whole, classes)[0]


def test_average_precision_cases():
    assert average_precision([], [], 0, has_gt=False, has_pred=True) is None
    assert average_precision([], [], 3, has_gt=True, has_pred=False) == 0.0
    # one TP at 0.9, one FP at 0.8, one missed: the script's curve by hand
    # thresholds 0.8 (tp 1, fp 1, fn 1: p 0.5, r 0.5) and 0.9 (p 1, r 0.5), then (r 0, p 1)
    # recall [0.5, 0.5, 0] -> padded [0.5, 0.5, 0.5, 0, 0] -> steps [0, 0.25, 0.25]
    assert average_precision([0.9, 0.8], [1, 0], 1, True, True) == pytest.approx(0.5)
