"""OpenScene's 2D fusion (geometry/fusion.py, kernels/fusion_kernel.py) against a plain port of
``PointCloudToImageMapper.compute_mapping`` + the mean, written here."""
from __future__ import annotations

import numpy as np
import pytest

from vlrc_eval.errors import ShapeError
from vlrc_eval.geometry.fusion import fuse_frames, map_vertices, sample_map
from vlrc_eval.kernels.fusion_kernel import fuse_frame


def look_at(eye, target):
    """(4, 4) T_world_cam of an OpenCV camera at ``eye`` looking at ``target`` (world z up)."""
    f = np.asarray(target, float) - eye
    f /= np.linalg.norm(f)
    r = np.cross(f, [0, 0, 1.0])
    r /= np.linalg.norm(r)
    d = np.cross(f, r)
    T = np.eye(4)
    T[:3, :3] = np.stack([r, d, f], axis=1)
    T[:3, 3] = eye
    return T


def box_room(rng, n=6000):
    """Vertices on the floor and walls of a 4 x 3 x 2.5 m box, plus a cube inside (occluder)."""
    faces = []
    for axis, value in ((2, 0.0), (0, 0.0), (0, 4.0), (1, 0.0), (1, 3.0)):
        p = rng.uniform([0, 0, 0], [4, 3, 2.5], (n // 6, 3))
        p[:, axis] = value
        faces.append(p)
    cube = rng.uniform([1.5, 1.2, 0], [2.3, 2.0, 0.8], (n // 6, 3))
    k = rng.integers(0, 3, len(cube))
    cube[np.arange(len(cube)), k] = np.where(rng.random(len(cube)) < 0.5,
                                             [1.5, 1.2, 0][0], [2.3, 2.0, 0.8][0])
    faces.append(cube)
    return np.concatenate(faces)


def render_depth(xyz, T, K, hw):
    """z-buffer of the vertices splatted 3 x 3 (a dense-enough depth map for the test)."""
    H, W = hw
    p = (np.linalg.inv(T) @ np.c_[xyz, np.ones(len(xyz))].T).T
    z = p[:, 2]
    ok = z > 0.1
    u = np.round(p[ok, 0] * K[0, 0] / z[ok] + K[0, 2]).astype(int)
    v = np.round(p[ok, 1] * K[1, 1] / z[ok] + K[1, 2]).astype(int)
    depth = np.full((H, W), np.inf)
    for du in (-1, 0, 1):
        for dv in (-1, 0, 1):
            uu, vv = u + du, v + dv
            m = (uu >= 0) & (uu < W) & (vv >= 0) & (vv < H)
            np.minimum.at(depth, (vv[m], uu[m]), z[ok][m])
    depth[~np.isfinite(depth)] = 0
    return depth.astype(np.float32)


def openscene_mapping(pose, coords, depth, K, image_dim, cut_bound, vis_thres):
    """A plain port of compute_mapping (image_dim = (W, H)): returns (N, 3) rows, cols, mask."""
    mapping = np.zeros((3, coords.shape[0]), dtype=int)
    coords_new = np.concatenate([coords, np.ones([coords.shape[0], 1])], axis=1).T
    p = np.matmul(np.linalg.inv(pose), coords_new)
    p[0] = (p[0] * K[0][0]) / p[2] + K[0][2]
    p[1] = (p[1] * K[1][1]) / p[2] + K[1][2]
    with np.errstate(invalid="ignore"):
        pi = np.round(p).astype(int)
    inside = (pi[0] >= cut_bound) * (pi[1] >= cut_bound) * (pi[0] < image_dim[0] - cut_bound) \
        * (pi[1] < image_dim[1] - cut_bound)
    d = depth[pi[1][inside], pi[0][inside]]
    inside[inside] = np.abs(d - p[2][inside]) <= vis_thres * d
    mapping[0][inside] = pi[1][inside]
    mapping[1][inside] = pi[0][inside]
    mapping[2][inside] = 1
    return mapping.T


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(0)
    xyz = box_room(rng)
    K = np.array([[60.0, 0, 39.5], [0, 60.0, 29.5], [0, 0, 1]])
    frames = []
    for k in range(6):
        eye = np.array([0.6 + 0.5 * k, 0.5 + 0.2 * k, 1.4])
        T = look_at(eye, [2.0 + 0.3 * np.cos(k), 2.5, 0.6])
        depth = render_depth(xyz, T, K, (60, 80))
        fm = rng.normal(size=(15, 20, 7)).astype(np.float32)
        frames.append((T, K, depth, fm))
    return xyz, frames


def test_mapping_equals_openscene(scene):
    xyz, frames = scene
    for T, K, depth, _ in frames:
        ref = openscene_mapping(T, xyz, depth, K, (80, 60), 10, 0.25)
        m = map_vertices(xyz, T, K, depth, cut_bound=10, ratio=0.25)
        assert m.keep.sum() > 200
        # the port keeps a vertex whose depth is 0 only when z is exactly 0 (never here)
        agree = (ref[:, 2] == 1) == m.keep
        assert agree.mean() >= 0.999
        both = m.keep & (ref[:, 2] == 1)
        assert np.array_equal(ref[both, 0], m.v[both]) and np.array_equal(ref[both, 1], m.u[both])


def test_kernel_equals_reference(scene):
    xyz, frames = scene
    sums_ref, counts_ref, zmin_ref = fuse_frames(xyz, frames, cut_bound=10, ratio=0.25)
    C = frames[0][3].shape[2]
    sums = np.zeros((len(xyz), C), np.float32)
    counts = np.zeros(len(xyz), np.int64)
    zmin = np.full(len(xyz), np.inf)
    for T, K, depth, fm in frames:
        fuse_frame(xyz, T, K, depth, fm, sums, counts, zmin, cut_bound=10, ratio=0.25, threads=2)
    assert np.array_equal(counts, counts_ref)
    assert np.array_equal(zmin, zmin_ref)
    np.testing.assert_allclose(sums, sums_ref, rtol=1e-6, atol=1e-6)


def test_mean_equals_openscene_port(scene):
    """Features at the map's own size: the port reads feat_2d[:, row, col] and averages."""
    xyz, frames = scene
    frames = [(T, K, d, np.random.default_rng(i).normal(size=(60, 80, 5)).astype(np.float32))
              for i, (T, K, d, _) in enumerate(frames)]
    counter = np.zeros((len(xyz), 1))
    total = np.zeros((len(xyz), 5), np.float32)
    for T, K, depth, fm in frames:
        m = openscene_mapping(T, xyz, depth, K, (80, 60), 10, 0.25)
        mask = m[:, 2] != 0
        total[mask] += fm[m[mask, 0], m[mask, 1]]
        counter[mask] += 1
    counter[counter == 0] = 1e-5
    ref = total / counter
    sums = np.zeros((len(xyz), 5), np.float32)
    counts = np.zeros(len(xyz), np.int64)
    zmin = np.full(len(xyz), np.inf)
    for T, K, depth, fm in frames:
        fuse_frame(xyz, T, K, depth, fm, sums, counts, zmin)
    seen = counts > 0
    mean = sums[seen] / counts[seen, None]
    assert np.array_equal(seen, counter[:, 0] >= 1)
    np.testing.assert_allclose(mean, ref[seen], rtol=1e-5, atol=1e-6)
    assert (np.argmax(mean, 1) == np.argmax(ref[seen], 1)).mean() >= 0.999


def test_sample_map_identity_and_stretch():
    """A map at the grid's size is read at the pixel itself; a map at half size by section 1."""
    rng = np.random.default_rng(1)
    fm = rng.normal(size=(6, 8, 3)).astype(np.float32)
    u, v = np.array([0, 3, 7]), np.array([0, 2, 5])
    assert np.array_equal(sample_map(fm, u, v, (6, 8)), fm[v, u])
    # grid 12 x 16: pixel (u, v) reads x' = (u + 0.5) / 2 - 0.5; u = 1 -> x' = 0.25
    got = sample_map(fm, np.array([1]), np.array([0]), (12, 16))
    want = 0.75 * fm[0, 0] + 0.25 * fm[0, 1]
    np.testing.assert_allclose(got[0], want, rtol=1e-6)


def test_kernel_rejects_wrong_sums():
    with pytest.raises(ShapeError, match="do not fit"):
        fuse_frame(np.zeros((3, 3)), np.eye(4), np.eye(3), np.ones((4, 4), np.float32),
                   np.zeros((2, 2, 2), np.float32), np.zeros((3, 5), np.float32),
                   np.zeros(3, np.int64), np.full(3, np.inf))
