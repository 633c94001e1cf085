"""KITTI LiDAR/velodyne, label folders, PLY and evaluation-set files used by kitti-seg."""
import numpy as np
import pytest

from _seg_scenes import K, TR, T2, write_png
from vlrc_eval.errors import FileFormatError, ShapeError
from vlrc_eval.datasets.evalset import read_frame, read_manifest, write_frame, write_manifest
from vlrc_eval.datasets.kitti import (image_paths, list_kitti_sequences, sequence_dir,
                                      sequence_length)
from vlrc_eval.io.evalset import EvalPoints as FramePoints
from vlrc_eval.io.kitti import project_lidar, read_times, read_velodyne
from vlrc_eval.io.labels import check_labels, read_label_png, write_label_png
from vlrc_eval.io.pointclouds import palette_colors, read_ply, write_ply

P2 = np.concatenate([K, (K @ T2)[:, None]], axis=1)


def test_velodyne_reader(tmp_path):
    pts = np.random.default_rng(0).standard_normal((10, 4)).astype(np.float32)
    pts.tofile(tmp_path / "a.bin")
    np.testing.assert_array_equal(read_velodyne(tmp_path / "a.bin"), pts)
    (tmp_path / "b.bin").write_bytes(pts.tobytes()[:-8])
    with pytest.raises(FileFormatError, match="b.bin: expected a size that is a multiple of 16"):
        read_velodyne(tmp_path / "b.bin")
    with pytest.raises(FileFormatError, match="no such file"):
        read_velodyne(tmp_path / "c.bin")


def test_project_lidar_against_plain_loop():
    rng = np.random.default_rng(0)
    pts = np.concatenate([rng.uniform([-5, -10, -2], [40, 10, 2], (3000, 3)),
                          np.ones((3000, 1))], axis=1)
    uv, z, idx = project_lidar(pts, P2, TR, (48, 64))
    ref = []
    for i, p in enumerate(pts):
        q = P2 @ TR @ np.array([p[0], p[1], p[2], 1.0])
        if q[2] <= 0:
            continue
        u, v = round(q[0] / q[2]), round(q[1] / q[2])
        if 0 <= u < 64 and 0 <= v < 48:
            ref.append((i, u, v, q[2]))
    assert len(ref) > 100
    np.testing.assert_array_equal(idx, [r[0] for r in ref])
    np.testing.assert_array_equal(uv, [[r[1], r[2]] for r in ref])
    np.testing.assert_allclose(z, [r[3] for r in ref])
    assert uv.dtype == np.int64


def test_sequence_layout(tmp_path):
    seq = tmp_path / "sequences" / "03"
    write_png(seq / "image_2" / "000000.png", np.zeros((4, 5, 3), np.uint8))
    write_png(seq / "image_2" / "000001.png", np.zeros((4, 5, 3), np.uint8))
    assert list_kitti_sequences(tmp_path) == ["03"]
    assert sorted(image_paths(tmp_path, "03")) == [0, 1]
    assert sequence_length(tmp_path, "03") == 2
    (seq / "times.txt").write_text("0.0\n0.1\n0.2\n")
    assert sequence_length(tmp_path, "03") == 3
    np.testing.assert_allclose(read_times(seq / "times.txt"), [0, 0.1, 0.2])
    with pytest.raises(FileFormatError, match="sequences/09"):
        sequence_dir(tmp_path, "09")
    with pytest.raises(FileFormatError, match="ROOT/sequences/SS folders"):
        list_kitti_sequences(tmp_path / "nothing")


def test_label_pngs(tmp_path):
    lab = np.array([[0, 18, 255], [3, 4, 5]], np.uint8)
    write_label_png(tmp_path / "00" / "000000.png", lab)
    np.testing.assert_array_equal(read_label_png(tmp_path / "00" / "000000.png", (2, 3)), lab)
    with pytest.raises(FileFormatError, match="labels of the image's size 4x2"):
        read_label_png(tmp_path / "00" / "000000.png", (2, 4))
    with pytest.raises(FileFormatError, match=r"value\(s\) 19, 200"):
        check_labels(np.array([19, 200, 255, 0]), "x")
    write_png(tmp_path / "colour.png", np.zeros((2, 3, 3), np.uint8))
    with pytest.raises(FileFormatError, match="single-channel 8-bit PNG"):
        read_label_png(tmp_path / "colour.png")
    with pytest.raises(FileFormatError, match="make-labels"):
        read_label_png(tmp_path / "none.png")


