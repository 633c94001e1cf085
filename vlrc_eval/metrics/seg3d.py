"""Per-point 3D semantic scores under the two published mean rules (docs/benchmarks.md). Numpy only.

The confusion matrix is (C + 1, C + 1) int64, rows ground truth, columns prediction, classes in
the benchmark's order; row and column C stand for "a known label id that is not evaluated": a
ground-truth point never lands there (unlisted ground truth is not scored), a prediction of such
an id is a false negative of the point's class and a false positive of none. This is ScanNet's
``evaluate_semantic_label.py``: its ``fn`` is the whole row minus TP (any predicted id), its
``fp`` only the evaluated rows of the column.

Per class: ``IoU = TP / (TP + FP + FN)`` (undefined when 0 / 0), ``Acc = TP / (TP + FN)``
(undefined without ground truth). A class is *present* when it has ground-truth support.

Mean rules (``mean``):

- ``present``: the mean over present classes (the ScanNet benchmark's per-class table averaged
  over the classes that occur);
- ``all``: the sum over present classes divided by the number of classes (OpenScene's
  ``util/metric.py``: an absent class adds 0 and still counts in the divisor).

The same rule gives each group's mean (ScanNet200's head / common / tail).
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from ..errors import ConfigError
from .confusion import as_confusion, per_class_scores

MEAN_RULES = ("present", "all")


def semantic_confusion(gt_index: np.ndarray, pred_index: np.ndarray,
                       num_classes: int) -> np.ndarray:
    """(C + 1, C + 1) int64 counts of (gt, pred) pairs.

    gt_index: (N,) int64 class index 0..C-1, or -1 for a point that is not scored.
    pred_index: (N,) int64 class index 0..C (C = a known id that is not evaluated).
    """
    keep = gt_index >= 0
    g = gt_index[keep].astype(np.int64)
    p = pred_index[keep].astype(np.int64)
    n = num_classes + 1
    return np.bincount(g * n + p, minlength=n * n).reshape(n, n).astype(np.int64)


def _mean(values: Sequence[float | None], present: Sequence[bool], rule: str,
          size: int) -> float | None:
    picked = [v for v, p in zip(values, present) if p]
    if not picked:
        return None
    if rule == "present":
        return float(sum(picked) / len(picked))
    return float(sum(picked) / size)


def semantic_scores(confusion: np.ndarray, classes: Sequence[str], mean: str = "present",
                    groups: Mapping[str, Sequence[str]] | None = None) -> tuple[dict, list]:
    """Headline metrics and per-class rows of a (C + 1, C + 1) confusion matrix.

    classes: the C class names in matrix order. groups: name -> class names (head / common /
    tail), each scored with the same mean rule over its own classes. Returns (metrics, rows):
    metrics ``miou``, ``macc``, ``overall_acc``, ``n_points``, ``n_present_classes`` and
    ``<group>_miou`` / ``<group>_macc``; rows ``{"class", "iou", "acc", "support"}``.
    """
    if mean not in MEAN_RULES:
        raise ConfigError(where="--mean", expected=f"one of {', '.join(MEAN_RULES)}",
                          found=repr(mean), fix="present (ScanNet) or all (OpenScene)")
    cm = as_confusion(confusion, "confusion")
    C = len(classes)
    iou, acc, support = per_class_scores(cm, scored=range(C))
    iou, acc, support = iou[:C], acc[:C], support[:C]
    present = [int(s) > 0 for s in support]
    total = int(cm[:C].sum())
    metrics = {"miou": _mean(iou, present, mean, C), "macc": _mean(acc, present, mean, C),
               "overall_acc": float(np.trace(cm[:C, :C]) / total) if total else None,
               "n_points": total, "n_present_classes": int(sum(present))}
    index = {name: k for k, name in enumerate(classes)}
    for gname, names in (groups or {}).items():
        ks = [index[n] for n in names]
        metrics[f"{gname}_miou"] = _mean([iou[k] for k in ks], [present[k] for k in ks], mean,
                                         len(ks))
        metrics[f"{gname}_macc"] = _mean([acc[k] for k in ks], [present[k] for k in ks], mean,
                                         len(ks))
    rows = [{"class": classes[k], "iou": iou[k], "acc": acc[k], "support": int(support[k])}
            for k in range(C)]
    return metrics, rows
