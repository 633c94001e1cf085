"""The generator's geometry, checked from the files it writes with independent code.

Each check reads the KITTI layout through the toolkit's readers and the scene mesh
(``scene/mesh.ply``) with Open3D, and recomputes what must hold with plain numpy:
GT depth back-projected with the GT poses lands on the mesh; LiDAR points projected with
P2 Tr land on pixels whose label is the label of the surface their ray hit; a surface point
has the same colour in two frames.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from vlrc_eval._lazy import open3d
from vlrc_eval.io.dumps import PredictionDump
from vlrc_eval.io.kitti import read_calib
from vlrc_eval.io.trajectories import read_kitti_poses
from vlrc_eval.protocols.synth import SynthConfig, SynthJob, run


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth_small")
    run(SynthJob(out, SynthConfig(frames=8, seed=3, width=320, height=96, lidar_azimuth=1024)))
    return out


@pytest.fixture(scope="module")
def full(tmp_path_factory) -> Path:
    """KITTI's own image size (the LiDAR check needs KITTI's pixel footprint)."""
    out = tmp_path_factory.mktemp("synth_full")
    run(SynthJob(out, SynthConfig(frames=3, seed=0)))
    return out


def mesh_scene(root: Path):
    o3d = open3d()
    mesh = o3d.io.read_triangle_mesh(str(root / "scene" / "mesh.ply"))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    labels = np.load(root / "scene" / "mesh_labels.npy")
    assert len(labels) == len(mesh.triangles)
    return scene, labels


def plain_backproject(depth, K, T_world_cam):
    """Every valid pixel of (H, W) depth -> (N, 3) world points, and the (N,) depths."""
    H, W = depth.shape
    v, u = np.mgrid[0:H, 0:W]
    ok = depth > 0
    z = depth[ok].astype(np.float64)
    x = (u[ok] - K[0, 2]) / K[0, 0] * z
    y = (v[ok] - K[1, 2]) / K[1, 1] * z
    cam = np.stack([x, y, z, np.ones_like(z)])
    return (T_world_cam @ cam)[:3].T, z, ok


def camera2_poses(root: Path):
    calib = read_calib(root / "sequences" / "00" / "calib.txt")
    T_world_cam0 = read_kitti_poses(root / "poses" / "00.txt")
    return calib, T_world_cam0 @ np.linalg.inv(calib.T_cam_cam0("P2"))


def test_dump_poses_are_camera0_poses_moved_by_the_p2_baseline(small):
    calib, T_world_cam2 = camera2_poses(small)
    dump = PredictionDump.open(small / "gt" / "00")
    np.testing.assert_allclose(dump.poses, T_world_cam2, atol=1e-8)
    np.testing.assert_allclose(dump.intrinsics[0], calib.K("P2"), atol=1e-9)
    # camera 2 sits about 6 cm left of camera 0 (-x in camera 0's axes)
    offset = np.linalg.inv(dump.poses[0]) @ np.array([0, 0, 0, 1.0])
    assert -0.07 < -offset[0] < -0.05


def test_gt_depth_backprojected_with_gt_poses_lands_on_the_mesh(small):
    scene, _ = mesh_scene(small)
    calib, T_world_cam2 = camera2_poses(small)
    dump = PredictionDump.open(small / "gt" / "00")
    o3d = open3d()
    for i in range(len(dump)):
        points, z, ok = plain_backproject(dump.depth(i), calib.K("P2"), T_world_cam2[i])
        assert ok.mean() > 0.5  # most pixels see a surface, the rest sky
        dist = scene.compute_distance(o3d.core.Tensor(points.astype(np.float32))).numpy()
        assert np.median(dist) < 1e-4
        assert np.all(dist <= 1e-3 * np.maximum(z, 1.0))  # float32 vertices and depths


def test_wrong_poses_miss_the_mesh(small):
    """The check above can fail: world-to-camera poses put the points off the surfaces."""
    scene, _ = mesh_scene(small)
    calib, T_world_cam2 = camera2_poses(small)
    dump = PredictionDump.open(small / "gt" / "00")
    points, z, _ = plain_backproject(dump.depth(6), calib.K("P2"), np.linalg.inv(T_world_cam2[6]))
    dist = scene.compute_distance(open3d().core.Tensor(points.astype(np.float32))).numpy()
    assert np.median(dist) > 0.05


def lidar_label_agreement(root: Path, i: int):
    """Per LiDAR point inside image_2: (pixel label, label of the surface its ray hit,
    camera-2 z of the point, GT depth at the pixel)."""
    o3d = open3d()
    scene, mesh_labels = mesh_scene(root)
    seq = root / "sequences" / "00"
    calib = read_calib(seq / "calib.txt")
    T_world_cam0 = read_kitti_poses(root / "poses" / "00.txt")
    scan = np.fromfile(seq / "velodyne" / f"{i:06d}.bin", dtype="<f4").reshape(-1, 4)
    label_img = cv2.imread(str(root / "labels" / "00" / f"{i:06d}.png"), cv2.IMREAD_UNCHANGED)
    H, W = label_img.shape
    hom = np.concatenate([scan[:, :3].astype(np.float64), np.ones((len(scan), 1))], axis=1).T
    p = calib.projection("P2") @ calib.velo_to_cam0() @ hom  # docs/design.md section 3
    z = p[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = np.round(p[0] / z), np.round(p[1] / z)
    keep = (z > 0) & (u >= 0) & (u <= W - 1) & (v >= 0) & (v <= H - 1)
    u, v = u[keep].astype(int), v[keep].astype(int)
    T_world_velo = T_world_cam0[i] @ calib.velo_to_cam0()
    points_world = (T_world_velo @ hom[:, keep])[:3].T
    origin = T_world_velo[:3, 3]
    rays = np.concatenate([np.broadcast_to(origin, points_world.shape), points_world - origin], 1)
    ans = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))
    np.testing.assert_allclose(ans["t_hit"].numpy(), 1.0, atol=1e-4)  # the ray ends on a hit
    surface = mesh_labels[ans["primitive_ids"].numpy()]
    T_cam2_world = np.linalg.inv(T_world_cam0[i] @ np.linalg.inv(calib.T_cam_cam0("P2")))
    z_cam2 = (T_cam2_world @ np.concatenate([points_world.T, np.ones((1, len(u)))]))[2]
    depth = np.load(root / "gt" / "00" / "depth" / f"{i:06d}.npy")[v, u]
    return label_img[v, u], surface, z_cam2, depth


def test_lidar_points_projected_with_p2_tr_hit_pixels_of_their_surface(full):
    for i in range(3):
        pixel, surface, z, depth = lidar_label_agreement(full, i)
        assert len(pixel) > 15000  # KITTI-like: ~19k of ~125k points fall into image_2
        # where camera 2 sees the LiDAR point itself (its depth there agrees), the labels agree
        seen = np.abs(depth - z) <= 0.01 * z + 0.05
        assert seen.mean() > 0.95
        assert (pixel == surface)[seen].mean() > 0.995
        # over all points, the rig's parallax (the Velodyne sits 27 cm behind and 5 cm above
        # camera 2, seeing past edges the camera cannot) and pixel rounding cost ~1-2 %
        assert (pixel == surface).mean() > 0.975


def test_lidar_in_the_velodyne_frame(full):
    scan = np.fromfile(full / "sequences" / "00" / "velodyne" / "000000.bin",
                       dtype="<f4").reshape(-1, 4)
    rng_m = np.linalg.norm(scan[:, :3], axis=1)
    assert 100_000 < len(scan) <= 64 * 2048 and rng_m.max() <= 120.0 + 1e-3
    assert np.all((scan[:, 3] >= 0) & (scan[:, 3] <= 1))
    elev = np.degrees(np.arcsin(scan[:, 2] / rng_m))
    assert -24.4 < elev.min() and elev.max() < 2.1  # HDL-64E's vertical field of view
    # x forward, z up: the road, 1.70 m below the sensor (camera 0 rides 1.65 m high, Tr puts
    # the Velodyne 5.4 cm above it, pitched 0.46 deg: -8 cm at 10 m), lies ahead and below
    ground = (scan[:, 0] > 5) & (scan[:, 0] < 15) & (np.abs(scan[:, 1]) < 1.0)
    assert np.median(scan[ground, 2]) == pytest.approx(-1.70 - 0.08, abs=0.04)


def test_a_surface_point_has_the_same_colour_in_two_frames(small):
    calib, T_world_cam2 = camera2_poses(small)
    K = calib.K("P2")
    dump = PredictionDump.open(small / "gt" / "00")
    image = [cv2.imread(str(small / "sequences" / "00" / "image_2" / f"{i:06d}.png"))[:, :, ::-1]
             .astype(np.float32) for i in range(len(dump))]
    for i, j in ((1, 3), (2, 6)):
        points, _, ok = plain_backproject(dump.depth(i), K, T_world_cam2[i])
        cam_j = (np.linalg.inv(T_world_cam2[j]) @ np.concatenate(
            [points.T, np.ones((1, len(points)))]))[:3]
        uv = (K @ cam_j)[:2] / cam_j[2]
        H, W = dump.depth_shape
        inside = ((cam_j[2] > 0) & (uv[0] >= 0) & (uv[0] <= W - 1) & (uv[1] >= 0)
                  & (uv[1] <= H - 1))
        ru = np.round(uv[0]).astype(int).clip(0, W - 1)
        rv = np.round(uv[1]).astype(int).clip(0, H - 1)
        seen = inside & (np.abs(dump.depth(j)[rv, ru] - cam_j[2]) < 0.01 * cam_j[2])
        assert seen.sum() > 3000
        a = image[i][ok][seen]
        b = cv2.remap(image[j], uv[0][seen].astype(np.float32)[:, None],
                      uv[1][seen].astype(np.float32)[:, None], cv2.INTER_LINEAR)[:, 0]
        diff = np.abs(a - b).max(axis=1)
        shuffled = np.abs(a - b[np.random.default_rng(0).permutation(len(b))]).max(axis=1)
        assert np.median(diff) < 1.5 and np.percentile(diff, 90) < 6.0  # 8-bit levels
        assert np.median(shuffled) > 15.0  # the images are not flat: the check can fail