def test_ply_roundtrip_and_open3d(tmp_path):
    rng = np.random.default_rng(0)
    pts = rng.standard_normal((50, 3))
    labels = rng.integers(0, 19, 50)
    write_ply(tmp_path / "c.ply", pts, labels=labels)
    cloud = read_ply(tmp_path / "c.ply")
    np.testing.assert_allclose(np.stack([cloud["x"], cloud["y"], cloud["z"]], 1), pts,
                               rtol=1e-6)
    np.testing.assert_array_equal(cloud["label"], labels)
    np.testing.assert_array_equal(np.stack([cloud["red"], cloud["green"], cloud["blue"]], 1),
                                  palette_colors(labels))
    from vlrc_eval._lazy import open3d
    o3d = open3d()
    pc = o3d.io.read_point_cloud(str(tmp_path / "c.ply"))
    np.testing.assert_allclose(np.asarray(pc.points), pts, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(pc.colors) * 255, palette_colors(labels), atol=0.5)
    with pytest.raises(ShapeError, match=r"points of shape \(N, 3\)"):
        write_ply(tmp_path / "d.ply", pts[:, :2])
    (tmp_path / "e.ply").write_bytes(b"nope")
    with pytest.raises(FileFormatError, match="a binary PLY"):
        read_ply(tmp_path / "e.ply")


def test_evalset_files(tmp_path):
    pts = FramePoints(np.array([[1, 2], [3, 4]]), np.array([5, 255], np.uint8),
                      np.array([1.0, 2.0], np.float32))
    write_frame(tmp_path, "00", 7, pts)
    back = read_frame(tmp_path, "00", 7)
    assert back.uv.tolist() == [[1, 2]] and back.labels.tolist() == [5]
    with pytest.raises(FileFormatError, match="the evaluation points of frame 8"):
        read_frame(tmp_path, "00", 8)
    np.savez(tmp_path / "00" / "000009.npz", uv=np.zeros((2, 3)), labels=np.zeros(2),
             z=np.zeros(2))
    with pytest.raises(FileFormatError, match=r"uv \(M, 2\)"):
        read_frame(tmp_path, "00", 9)
    np.savez(tmp_path / "00" / "000010.npz", uv=np.zeros((1, 2)), labels=np.array([40]),
             z=np.zeros(1))
    with pytest.raises(FileFormatError, match="labels 0..18"):
        read_frame(tmp_path, "00", 10)
    write_manifest(tmp_path, {"00": {"image_hw": [2, 3], "frames": [7]}}, {})
    assert read_manifest(tmp_path)["sequences"]["00"]["frames"] == [7]
    (tmp_path / "manifest.json").write_text('{"schema": "other"}')
    with pytest.raises(FileFormatError, match="schema vlrc-eval/evalset"):
        read_manifest(tmp_path)


def test_real_kitti_scan_and_calib(shared_fixtures):
    """A real KITTI scan (mmdetection3d's velodyne_reduced 000008, cropped to the camera FOV)
    with a real odometry calib (MonoScene's sequence 00): every point is in front, most land
    inside image_2 (1241 x 376), and the projection agrees with the plain loop's."""
    from vlrc_eval.io.kitti import read_calib
    scan = read_velodyne(shared_fixtures / "mmdetection3d" / "000008.bin")
    assert scan.shape == (17238, 4)
    calib = read_calib(shared_fixtures / "monoscene" / "calib.txt")
    P2, Tr = calib.projection("P2"), calib.velo_to_cam0()
    uv, z, idx = project_lidar(scan, P2, Tr, (376, 1241))
    assert 0.8 * len(scan) < len(idx) <= len(scan)
    assert (z > 2.0).all() and z.max() < 90
    for i in idx[::997]:
        q = P2 @ Tr @ np.append(scan[i, :3].astype(np.float64), 1.0)
        j = np.flatnonzero(idx == i)[0]
        assert (round(q[0] / q[2]), round(q[1] / q[2])) == tuple(uv[j])
