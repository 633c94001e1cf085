"""Confusion matrices and the segmentation scores of docs/design.md section 5 step 6. Numpy only.

Rows are ground truth, columns prediction, int64 counts. IoU_k = TP / (TP + FP + FN), undefined
(None) when the union is 0; Acc_k = TP / (TP + FN), undefined when class k has no ground-truth
point. mIoU and mAcc are the means over the defined classes; overall accuracy is
trace / total (undefined for an empty matrix). Shards merge by adding matrices.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from .._checks import check_shape
from ..errors import ShapeError


def confusion_matrix(gt: np.ndarray, pred: np.ndarray, num_classes: int,
                     ignore_index: int | None = 255) -> np.ndarray:
    """Count (gt, pred) pairs.

    gt: (N,) int class ids in 0..C-1 (``ignore_index`` entries are dropped).
    pred: (N,) int class ids in 0..C-1. Returns (C, C) int64, rows gt, columns prediction.
    """
    gt = np.asarray(gt).reshape(-1)
    pred = np.asarray(pred).reshape(-1)
    if gt.shape != pred.shape:
        raise ShapeError(expected="as many predictions as ground-truth labels",
                         found=f"{pred.size} predictions, {gt.size} labels",
                         fix="score one prediction per point")
    if ignore_index is not None:
        keep = gt != ignore_index
        gt, pred = gt[keep], pred[keep]
    gt = gt.astype(np.int64)
    pred = pred.astype(np.int64)
    for name, arr in (("ground-truth labels", gt), ("predictions", pred)):
        if arr.size and (arr.min() < 0 or arr.max() >= num_classes):
            raise ShapeError(expected=f"{name} in 0..{num_classes - 1}",
                             found=f"values {int(arr.min())}..{int(arr.max())}",
                             fix="map the labels to trainIds (255 = ignore)")
    flat = np.bincount(gt * num_classes + pred, minlength=num_classes * num_classes)
    return flat.reshape(num_classes, num_classes).astype(np.int64)


def as_confusion(matrix, where: str | None = None) -> np.ndarray:
    """Validate a confusion matrix (e.g. from a result's state): (C, C) non-negative ints."""
    arr = np.asarray(matrix)
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
        raise ShapeError(where=where, expected="a square confusion matrix",
                         found=f"shape {arr.shape}", fix="pass an unmodified result")
    if arr.size and (arr.dtype.kind not in "iu" and not np.all(arr == np.round(arr))):
        raise ShapeError(where=where, expected="integer counts", found=f"dtype {arr.dtype}",
                         fix="pass an unmodified result")
    arr = arr.astype(np.int64)
    if arr.size and arr.min() < 0:
        raise ShapeError(where=where, expected="non-negative counts", found="negative entries",
                         fix="pass an unmodified result")
    return arr


def add_confusions(matrices: Sequence[np.ndarray]) -> np.ndarray:
    """Sum of (C, C) int64 matrices (the merge of shards)."""
    out = None
    for m in matrices:
        m = as_confusion(m)
        if out is None:
            out = m.copy()
        else:
            check_shape(m, out.shape, "confusion matrix")
            out += m
    if out is None:
        raise ShapeError(expected="at least one confusion matrix", found="none",
                         fix="pass the shard results")
    return out


def per_class_scores(confusion: np.ndarray, scored: Sequence[int] | None = None,
                     missed: np.ndarray | None = None) -> tuple[list, list, np.ndarray]:
    """IoU and accuracy of each class.

    confusion: (C, C) int64. scored: the classes the ground truth can carry (None: all);
    the others are undefined (None), e.g. sky on LiDAR labels: a prediction of such a class
    still counts against the true class of its point. Returns iou (C,) list of float or None,
    acc (C,) list of float or None, support (C,) int64 ground-truth points per class.
    missed: (C,) int64 ground-truth points per class that got no prediction at all (counted as
    wrong: false negatives of their class, false positives of none; OpenScene's rule for
    points without a feature); included in ``support``.
    """
    cm = as_confusion(confusion)
    tp = np.diag(cm)
    support = cm.sum(axis=1)
    if missed is not None:
        support = support + np.asarray(missed, dtype=np.int64)
    predicted = cm.sum(axis=0)
    union = support + predicted - tp
    iou = [float(tp[k] / union[k]) if union[k] > 0 else None for k in range(len(tp))]
    acc = [float(tp[k] / support[k]) if support[k] > 0 else None for k in range(len(tp))]
    if scored is not None:
        keep = set(int(k) for k in scored)
        iou = [v if k in keep else None for k, v in enumerate(iou)]
        acc = [v if k in keep else None for k, v in enumerate(acc)]
    return iou, acc, support


def _mean_defined(values: Sequence[float | None]) -> float | None:
    defined = [v for v in values if v is not None]
    return float(np.mean(defined)) if defined else None


def segmentation_scores(confusion: np.ndarray, scored: Sequence[int] | None = None,
                        missed: np.ndarray | None = None) -> dict:
    """miou, macc, overall_acc (None when undefined) and n_points of a (C, C) int64 matrix
    (``scored``, ``missed``: as :func:`per_class_scores`; missed points count in n_points)."""
    cm = as_confusion(confusion)
    iou, acc, _ = per_class_scores(cm, scored, missed)
    total = int(cm.sum()) + (int(np.sum(missed)) if missed is not None else 0)
    return {"miou": _mean_defined(iou), "macc": _mean_defined(acc),
            "overall_acc": float(np.trace(cm) / total) if total else None, "n_points": total}
