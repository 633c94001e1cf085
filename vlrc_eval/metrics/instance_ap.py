"""3D instance AP as ScanNet's ``BenchmarkScripts/3d_evaluation/evaluate_semantic_instance.py``
defines it (docs/benchmarks.md "Instance AP"). Numpy only, never touches a file.

Per scene, :func:`scene_matches` turns ground-truth instances and predicted masks into, for each
class and overlap threshold, a list of (confidence, true positive?) pairs and a count of
unmatched ground truth ("hard false negatives"), with the script's rules:

- ground-truth instance ids are ``label * 1000 + k``; an id whose label is not an instance class
  (and id 0) is void; instances smaller than ``min_region_size`` vertices are not targets;
- a prediction whose label is not an instance class, or with fewer than ``min_region_size``
  vertices, is dropped; masks are vertex index arrays;
- every ground-truth instance (in ascending id order) takes the predictions of its class that
  overlap it (in prediction order), skipping those already taken by an earlier instance; a first
  one with ``IoU > t`` is its match (true positive, taken), a further one makes the lower of the
  two confidences a false positive (that prediction is not taken);
- a prediction with no same-class instance of ``IoU > t`` (small ones included) is a false
  positive unless the share of its vertices on void, on small instances (and on ids < 1000)
  exceeds ``t``.

The lists of all scenes concatenate (shards merge exactly; order does not change the AP), and
:func:`average_precision` integrates the precision-recall curve as the script does. Intersections
of all predictions with all instances of a scene come from one bincount over the predictions'
vertex indices (a sparse product), never a loop over vertices.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

# np.append(np.arange(0.5, 0.95, 0.05), 0.25): the script's thresholds, these very floats
OVERLAPS = tuple(float(t) for t in np.append(np.arange(0.5, 0.95, 0.05), 0.25))
MIN_REGION_SIZE = 100


@dataclass
class ClassMatches:
    """The mergeable evidence of one class: per overlap the (confidence, tp) pairs and the hard
    false negatives, and whether any scene had a target or a prediction of the class."""

    scores: list  # per overlap: list of float confidences
    trues: list  # per overlap: list of 0/1
    hard_fn: list  # per overlap: int
    has_gt: bool = False
    has_pred: bool = False

    @classmethod
    def empty(cls, n_overlaps: int) -> "ClassMatches":
        return cls([[] for _ in range(n_overlaps)], [[] for _ in range(n_overlaps)],
                   [0] * n_overlaps)

    def add(self, other: "ClassMatches") -> None:
        for i in range(len(self.scores)):
            self.scores[i].extend(other.scores[i])
            self.trues[i].extend(other.trues[i])
            self.hard_fn[i] += other.hard_fn[i]
        self.has_gt |= other.has_gt
        self.has_pred |= other.has_pred

    def to_dict(self) -> dict:
        return {"scores": self.scores, "trues": self.trues, "hard_fn": self.hard_fn,
                "has_gt": int(self.has_gt), "has_pred": int(self.has_pred)}

    @classmethod
    def from_dict(cls, d: dict) -> "ClassMatches":
        return cls([list(map(float, s)) for s in d["scores"]],
                   [list(map(int, t)) for t in d["trues"]], [int(h) for h in d["hard_fn"]],
                   bool(d["has_gt"]), bool(d["has_pred"]))


def gt_instances(gt_ids: np.ndarray, instance_class_of_label: dict[int, int]
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The scene's ground-truth instances.

    gt_ids: (N,) int64, ``label * 1000 + k`` per vertex (0 = unannotated).
    instance_class_of_label: label id -> class index, for the instance classes.
    Returns ids (G,) ascending, class index (G,), vertex counts (G,), and per vertex the
    instance index (N,) int64 (-1 on void).
    """
    gt_ids = np.asarray(gt_ids, dtype=np.int64)
    top = int(gt_ids.max()) if gt_ids.size else 0
    if gt_ids.size and gt_ids.min() >= 0 and top < (1 << 24):
        # ids are label * 1000 + k: a bincount over the id range is a sort-free np.unique
        all_counts = np.bincount(gt_ids, minlength=top + 1)
        ids = np.flatnonzero(all_counts)
        counts = all_counts[ids]
        lut = np.zeros(top + 1, dtype=np.int64)
        lut[ids] = np.arange(len(ids))
        inverse = lut[gt_ids]
    else:
        ids, inverse, counts = np.unique(gt_ids, return_inverse=True, return_counts=True)
    labels = ids // 1000
    cls = np.array([instance_class_of_label.get(int(lab), -1) for lab in labels],
                   dtype=np.int64)
    valid = (ids != 0) & (cls >= 0)
    new_index = np.full(len(ids), -1, dtype=np.int64)
    new_index[valid] = np.arange(int(valid.sum()))
    return ids[valid], cls[valid], counts[valid], new_index[inverse.reshape(-1)]


