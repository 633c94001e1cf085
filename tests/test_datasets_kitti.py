"""datasets/kitti.py: the KITTI layout behind the dataset interface (docs/design.md section 8,
"Datasets"), on the tiny synthetic street (conftest ``tiny_street``: 3 frames, 160x48).

Every number is checked against a plain reference written here: the projection of section 3
(``p = P2 @ Tr @ [x y z 1]``, z > 0, rounded pixel inside the image) as a per-point loop, and
the synth's own ground truth (its GT dump holds camera 2's poses and K).
"""
import shutil

import numpy as np
import pytest

from vlrc_eval.cityscapes import IGNORE
from vlrc_eval.datasets.evalset import write_frame, write_manifest
from vlrc_eval.datasets.kitti import KittiDataset, dataset_fingerprint
from vlrc_eval.datasets.pseudo_labels import PseudoLabels
from vlrc_eval.datasets.semantic_kitti import learning_map
from vlrc_eval.errors import ConfigError, FileFormatError
from vlrc_eval.io.dumps import PredictionDump
from vlrc_eval.io.evalset import EvalPoints
from vlrc_eval.io.kitti import read_calib, read_velodyne
from vlrc_eval.io.labels import read_label_png


def _reference_points(root, frame, labels_of):
    """The plain rule, point by point: (u, v, label, z, x, y, z_velo) of the kept points in
    row-major pixel order (stable within a pixel)."""
    calib = read_calib(root / "sequences" / "00" / "calib.txt")
    M = calib.projection("P2") @ calib.velo_to_cam0()
    scan = read_velodyne(root / "sequences" / "00" / "velodyne" / f"{frame:06d}.bin")
    rows = []
    for k, (x, y, z, _) in enumerate(scan.astype(np.float64)):
        p = M @ np.array([x, y, z, 1.0])
        if not p[2] > 0:
            continue
        u, v = int(np.round(p[0] / p[2])), int(np.round(p[1] / p[2]))
        if not (0 <= u < 160 and 0 <= v < 48):
            continue
        label = int(labels_of(k, u, v))
        if label != IGNORE:
            rows.append((v * 160 + u, k, u, v, label, p[2], x, y, z))
    rows.sort(key=lambda r: (r[0], r[1]))
    return rows


def test_sequence_frames_images_and_ground_truth(tiny_street):
    seq = KittiDataset(tiny_street).sequence("00")
    assert KittiDataset(tiny_street).sequences() == ["00"]
    np.testing.assert_array_equal(seq.frames(), [0, 1, 2])
    assert seq.image_hw == (48, 160)
    assert seq.image_path(2) == tiny_street / "sequences" / "00" / "image_2" / "000002.png"
    gt = PredictionDump.open(tiny_street / "gt" / "00", "00")
    np.testing.assert_allclose(seq.gt_poses(), gt.poses, atol=1e-9)
    np.testing.assert_allclose(seq.gt_intrinsics(0), gt.intrinsics[0], rtol=1e-12)
    assert seq.gt_depth(0) is None  # KITTI's depth ground truth is made by make-gt kitti-depth
    with pytest.raises(FileFormatError, match="000003.png, found no such file"):
        seq.image_path(3)
    with pytest.raises(FileFormatError, match="sequences/07: expected a KITTI odometry "
                       "sequence folder"):
        KittiDataset(tiny_street).sequence("07")


def test_frame_points_with_pseudo_labels_are_the_plain_rule(tiny_street):
    labels = read_label_png(tiny_street / "labels" / "00" / "000001.png")
    pts = KittiDataset(tiny_street, pseudo=PseudoLabels(tiny_street / "labels")) \
        .sequence("00").frame_points(1)
    ref = _reference_points(tiny_street, 1, lambda k, u, v: labels[v, u])
    assert len(ref) > 100
    np.testing.assert_array_equal(pts.uv, [[r[2], r[3]] for r in ref])
    np.testing.assert_array_equal(pts.labels, [r[4] for r in ref])
    assert pts.labels.dtype == np.int64 and pts.uv.dtype == np.int64
    np.testing.assert_allclose(pts.z, [r[5] for r in ref], rtol=1e-12)
    np.testing.assert_allclose(pts.xyz, [r[6:] for r in ref], rtol=1e-12)
    np.testing.assert_array_equal(pts.label_map, labels)


def test_frame_points_with_semantic_kitti_labels(tiny_street):
    raw = np.fromfile(tiny_street / "sequences" / "00" / "labels" / "000000.label", "<u4")
    lut = learning_map().lut
    pts = KittiDataset(tiny_street, lidar_labels=tiny_street).sequence("00").frame_points(0)
    ref = _reference_points(tiny_street, 0, lambda k, u, v: lut[raw[k] & 0xFFFF])
    np.testing.assert_array_equal(pts.labels, [r[4] for r in ref])
    np.testing.assert_array_equal(pts.uv, [[r[2], r[3]] for r in ref])
    assert pts.label_map is None
    # with_label_map reads the pseudo labels too (the pictures), the points unchanged
    both = KittiDataset(tiny_street, pseudo=PseudoLabels(tiny_street / "labels"),
                        lidar_labels=tiny_street).sequence("00")
    again = both.frame_points(0, with_label_map=True)
    np.testing.assert_array_equal(again.labels, pts.labels)
    assert again.label_map.shape == (48, 160)


def test_frame_points_of_an_eval_set_and_its_fingerprint(tiny_street, tmp_path):
    uv = np.array([[5, 40], [3, 2], [159, 47]])  # stored out of row-major order
    write_frame(tmp_path, "00", 0, EvalPoints(uv, np.array([7, 0, 13], np.uint8),
                                              np.array([4.0, 2.0, 9.5], np.float32)))
    write_manifest(tmp_path, {"00": {"image_hw": [48, 160], "frames": [0]}}, {})
    dataset = KittiDataset(tiny_street, evalset=tmp_path)
    pts = dataset.sequence("00").frame_points(0)
    np.testing.assert_array_equal(pts.uv, [[3, 2], [5, 40], [159, 47]])
    np.testing.assert_array_equal(pts.labels, [0, 7, 13])
    np.testing.assert_array_equal(pts.z, [2.0, 4.0, 9.5])
    assert pts.xyz is None and pts.label_map is None
    assert dataset.fingerprint(["00"]) == dataset_fingerprint(tiny_street, ["00"], tmp_path)
    assert dataset.fingerprint(["00"]) != KittiDataset(tiny_street).fingerprint(["00"])


def test_frame_points_need_a_source(tiny_street):
    from vlrc_eval.datasets.kitti import KittiSequence

    with pytest.raises(ConfigError, match="expected pseudo labels .*found none"):
        KittiDataset(tiny_street).sequence("00").frame_points(0)
    with pytest.raises(ConfigError, match="expected a source of scored points"):
        KittiSequence(tiny_street, "00").frame_points(0)


def test_missing_calibration_and_poses(tiny_street, tmp_path):
    root = tmp_path / "k"
    shutil.copytree(tiny_street / "sequences", root / "sequences")
    (root / "sequences" / "00" / "calib.txt").unlink()
    seq = KittiDataset(root).sequence("00")
    assert seq.gt_poses() is None  # no ROOT/poses/00.txt: KITTI publishes 00-10 only
    with pytest.raises(FileFormatError, match="calib.txt: expected a KITTI calib.txt, found no "
                       "such file"):
        seq.gt_intrinsics(0)
