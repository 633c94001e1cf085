"""The headless point renderer: known points at known pixels, z-buffer occlusion, splats,
viewpoints and frusta (vlrc_eval.geometry.render)."""
import numpy as np
import pytest

from vlrc_eval.errors import ConfigError, ShapeError
from vlrc_eval.geometry.render import (Render, VirtualCamera, auto_camera, disc_offsets,
                                       frustum_segments, look_at, project_segments,
                                       render_points)

K = np.array([[100.0, 0.0, 40.0], [0.0, 100.0, 30.0], [0.0, 0.0, 1.0]])


def identity_camera(hw=(60, 80)):
    return VirtualCamera(T_world_cam=np.eye(4), K=K, image_hw=hw)


def plain_zbuffer(points, camera, radius):
    """Independent reference: a per-point, per-pixel loop."""
    H, W = camera.image_hw
    T = np.linalg.inv(camera.T_world_cam)
    best = np.full((H, W), np.inf)
    index = np.full((H, W), -1)
    for i, p in enumerate(points):
        q = T[:3, :3] @ p + T[:3, 3]
        if not q[2] > 1e-3:
            continue
        u = camera.K[0, 0] * q[0] / q[2] + camera.K[0, 2]
        v = camera.K[1, 1] * q[1] / q[2] + camera.K[1, 2]
        cu, cv = int(np.floor(u + 0.5)), int(np.floor(v + 0.5))
        for dv in range(-radius, radius + 1):
            for du in range(-radius, radius + 1):
                if du * du + dv * dv > radius * radius + radius:
                    continue
                x, y = cu + du, cv + dv
                if 0 <= x < W and 0 <= y < H and q[2] < best[y, x]:
                    best[y, x], index[y, x] = q[2], i
    return index, best


def test_known_points_land_on_known_pixels():
    # golden pixels by hand: u = 100 x / z + 40, v = 100 y / z + 30
    pts = np.array([[0.0, 0.0, 5.0],      # optical axis -> (40, 30)
                    [1.0, 0.5, 10.0],     # -> (50, 35)
                    [-2.0, -1.0, 8.0],    # -> (15, 17.5) -> row round(17.5) = 18
                    [0.0, 0.0, -3.0]])    # behind the camera: not drawn
    r = render_points(pts, identity_camera(), radius=0)
    assert r.index[30, 40] == 0 and r.depth[30, 40] == 5.0
    assert r.index[35, 50] == 1 and r.depth[35, 50] == 10.0
    assert r.index[18, 15] == 2
    assert r.covered.sum() == 3
    assert 3 not in r.index


def test_camera_pose_moves_the_picture():
    # a camera at (10, 0, 0) rotated to look along world -x: world point (5, 0, 0) is on its axis
    T = look_at(eye=[10.0, 0, 0], target=[0.0, 0, 0], up=[0.0, 0, 1])
    cam = VirtualCamera(T_world_cam=T, K=K, image_hw=(60, 80))
    r = render_points(np.array([[5.0, 0, 0], [5.0, 0, 1.0]]), cam, radius=0)
    assert r.index[30, 40] == 0 and r.depth[30, 40] == pytest.approx(5.0)
    # 1 m up in the world at 5 m away is 20 px up in the picture (v = 30 - 20)
    assert r.index[10, 40] == 1


def test_nearer_points_hide_farther_ones():
    pts = np.array([[0.0, 0.0, 10.0],   # far, drawn first in the input
                    [0.0, 0.0, 5.0],    # near, same ray
                    [0.2, 0.0, 10.0]])  # far, 2 px to the right of the axis
    r = render_points(pts, identity_camera(), radius=0)
    assert r.index[30, 40] == 1 and r.depth[30, 40] == 5.0
    assert r.index[30, 42] == 2
    # a 2-pixel splat of the near point covers the far neighbour's pixel
    r2 = render_points(pts, identity_camera(), radius=2)
    assert r2.index[30, 42] == 1
    assert (r2.index == 2).sum() > 0  # the far point still shows beyond the near splat


def test_splat_shapes():
    assert disc_offsets(0).tolist() == [[0, 0]]
    assert len(disc_offsets(1)) == 9
    assert len(disc_offsets(2)) == 21
    r = render_points(np.array([[0.0, 0, 5]]), identity_camera(), radius=1)
    assert r.covered.sum() == 9 and (r.index[29:32, 39:42] == 0).all()


@pytest.mark.parametrize("radius", [0, 1, 2])
def test_against_plain_loop(radius):
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(-3, 3, 400), rng.uniform(-2, 2, 400),
                           rng.uniform(-1, 12, 400)])
    cam = VirtualCamera(T_world_cam=look_at([0.5, -1.0, -2.0], [0, 0, 5], [0, -1, 0]), K=K,
                        image_hw=(60, 80))
    r = render_points(pts, cam, radius=radius)
    index, depth = plain_zbuffer(pts, cam, radius)
    np.testing.assert_allclose(r.depth, depth)
    # ties (same depth) cannot happen with continuous random depths: indices agree exactly
    np.testing.assert_array_equal(r.index, index)


