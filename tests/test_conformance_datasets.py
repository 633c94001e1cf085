"""Conformance rows of the indoor RGB-D layouts (docs/conformance.md, registry
``indoor-layout``): a transformation of the files with a known effect has exactly that effect
(the exact read-back rows are tests/test_datasets_indoor.py and tests/test_synth_rgbd.py)."""
from __future__ import annotations

import json

import cv2
import numpy as np

from _indoor import replica_scene, scannet_frames, write_matrix
from vlrc_eval.datasets.replica import ReplicaDataset
from vlrc_eval.datasets.scannet import ScanNetDataset


def test_scannet_known_transformations_have_their_effect(tmp_path):
    poses, Kc, Kd, depth_mm = scannet_frames(tmp_path / "s", n=4, invalid=(2,))
    before = ScanNetDataset(tmp_path).sequence("s")
    d0 = before.gt_depth(1).depth
    folder = tmp_path / "s"
    cv2.imwrite(str(folder / "depth" / "1.png"), (depth_mm[1].astype(np.uint32) * 2)
                .clip(0, 65535).astype(np.uint16))
    (folder / "pose" / "0.txt").write_text("-inf -inf -inf -inf\n" * 4)
    M = np.eye(4)
    M[:3, :3] = Kd
    M[0, 0] *= 2
    M[1, 1] *= 2
    write_matrix(folder / "intrinsic" / "intrinsic_depth.txt", M)
    after = ScanNetDataset(tmp_path).sequence("s")
    keep = depth_mm[1] <= 32767  # no uint16 overflow
    np.testing.assert_array_equal(after.gt_depth(1).depth[keep], 2 * d0[keep])
    assert after.invalid_pose_frames.tolist() == [0, 2]
    np.testing.assert_array_equal(after.gt_poses()[[1, 3]], poses[[1, 3]])
    np.testing.assert_array_equal(after.gt_depth(0).K[[0, 1], [0, 1]], 2 * Kd[[0, 1], [0, 1]])
    np.testing.assert_array_equal(after.gt_intrinsics(0), Kc)


def test_replica_known_transformations_have_their_effect(tmp_path):
    cam = {"w": 16, "h": 8, "fx": 10.0, "fy": 10.0, "cx": 7.5, "cy": 3.5, "scale": 6553.5}
    (tmp_path / "cam_params.json").write_text(json.dumps({"camera": cam}))
    poses, raw = replica_scene(tmp_path, n=3, hw=(8, 16), invalid=())
    d0 = ReplicaDataset(tmp_path).sequence("room0").gt_depth(2).depth
    (tmp_path / "cam_params.json").write_text(json.dumps(
        {"camera": {**cam, "scale": 6553.5 / 2, "fx": 20.0, "fy": 20.0}}))
    traj = tmp_path / "room0" / "traj.txt"
    lines = traj.read_text().splitlines()
    lines[1] = " ".join(["nan"] * 16)
    traj.write_text("\n".join(lines) + "\n")
    s = ReplicaDataset(tmp_path).sequence("room0")
    np.testing.assert_allclose(s.gt_depth(2).depth, 2 * d0, rtol=1e-6, atol=0)
    assert s.invalid_pose_frames.tolist() == [1]
    np.testing.assert_array_equal(s.gt_poses()[[0, 2]], poses[[0, 2]])
    np.testing.assert_array_equal(s.gt_intrinsics(0)[[0, 1], [0, 1]], [20.0, 20.0])
