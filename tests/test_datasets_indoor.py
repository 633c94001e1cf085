"""The indoor RGB-D layouts (vlrc_eval/datasets/scannet.py, replica.py; docs/scannet-seg.md
"Input layouts"): the exact files read back exactly (poses, K, depth in metres, the invalid
poses counted), the scene points through seg3d's readers, and every bad input as one error."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from _indoor import replica_scene, scannet_frames, write_matrix
from vlrc_eval.datasets.replica import NICE_SLAM_CAMERA, ReplicaDataset
from vlrc_eval.datasets.scannet import ScanNetDataset
from vlrc_eval.errors import ConfigError, ConventionError, FileFormatError, ShapeError


@pytest.fixture
def scannet(tmp_path):
    truth = scannet_frames(tmp_path / "scene0000_00")
    return tmp_path, truth


# --- ScanNet ---------------------------------------------------------------------------------
def test_scannet_smoke_reads_back_exactly(scannet):
    root, (poses, Kc, Kd, depth_mm) = scannet
    ds = ScanNetDataset(root, "scannet20")
    assert ds.sequences() == ["scene0000_00"]
    s = ds.sequence("scene0000_00")
    assert s.frames().tolist() == [0, 1, 2, 3]
    assert s.image_hw == (12, 16) and s.depth_hw == (6, 8)
    np.testing.assert_array_equal(s.gt_poses(), poses)  # NaN where -inf, exact elsewhere
    assert s.invalid_pose_frames.tolist() == [2]
    np.testing.assert_array_equal(s.gt_intrinsics(0), Kc)
    for i in range(4):
        d = s.gt_depth(i)
        assert d.depth.dtype == np.float32 and d.depth.shape == (6, 8)
        np.testing.assert_array_equal(d.depth, depth_mm[i].astype(np.float32) / np.float32(1000))
        np.testing.assert_array_equal(d.K, Kd)
    assert s.image_path(1).name == "1.jpg"


def test_scannet_frames_are_numeric_order(tmp_path):
    scannet_frames(tmp_path / "s", n=12, invalid=())
    assert ScanNetDataset(tmp_path).sequence("s").frames().tolist() == list(range(12))


def test_scannet_fingerprint_follows_content(scannet):
    root, _ = scannet
    ds = ScanNetDataset(root)
    a = ds.fingerprint(["scene0000_00"])
    assert a == ScanNetDataset(root).fingerprint(["scene0000_00"])
    write_matrix(root / "scene0000_00" / "pose" / "1.txt", np.eye(4))
    assert ScanNetDataset(root).fingerprint(["scene0000_00"]) != a


def test_scannet_one_intrinsics_file_is_enough_at_one_size(tmp_path):
    _, Kc, _, _ = scannet_frames(tmp_path / "s", color_hw=(6, 8), depth_hw=(6, 8))
    (tmp_path / "s" / "intrinsic" / "intrinsic_depth.txt").unlink()
    s = ScanNetDataset(tmp_path).sequence("s")
    np.testing.assert_array_equal(s.gt_depth(0).K, Kc)


def test_scannet_exception_missing_intrinsics(scannet):
    root, _ = scannet
    for name in ("intrinsic_color.txt", "intrinsic_depth.txt"):
        (root / "scene0000_00" / "intrinsic" / name).unlink()
    with pytest.raises(FileFormatError, match=r"intrinsic: expected intrinsic_color.txt and "
                       r"intrinsic_depth.txt .*found neither.*--export_intrinsics"):
        ScanNetDataset(root).sequence("scene0000_00").gt_intrinsics(0)


def test_scannet_exception_sizes_differ_without_both_intrinsics(scannet):
    root, _ = scannet
    (root / "scene0000_00" / "intrinsic" / "intrinsic_depth.txt").unlink()
    with pytest.raises(FileFormatError, match=r"intrinsic_depth.txt: expected the K of each "
                       r"camera \(colour 16x12 and depth 8x6 images differ in size\), found no "
                       r"such file"):
        ScanNetDataset(root).sequence("scene0000_00").gt_depth(0)


def test_scannet_exception_pose_not_4x4(scannet):
    root, _ = scannet
    (root / "scene0000_00" / "pose" / "3.txt").write_text("1 0 0 0\n0 1 0 0\n0 0 1 0\n")
    with pytest.raises(FileFormatError, match=r"3.txt: expected a 4x4 camera-to-world pose: 4 "
                       r"rows of 4 numbers, found 3 rows of 4"):
        ScanNetDataset(root).sequence("scene0000_00").gt_poses()


def test_scannet_exception_pose_not_rigid(scannet):
    root, _ = scannet
    write_matrix(root / "scene0000_00" / "pose" / "0.txt", np.diag([2.0, 1, 1, 1]))
    with pytest.raises(ConventionError, match=r"0.txt \(pose 0\): expected an orthonormal"):
        ScanNetDataset(root).sequence("scene0000_00").gt_poses()


def test_scannet_exception_missing_depth_for_a_colour_frame(scannet):
    root, _ = scannet
    (root / "scene0000_00" / "depth" / "1.png").unlink()
    with pytest.raises(FileFormatError, match=r"depth/1.png: expected a depth image for every "
                       r"colour frame, found no such file \(1 of 4 colour frames have none\)"):
        ScanNetDataset(root).sequence("scene0000_00").frames()


def test_scannet_exception_missing_pose_file(scannet):
    root, _ = scannet
    (root / "scene0000_00" / "pose" / "0.txt").unlink()
    with pytest.raises(FileFormatError, match=r"pose/0.txt: expected the frame's 4x4 "
                       r"camera-to-world pose, found no such file"):
        ScanNetDataset(root).sequence("scene0000_00").gt_poses()


def test_scannet_exception_frame_of_another_size(scannet):
    root, _ = scannet
    cv2.imwrite(str(root / "scene0000_00" / "color" / "3.jpg"), np.zeros((5, 5, 3), np.uint8))
    s = ScanNetDataset(root).sequence("scene0000_00")
    with pytest.raises(ShapeError, match=r"3.jpg: expected a 16x12 colour image .*found 5x5"):
        s.image_path(3)
    cv2.imwrite(str(root / "scene0000_00" / "depth" / "3.png"), np.zeros((5, 5), np.uint16))
    with pytest.raises(ShapeError, match=r"3.png: expected a 8x6 depth image .*found 5x5"):
        s.gt_depth(3)


def test_scannet_exception_scene_without_gt_labels(scannet):
    root, _ = scannet
    with pytest.raises(FileFormatError, match=r"scene0000_00_vh_clean_2.0.010000.segs.json: "
                       r"expected the scene's ground-truth labels .*found no such file"):
        ScanNetDataset(root).sequence("scene0000_00").scene_points()


def test_scannet_exception_unknown_scene_and_benchmark(scannet):
    root, _ = scannet
    with pytest.raises(FileFormatError, match=r"expected a scene folder scene9/color/"):
        ScanNetDataset(root).sequence("scene9")
    with pytest.raises(ConfigError, match=r"--benchmark: expected one of scannet20, scannet200"):
        ScanNetDataset(root, "replica")
    with pytest.raises(FileFormatError, match=r"expected ScanNet scene folders with exported "
                       r"frames"):
        ScanNetDataset(root / "scene0000_00").sequences()


def test_scannet_scene_points_equal_seg3d_readers(tmp_path):
    """scene_points() gives the vertices and the ids seg3d's --gt scans/ reads (the same
    readers), for both label spaces; the benchmark object itself is accepted."""
    from vlrc_eval.protocols.common.bench3d import benchmark, ground_truth
    from vlrc_eval.protocols.synth.room import categories
    from vlrc_eval.synth.room import make_room
    from vlrc_eval.synth.room_writer import write_label_map, write_scannet_scene

    names, nyu40 = categories()
    ids = {v: k for k, v in names.items()}
    room = make_room(np.random.default_rng(0), [("floor", ids["floor"]), ("wall", ids["wall"])],
                     [ids["chair"], ids["table"], ids["lamp"]], n_objects=3, n_stuff=100,
                     points_per_object=(50, 80), unannotated=20)
    write_scannet_scene(tmp_path, "scene0000_00", room.xyz, room.labels, room.instances, names,
                        nyu40)
    write_label_map(tmp_path / "scannetv2-labels.combined.tsv", names, nyu40)
    scannet_frames(tmp_path / "scene0000_00", n=2)
    for name in ("scannet20", "scannet200"):
        p = ScanNetDataset(tmp_path, benchmark(name)).sequence("scene0000_00").scene_points()
        np.testing.assert_array_equal(p.xyz, room.xyz.astype(np.float64))
        paths, read = ground_truth(tmp_path, name, "semantic")
        np.testing.assert_array_equal(p.labels, read(paths["scene0000_00"]))
        paths, read = ground_truth(tmp_path, name, "instance")
        np.testing.assert_array_equal(p.instances, read(paths["scene0000_00"]))
    p200 = ScanNetDataset(tmp_path, "scannet200").sequence("scene0000_00").scene_points()
    np.testing.assert_array_equal(p200.labels, room.labels)


# --- Replica ---------------------------------------------------------------------------------
def test_replica_smoke_nice_slam_camera(tmp_path):
    poses, raw = replica_scene(tmp_path, n=3)
    ds = ReplicaDataset(tmp_path)
    assert ds.sequences() == ["room0"]
    s = ds.sequence("room0")
    assert s.frames().tolist() == [0, 1, 2] and s.image_hw == (680, 1200)
    np.testing.assert_array_equal(s.gt_poses(), poses)
    assert s.invalid_pose_frames.tolist() == [1]
    K = np.array([[600.0, 0, 599.5], [0, 600.0, 339.5], [0, 0, 1]])
    np.testing.assert_array_equal(s.gt_intrinsics(0), K)
    d = s.gt_depth(2)
    np.testing.assert_array_equal(d.depth, raw[2].astype(np.float32) / np.float32(6553.5))
    np.testing.assert_array_equal(d.K, K)
    assert s.camera["source"] == "NICE-SLAM configs/Replica/replica.yaml"


def test_replica_cam_params_json_overrides(tmp_path):
    cam = {"w": 64, "h": 32, "fx": 40.0, "fy": 41.0, "cx": 31.5, "cy": 15.5, "scale": 1000.0}
    (tmp_path / "cam_params.json").write_text(json.dumps({"camera": cam}))
    _, raw = replica_scene(tmp_path, n=2, hw=(32, 64), invalid=())
    s = ReplicaDataset(tmp_path).sequence("room0")
    np.testing.assert_array_equal(s.gt_intrinsics(0), [[40, 0, 31.5], [0, 41, 15.5], [0, 0, 1]])
    np.testing.assert_array_equal(s.gt_depth(1).depth, raw[1].astype(np.float32) / 1000)
    assert s.invalid_pose_frames.size == 0


def test_replica_exception_other_size_than_camera(tmp_path):
    replica_scene(tmp_path, n=2, hw=(32, 64))
    s = ReplicaDataset(tmp_path).sequence("room0")
    with pytest.raises(ShapeError, match=r"depth000000.png: expected a 1200x680 depth image "
                       r"\(the camera of NICE-SLAM configs/Replica/replica.yaml\), found 64x32"):
        s.gt_depth(0)
    with pytest.raises(ShapeError, match=r"frame000001.jpg: expected a 1200x680 colour image"):
        s.image_path(1)


def test_replica_exception_short_traj_and_bad_cam_params(tmp_path):
    replica_scene(tmp_path, n=2, hw=(8, 8))
    traj = tmp_path / "room0" / "traj.txt"
    traj.write_text(traj.read_text().splitlines()[0] + "\n")
    with pytest.raises(FileFormatError, match=r"traj.txt: expected a pose line for every frame "
                       r"\(frame 1 needs 2 lines\), found 1 lines"):
        ReplicaDataset(tmp_path).sequence("room0").gt_poses()
    (tmp_path / "cam_params.json").write_text(json.dumps({"camera": {"w": 8}}))
    with pytest.raises(FileFormatError, match=r"cam_params.json: expected \{\"camera\""):
        ReplicaDataset(tmp_path).sequence("room0").gt_intrinsics(0)


def test_replica_exception_missing_depth_and_gt(tmp_path):
    replica_scene(tmp_path, n=2, hw=(8, 8))
    with pytest.raises(FileFormatError, match=r"semantic/room0.txt: expected the scene's "
                       r"ground-truth label ids"):
        ReplicaDataset(tmp_path).sequence("room0").scene_points()
    (tmp_path / "room0" / "results" / "depth000001.png").unlink()
    with pytest.raises(FileFormatError, match=r"depth000001.png: expected a depth image for "
                       r"every colour frame"):
        ReplicaDataset(tmp_path).sequence("room0").frames()
    with pytest.raises(ConfigError, match=r"expected replica for Replica scenes"):
        ReplicaDataset(tmp_path, "scannet20")


def test_nice_slam_camera_constants():
    """NICE-SLAM configs/Replica/replica.yaml (cvg/nice-slam at 645b53a): cam H 680, W 1200,
    fx fy 600, cx 599.5, cy 339.5, png_depth_scale 6553.5."""
    assert NICE_SLAM_CAMERA == {"w": 1200, "h": 680, "fx": 600.0, "fy": 600.0, "cx": 599.5,
                                "cy": 339.5, "scale": 6553.5}


# --- the remaining error paths ---------------------------------------------------------------
def test_scannet_exception_bad_K_and_no_frames(scannet):
    root, _ = scannet
    M = np.eye(4)
    M[0, 0] = -5.0
    write_matrix(root / "scene0000_00" / "intrinsic" / "intrinsic_color.txt", M)
    with pytest.raises(FileFormatError, match=r"intrinsic_color.txt: expected a pinhole K "
                       r"\(fx, fy > 0, last row 0 0 1\), found fx -5"):
        ScanNetDataset(root).sequence("scene0000_00").gt_intrinsics(0)
    for p in (root / "scene0000_00" / "color").iterdir():
        p.unlink()
    with pytest.raises(FileFormatError, match=r"color: expected colour frames <i>.jpg .*found "
                       r"none"):
        ScanNetDataset(root).sequence("scene0000_00").frames()


def test_scannet_exception_labels_of_another_mesh(tmp_path):
    from vlrc_eval.protocols.synth.room import categories
    from vlrc_eval.synth.room_writer import _write_vertex_ply, write_label_map, write_scannet_scene

    names, nyu40 = categories()
    ids = {v: k for k, v in names.items()}
    labels = np.full(50, ids["chair"])
    write_scannet_scene(tmp_path, "s", np.zeros((50, 3), np.float32), labels, labels * 1000 + 1,
                        names, nyu40)
    write_label_map(tmp_path / "scannetv2-labels.combined.tsv", names, nyu40)
    _write_vertex_ply(tmp_path / "s" / "s_vh_clean_2.ply", np.zeros((49, 3), np.float32), {})
    scannet_frames(tmp_path / "s", n=1, invalid=())
    with pytest.raises(ShapeError, match=r"expected one of the ground-truth labels per vertex "
                       r"of s_vh_clean_2.ply \(49\), found 50"):
        ScanNetDataset(tmp_path, "scannet200").sequence("s").scene_points()


def test_replica_exception_camera_values_and_layout(tmp_path):
    replica_scene(tmp_path, n=1, hw=(8, 8))
    (tmp_path / "cam_params.json").write_text("{not json")
    with pytest.raises(FileFormatError, match=r"cam_params.json: expected JSON"):
        ReplicaDataset(tmp_path).sequence("room0").gt_intrinsics(0)
    cam = {"w": 8, "h": 8, "fx": 0.0, "fy": 1.0, "cx": 3.5, "cy": 3.5, "scale": 1.0}
    (tmp_path / "cam_params.json").write_text(json.dumps({"camera": cam}))
    with pytest.raises(FileFormatError, match=r"expected positive w, h \(integers\), fx, fy, "
                       r"scale, found w 8, h 8, fx 0"):
        ReplicaDataset(tmp_path).sequence("room0").gt_intrinsics(0)
    with pytest.raises(FileFormatError, match=r"expected a scene folder room9/traj.txt"):
        ReplicaDataset(tmp_path).sequence("room9")
    with pytest.raises(FileFormatError, match=r"expected Replica scene folders"):
        ReplicaDataset(tmp_path / "room0").sequences()
    with pytest.raises(FileFormatError, match=r"expected a folder of Replica scenes"):
        ReplicaDataset(tmp_path / "nowhere")


def test_replica_scene_points_and_count_mismatch(tmp_path):
    from vlrc_eval.synth.room_writer import write_ids, write_mesh_ply

    replica_scene(tmp_path, n=1, hw=(8, 8))
    xyz = np.random.default_rng(0).random((30, 3)).astype(np.float32)
    write_mesh_ply(tmp_path / "room0_mesh.ply", xyz, np.array([[0, 1, 2]]))
    labels = np.arange(30) % 4 + 3
    write_ids(tmp_path / "gt" / "replica" / "semantic" / "room0.txt", labels)
    p = ReplicaDataset(tmp_path).sequence("room0").scene_points()
    np.testing.assert_array_equal(p.xyz, xyz.astype(np.float64))
    np.testing.assert_array_equal(p.labels, labels)
    assert p.instances is None
    write_ids(tmp_path / "gt" / "replica" / "instance" / "room0.txt", labels[:29] * 1000)
    with pytest.raises(ShapeError, match=r"instance/room0.txt: expected one id per vertex of "
                       r"room0_mesh.ply \(30\), found 29 lines"):
        ReplicaDataset(tmp_path).sequence("room0").scene_points()


def test_jpeg_size_reads_the_header_only(tmp_path):
    from vlrc_eval.io.images import jpeg_size

    cv2.imwrite(str(tmp_path / "a.jpg"), np.zeros((7, 13, 3), np.uint8))
    assert jpeg_size(tmp_path / "a.jpg") == (13, 7)
    data = (tmp_path / "a.jpg").read_bytes()
    (tmp_path / "cut.jpg").write_bytes(data[:20])
    assert jpeg_size(tmp_path / "cut.jpg") is None
    cv2.imwrite(str(tmp_path / "b.png"), np.zeros((7, 13), np.uint8))
    assert jpeg_size(tmp_path / "b.png") is None and jpeg_size(tmp_path / "none.jpg") is None


def test_scannet_frames_exported_beside_the_scans(tmp_path):
    """frames=: the exported frames in their own folder, meshes and annotations in scans/."""
    from vlrc_eval.protocols.synth.room import categories
    from vlrc_eval.synth.room_writer import write_label_map, write_scannet_scene

    names, nyu40 = categories()
    ids = {v: k for k, v in names.items()}
    labels = np.repeat([ids["chair"], ids["wall"]], 20)
    xyz = np.random.default_rng(0).random((40, 3)).astype(np.float32)
    write_scannet_scene(tmp_path / "scans", "scene0001_00", xyz, labels, labels * 1000 + 1,
                        names, nyu40)
    write_label_map(tmp_path / "scans" / "scannetv2-labels.combined.tsv", names, nyu40)
    poses, _, _, _ = scannet_frames(tmp_path / "export" / "scene0001_00", n=3, invalid=())
    ds = ScanNetDataset(tmp_path / "scans", "scannet200", frames=tmp_path / "export")
    assert ds.sequences() == ["scene0001_00"]
    s = ds.sequence("scene0001_00")
    np.testing.assert_array_equal(s.gt_poses(), poses)
    p = s.scene_points()
    np.testing.assert_array_equal(p.xyz, xyz.astype(np.float64))
    np.testing.assert_array_equal(p.labels, labels)
    assert ds.fingerprint(["scene0001_00"]) != ScanNetDataset(
        tmp_path / "export", "scannet200").fingerprint(["scene0001_00"])  # the mesh counts
    with pytest.raises(FileFormatError, match=r"expected a folder of ScanNet scenes, found no "
                       r"such folder"):
        ScanNetDataset(tmp_path / "scans", frames=tmp_path / "nowhere")