def scene_matches(gt_ids: np.ndarray, instance_class_of_label: dict[int, int],
                  pred_vertices: Sequence[np.ndarray], pred_class: np.ndarray,
                  pred_scores: np.ndarray, n_classes: int,
                  overlaps: Sequence[float] = OVERLAPS,
                  min_region_size: int = MIN_REGION_SIZE) -> list[ClassMatches]:
    """One scene's :class:`ClassMatches` per class.

    gt_ids: (N,) int64 instance ids per vertex. instance_class_of_label: label id -> class index
    (0..n_classes-1) of the instance classes (several labels may share an index: class-agnostic).
    pred_vertices: K arrays of unique vertex indices (the masks). pred_class: (K,) int64 class
    index, -1 = not an instance class (dropped). pred_scores: (K,) float64 confidences.
    """
    g_ids, g_cls, g_count, vert_inst = gt_instances(gt_ids, instance_class_of_label)
    sizes = np.array([len(v) for v in pred_vertices], dtype=np.int64)
    keep = np.flatnonzero((np.asarray(pred_class) >= 0) & (sizes >= min_region_size))
    p_cls = np.asarray(pred_class, dtype=np.int64)[keep]
    p_score = np.asarray(pred_scores, dtype=np.float64)[keep]
    inter, void_inter = intersections(vert_inst, len(g_ids), [pred_vertices[k] for k in keep])
    return match_scene(g_cls, g_count, p_cls, p_score, sizes[keep], inter, void_inter,
                       n_classes, overlaps, min_region_size)


