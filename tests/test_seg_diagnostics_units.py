"""Units of kitti-seg's diagnostics: coverage counts, unseen points counted as wrong, the
one-hot label maps of the oracle, the ladder's geometry pieces."""
from __future__ import annotations

import numpy as np
import pytest

from vlrc_eval.geometry.lifting import FeatureMap
from vlrc_eval.metrics.confusion import per_class_scores, segmentation_scores
from vlrc_eval.metrics.coverage import (RANGE_BINS_M, VIEW_BINS, add_points, coverage_jsonable,
                                        coverage_metrics, empty_coverage, merge_coverage)


def _points(rng, n, C=5, window=10):
    gt = rng.integers(0, C, n)
    pred = np.where(rng.random(n) < 0.6, gt, rng.integers(0, C, n))
    n_views = rng.integers(0, window + 1, n)
    target_only = n_views <= 1
    range_m = rng.uniform(0, 70, n)
    range_m[:4] = [0.0, 10.0, 20.0, 40.0]  # lower edges are inclusive
    return gt, pred, n_views, target_only, range_m


def test_coverage_counts_equal_a_plain_count():
    rng = np.random.default_rng(0)
    C = 5
    gt, pred, n_views, target_only, range_m = _points(rng, 3000, C)
    cov = empty_coverage(10, C)
    add_points(cov, gt, pred, n_views, target_only, range_m)
    hist = [0] * 11
    by_range = {name: np.zeros((C, C), int) for name, _, _ in RANGE_BINS_M}
    by_views = {name: np.zeros((C, C), int) for name, _, _ in VIEW_BINS}
    for g, p, k, r in zip(gt, pred, n_views, range_m):
        hist[k] += 1
        if k == 0:
            continue
        rb = "0-10 m" if r < 10 else "10-20 m" if r < 20 else "20-40 m" if r < 40 else ">40 m"
        vb = "1" if k == 1 else "2-4" if k <= 4 else "5-9" if k <= 9 else "10+"
        by_range[rb][g, p] += 1
        by_views[vb][g, p] += 1
    assert cov["views"].tolist() == hist
    assert cov["target_only"] == int(target_only.sum())
    for name in by_range:
        assert np.array_equal(cov["by_range"][name], by_range[name]), name
    for name in by_views:
        assert np.array_equal(cov["by_views"][name], by_views[name]), name
    m = coverage_metrics(coverage_jsonable(cov))
    assert m["unseen"] == hist[0]
    assert m["target_only_share"] == pytest.approx(target_only.sum() / 3000)
    assert m["by_range"]["0-10 m"] == segmentation_scores(by_range["0-10 m"])


def test_coverage_merge_is_one_pass():
    rng = np.random.default_rng(1)
    a, b = _points(rng, 500), _points(rng, 700)
    one = empty_coverage(10, 5)
    parts = []
    for pts in (a, b):
        add_points(one, *pts)
        part = empty_coverage(10, 5)
        add_points(part, *pts)
        parts.append(coverage_jsonable(part))
    assert merge_coverage(parts) == coverage_jsonable(one)


def test_missed_points_count_as_wrong():
    cm = np.array([[8, 2], [1, 9]])
    missed = np.array([5, 0])
    iou, acc, support = per_class_scores(cm, missed=missed)
    assert support.tolist() == [15, 10]
    assert iou[0] == pytest.approx(8 / (8 + 2 + 1 + 5))
    assert acc[0] == pytest.approx(8 / 15)
    assert iou[1] == pytest.approx(9 / (9 + 1 + 2))
    s = segmentation_scores(cm, missed=missed)
    assert s["overall_acc"] == pytest.approx(17 / 25) and s["n_points"] == 25
    iou, acc, _ = per_class_scores(cm, scored=[1])
    assert iou[0] is None and acc[0] is None and iou[1] is not None


def test_one_hot_label_map_samples_one_hot_and_abstains():
    labels = np.array([[0, 1, 255], [2, 2, 1]], np.uint8)
    fmap = FeatureMap.from_labels(labels, 3, (2, 3))
    assert fmap.table.shape == (4, 3)
    got = fmap.sample(np.array([0.0, 1.0, 2.0, 0.5]), np.array([0.0, 0.0, 0.0, 1.0]))
    np.testing.assert_array_equal(got[:3], [[1, 0, 0], [0, 1, 0], [0, 0, 0]])
    np.testing.assert_allclose(got[3], [0, 0, 1])  # between two pixels of class 2
    half = fmap.sample(np.array([0.5]), np.array([0.0]))[0]
    np.testing.assert_allclose(half, [0.5, 0.5, 0])


def test_dataset_poses_moved_to_camera_2_are_the_synth_gt(tmp_path):
    from vlrc_eval.datasets.kitti import KittiDataset
    from vlrc_eval.io.dumps import PredictionDump
    from vlrc_eval.protocols.kitti_seg.ladder import depth_scale
    from vlrc_eval.protocols.synth import SynthConfig, SynthJob, run
    from vlrc_eval.errors import FileFormatError

    root = tmp_path / "s"
    run(SynthJob(root, SynthConfig(frames=4, width=96, height=32, lidar_azimuth=64)))
    got = KittiDataset(root).sequence("00").gt_poses()
    gt = PredictionDump.open(root / "gt" / "00", "00").poses
    np.testing.assert_allclose(got, gt, atol=1e-9)
    times = root / "sequences" / "00" / "times.txt"
    times.write_text(times.read_text() + "0.4\n")  # 5 frames, 4 poses
    with pytest.raises(FileFormatError, match=r"00\.txt.*5 poses"):
        KittiDataset(root).sequence("00").gt_poses()
    (root / "poses" / "00.txt").unlink()
    assert KittiDataset(root).sequence("00").gt_poses() is None
    assert depth_scale(np.array([2.0, 4.0, 6.0, 1.0]), np.array([1.0, 1.0, 2.0, np.nan])) == 3.0
    assert depth_scale(np.array([1.0]), np.array([0.0])) is None