def test_colourise_and_background():
    r = render_points(np.array([[0.0, 0, 5]]), identity_camera(), radius=0)
    img = r.colourise(np.array([[255, 0, 0]], np.uint8), background=(0, 0, 0))
    assert img.shape == (60, 80, 3) and img.dtype == np.uint8
    assert img[30, 40].tolist() == [255, 0, 0] and img[0, 0].tolist() == [0, 0, 0]
    with pytest.raises(ShapeError, match="one RGB per point"):
        r.colourise(np.zeros((1, 4), np.uint8))
    with pytest.raises(ShapeError, match="at least 1 colours"):
        r.colourise(np.zeros((0, 3), np.uint8))


def test_auto_camera_is_behind_and_above_and_frames_the_cloud():
    rng = np.random.default_rng(0)
    # a street-like cloud in front of camera 0 (OpenCV: y down, z forward), ground at y = 1.65
    pts = np.column_stack([rng.uniform(-8, 8, 2000), np.full(2000, 1.65),
                           rng.uniform(2, 40, 2000)])
    theta = 0.3  # camera 0 turned about the vertical
    R = np.array([[np.cos(theta), 0, np.sin(theta)], [0, 1, 0],
                  [-np.sin(theta), 0, np.cos(theta)]])
    T0 = np.eye(4)
    T0[:3, :3], T0[:3, 3] = R, [3.0, 0.0, -1.0]
    world = pts @ R.T + T0[:3, 3]
    cam = auto_camera(world, T0, image_hw=(270, 480), extra_points=T0[None, :3, 3])
    eye_in_cam0 = np.linalg.inv(T0) @ np.append(cam.T_world_cam[:3, 3], 1.0)
    assert eye_in_cam0[2] < 0  # behind camera 0
    assert eye_in_cam0[1] < 0  # above it (OpenCV: -y is up)
    uv, z = cam.project(world)
    inside = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] <= 479) & (uv[:, 1] >= 0) & (uv[:, 1] <= 269)
    assert inside.mean() >= 0.97  # 1st..99th percentile framed
    uv0, z0 = cam.project(T0[None, :3, 3])
    assert z0[0] > 0 and 0 <= uv0[0, 0] <= 479 and 135 < uv0[0, 1] <= 269  # camera 0 below centre
    # the picture's up is the world's up of camera 0 (its -y axis)
    np.testing.assert_allclose(cam.T_world_cam[:3, 1] @ T0[:3, 1] > 0, True)


def test_frustum_projects_back_to_the_image_corners():
    T = look_at([1.0, 2.0, 3.0], [4.0, 2.5, 9.0], [0, -1, 0])
    segs = frustum_segments(T, K, (60, 80), size=2.0)
    assert segs.shape == (8, 2, 3)
    np.testing.assert_allclose(segs[:4, 0], np.tile(T[:3, 3], (4, 1)))
    own = VirtualCamera(T_world_cam=T, K=K, image_hw=(60, 80))
    uv, z = own.project(segs[:4, 1])
    np.testing.assert_allclose(z, 2.0)
    np.testing.assert_allclose(uv, [[-0.5, -0.5], [79.5, -0.5], [79.5, 59.5], [-0.5, 59.5]],
                               atol=1e-9)


def test_project_segments_cuts_at_near_plane_and_border():
    cam = identity_camera()
    segs = np.array([[[0.0, 0, 5], [1.0, 0, 5]],        # inside: (40,30) -> (60,30)
                     [[0.0, 0, -5], [0.0, 0, -1]],      # behind: dropped
                     [[0.0, 0, -5], [0.0, 0.1, 5]],     # crosses the near plane
                     [[100.0, 0, 5], [200.0, 0, 5]]])   # outside the picture: dropped
    out = project_segments(segs, cam)
    assert out.shape == (2, 2, 2)
    np.testing.assert_allclose(out[0], [[40, 30], [60, 30]])
    # the crossing segment is cut at the picture's border, ends at its far end (40, 32)
    np.testing.assert_allclose(out[1][1], [40, 32])
    assert -0.5 <= out[1][0][1] <= 59.5


def test_errors():
    with pytest.raises(ShapeError, match=r"points_world of shape \(N, 3\)"):
        render_points(np.zeros((4, 2)), identity_camera())
    with pytest.raises(ConfigError, match="splat radius >= 0"):
        render_points(np.zeros((1, 3)), identity_camera(), radius=-1)
    with pytest.raises(ConfigError, match="eye and target apart"):
        look_at([1, 2, 3], [1, 2, 3], [0, 0, 1])
    with pytest.raises(ConfigError, match="up vector not along the view"):
        look_at([0, 0, 0], [0, 0, 1], [0, 0, 1])
    with pytest.raises(ShapeError, match="image size of at least 1x1"):
        VirtualCamera(T_world_cam=np.eye(4), K=K, image_hw=(0, 10))
    with pytest.raises(ShapeError, match=r"T_world_cam of shape \(4, 4\)"):
        VirtualCamera(T_world_cam=np.eye(3), K=K, image_hw=(10, 10))
    with pytest.raises(ShapeError, match="finite values in K"):
        VirtualCamera(T_world_cam=np.eye(4), K=K * np.nan, image_hw=(10, 10))
    with pytest.raises(ShapeError, match="at least one finite point"):
        auto_camera(np.full((3, 3), np.nan), np.eye(4))
    with pytest.raises(ShapeError, match=r"segments of shape \(M, 2, 3\)"):
        project_segments(np.zeros((2, 3)), identity_camera())


def test_empty_cloud_renders_background():
    r = render_points(np.zeros((0, 3)), identity_camera())
    assert isinstance(r, Render) and not r.covered.any() and np.isinf(r.depth).all()