def intersections(vert_inst: np.ndarray, n_instances: int, pred_vertices: Sequence[np.ndarray]
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(K, G) int64 vertices each prediction shares with each instance, and (K,) int64 vertices
    each has on void: one bincount over the concatenated vertex indices (a sparse product of
    the masks with the instances' one-hot matrix).

    vert_inst: (N,) int64 instance index per vertex, -1 = void. pred_vertices: K index arrays.
    """
    K, G = len(pred_vertices), n_instances
    if not K:
        return np.zeros((0, G), dtype=np.int64), np.zeros(0, dtype=np.int64)
    sizes = np.array([len(v) for v in pred_vertices], dtype=np.int64)
    flat = np.concatenate(pred_vertices).astype(np.int64, copy=False)
    owner = np.repeat(np.arange(K), sizes)
    inst = vert_inst[flat]
    on = inst >= 0
    inter = np.bincount(owner[on] * G + inst[on], minlength=K * G).reshape(K, G) if G \
        else np.zeros((K, 0), dtype=np.int64)
    return inter, np.bincount(owner[~on], minlength=K)


def match_scene(g_cls: np.ndarray, g_count: np.ndarray, p_cls: np.ndarray,
                p_score: np.ndarray, p_count: np.ndarray, inter: np.ndarray,
                void_inter: np.ndarray, n_classes: int, overlaps: Sequence[float] = OVERLAPS,
                min_region_size: int = MIN_REGION_SIZE) -> list[ClassMatches]:
    """The script's greedy matching of one scene from its intersections.

    g_cls, g_count: (G,) class index and vertex count of each instance (ascending id order).
    p_cls, p_score, p_count: (K,) of each kept prediction (file order). inter: (K, G) int64;
    void_inter: (K,) int64 (:func:`intersections`).
    """
    G, K = len(g_cls), len(p_cls)
    same = p_cls[:, None] == g_cls[None, :]
    inter = np.where(same, inter, 0)
    union = p_count[:, None] + g_count[None, :] - inter
    iou = np.where(inter > 0, inter / np.maximum(union, 1), 0.0)
    small = g_count < min_region_size
    # the ignored share of each prediction: void + (same-class) small instances
    ignored = (void_inter + (inter * small[None, :]).sum(axis=1)) / np.maximum(p_count, 1)

    out = [ClassMatches.empty(len(overlaps)) for _ in range(n_classes)]
    targets: list[list[int]] = [[] for _ in range(n_classes)]
    for j in np.flatnonzero(~small):
        targets[int(g_cls[j])].append(int(j))
    for c in range(n_classes):
        out[c].has_gt = len(targets[c]) > 0
    for c in np.unique(p_cls):
        out[int(c)].has_pred = True
    # the candidates of each target: (prediction, IoU) of the same-class predictions with a
    # nonzero intersection, in prediction order
    tj, pk = np.nonzero(inter.T > 0)  # (target, prediction) pairs, by target then prediction
    candidates: dict[int, list[tuple[int, float]]] = {}
    for j, k, v in zip(tj.tolist(), pk.tolist(), iou[pk, tj].tolist()):
        candidates.setdefault(j, []).append((k, v))
    best = iou.max(axis=1) if G else np.zeros(K)
    scores = p_score.tolist()
    for oi, t in enumerate(overlaps):
        taken = [False] * K
        for c in range(n_classes):
            m = out[c]
            sc, tr = m.scores[oi], m.trues[oi]
            for j in targets[c]:
                score = None
                for k, v in candidates.get(j, ()):
                    if taken[k] or not v > t:
                        continue
                    conf = scores[k]
                    if score is not None:
                        sc.append(min(score, conf))
                        tr.append(0)
                        score = max(score, conf)
                    else:
                        score = conf
                        taken[k] = True
                if score is None:
                    m.hard_fn[oi] += 1
                else:
                    sc.append(score)
                    tr.append(1)
        for k in np.flatnonzero(~(best > t) & (ignored <= t)).tolist():
            m = out[int(p_cls[k])]
            m.scores[oi].append(scores[k])
            m.trues[oi].append(0)
    return out


def average_precision(scores: Sequence[float], trues: Sequence[int], hard_fn: int,
                      has_gt: bool, has_pred: bool) -> float | None:
    """AP of one class at one overlap from its pooled (confidence, tp) pairs, integrated as the
    script does (a point per unique confidence plus the artificial (recall 0, precision 1)
    point; trapezoid-like weights ``convolve(recall, [-0.5, 0, 0.5])``). 0 when the class has
    targets but no predictions; None (the script's NaN) without targets."""
    if not has_gt:
        return None
    if not has_pred:
        return 0.0
    y_score = np.asarray(scores, dtype=np.float64)
    y_true = np.asarray(trues, dtype=np.float64)
    if y_score.size == 0:
        # the script's cumsum[-1] of an empty list fails; nothing was matched or missed as
        # a prediction: every target is a hard false negative
        return 0.0
    order = np.argsort(y_score, kind="stable")
    s_sorted = y_score[order]
    cumsum = np.cumsum(y_true[order])
    _, first = np.unique(s_sorted, return_index=True)
    n = len(s_sorted)
    n_true = cumsum[-1]
    before = np.where(first > 0, cumsum[np.maximum(first - 1, 0)], 0.0)
    tp = n_true - before
    fp = n - first - tp
    fn = before + hard_fn
    precision = np.append(tp / (tp + fp), 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        recall = np.append(np.where(tp + fn > 0, tp / np.where(tp + fn > 0, tp + fn, 1), 0.0),
                           0.0)
    conv = np.concatenate(([recall[0]], recall, [0.0]))
    steps = np.convolve(conv, [-0.5, 0, 0.5], "valid")
    return float(np.dot(precision, steps))


def ap_summary(matches: Sequence[ClassMatches], classes: Sequence[str],
               overlaps: Sequence[float] = OVERLAPS,
               groups: dict[str, Sequence[str]] | None = None) -> tuple[dict, list]:
    """Metrics ``ap`` (mean over classes and the overlaps but 0.25), ``ap50``, ``ap25`` (NaN
    classes left out: the script's nanmean), per group ``<group>_ap`` / ``_ap50`` / ``_ap25``
    (the same means over the group's classes), and per-class rows ``{"class", "ap", "ap50",
    "ap25", "n_gt"}``."""
    o = np.asarray(overlaps)
    i50 = np.flatnonzero(np.isclose(o, 0.5))
    i25 = np.flatnonzero(np.isclose(o, 0.25))
    rest = np.flatnonzero(~np.isclose(o, 0.25))
    aps = np.full((len(classes), len(o)), np.nan)
    for c, m in enumerate(matches):
        for oi in range(len(o)):
            v = average_precision(m.scores[oi], m.trues[oi], m.hard_fn[oi], m.has_gt,
                                  m.has_pred)
            aps[c, oi] = np.nan if v is None else v

    def nanmean(block: np.ndarray) -> float | None:
        vals = block[~np.isnan(block)]
        return float(vals.mean()) if vals.size else None

    def means(rows: np.ndarray, prefix: str) -> dict:
        return {f"{prefix}ap": nanmean(aps[np.ix_(rows, rest)]),
                f"{prefix}ap50": nanmean(aps[np.ix_(rows, i50)]),
                f"{prefix}ap25": nanmean(aps[np.ix_(rows, i25)])}

    metrics = means(np.arange(len(classes)), "")
    index = {n: k for k, n in enumerate(classes)}
    for g, names in (groups or {}).items():
        metrics.update(means(np.array([index[n] for n in names], dtype=np.int64), f"{g}_"))
    rows = []
    for c, name in enumerate(classes):
        row = {"class": name}
        for key, cols in (("ap", rest), ("ap50", i50), ("ap25", i25)):
            vals = aps[c, cols]
            row[key] = None if np.isnan(vals).any() else float(vals.mean())
        rows.append(row)
    return metrics, rows
