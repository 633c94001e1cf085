"""metrics.confusion against a plain per-point implementation."""
import numpy as np
import pytest

from vlrc_eval.errors import ShapeError
from vlrc_eval.metrics.confusion import (add_confusions, as_confusion, confusion_matrix,
                                         per_class_scores, segmentation_scores)


def _plain(gt, pred, c):
    cm = [[0] * c for _ in range(c)]
    for g, p in zip(gt, pred):
        if g != 255:
            cm[g][p] += 1
    ious, accs = [], []
    for k in range(c):
        tp = cm[k][k]
        fn = sum(cm[k]) - tp
        fp = sum(cm[r][k] for r in range(c)) - tp
        ious.append(tp / (tp + fp + fn) if tp + fp + fn else None)
        accs.append(tp / (tp + fn) if tp + fn else None)
    return np.array(cm), ious, accs


def test_against_plain_implementation():
    rng = np.random.default_rng(0)
    gt = rng.integers(0, 6, 2000)
    gt[rng.random(2000) < 0.1] = 255
    gt[gt == 4] = 3  # class 4 has no GT point
    pred = rng.integers(0, 5, 2000)  # class 5 is never predicted; 4 is (FP only)
    cm = confusion_matrix(gt, pred, 7)
    assert cm.dtype == np.int64
    ref, ious, accs = _plain(gt, pred, 7)
    np.testing.assert_array_equal(cm, ref)
    iou, acc, support = per_class_scores(cm)
    assert acc[4] is None and iou[4] == 0.0  # predicted but absent: IoU 0, Acc undefined
    assert iou[6] is None and acc[6] is None  # never seen: both undefined
    for a, b in zip(iou + acc, ious + accs):
        assert (a is None and b is None) or a == pytest.approx(b)
    s = segmentation_scores(cm)
    assert s["miou"] == pytest.approx(np.mean([v for v in ious if v is not None]))
    assert s["macc"] == pytest.approx(np.mean([v for v in accs if v is not None]))
    keep = gt != 255
    assert s["overall_acc"] == pytest.approx(np.mean(gt[keep] == pred[keep]))
    assert s["n_points"] == keep.sum()


def test_merge_equals_one_pass():
    rng = np.random.default_rng(0)
    gt, pred = rng.integers(0, 19, 5000), rng.integers(0, 19, 5000)
    parts = [confusion_matrix(gt[i::3], pred[i::3], 19) for i in range(3)]
    np.testing.assert_array_equal(add_confusions(parts[::-1]), confusion_matrix(gt, pred, 19))


def test_empty_is_undefined():
    s = segmentation_scores(np.zeros((3, 3), np.int64))
    assert s == {"miou": None, "macc": None, "overall_acc": None, "n_points": 0}


def test_errors():
    with pytest.raises(ShapeError, match="ground-truth labels in 0..18"):
        confusion_matrix(np.array([19]), np.array([0]), 19)
    with pytest.raises(ShapeError, match="predictions in 0..18"):
        confusion_matrix(np.array([1]), np.array([-1]), 19)
    with pytest.raises(ShapeError, match="as many predictions"):
        confusion_matrix(np.array([1, 2]), np.array([0]), 19)
    with pytest.raises(ShapeError, match="square confusion matrix"):
        as_confusion(np.zeros((2, 3)))
    with pytest.raises(ShapeError, match="non-negative counts"):
        as_confusion(-np.ones((2, 2)))
    with pytest.raises(ShapeError, match="integer counts"):
        as_confusion(np.full((2, 2), 0.5))
    with pytest.raises(ShapeError, match="at least one confusion matrix"):
        add_confusions([])
    with pytest.raises(ShapeError, match="confusion matrix of shape"):
        add_confusions([np.zeros((2, 2), int), np.zeros((3, 3), int)])


from hypothesis import given, settings, strategies as st  # noqa: E402


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 18), st.integers(0, 18)), min_size=0, max_size=200),
       st.integers(1, 5), st.randoms(use_true_random=False))
def test_property_merge_order_does_not_matter(pairs, parts, rnd):
    gt = np.array([p[0] for p in pairs], dtype=np.int64)
    pred = np.array([p[1] for p in pairs], dtype=np.int64)
    shards = [confusion_matrix(gt[i::parts], pred[i::parts], 19) for i in range(parts)]
    rnd.shuffle(shards)
    merged = add_confusions(shards)
    np.testing.assert_array_equal(merged, confusion_matrix(gt, pred, 19))
    assert segmentation_scores(merged) == segmentation_scores(confusion_matrix(gt, pred, 19))
