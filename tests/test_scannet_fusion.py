"""OpenScene's 2D fusion (geometry/fusion.py, kernels/fusion_kernel.py) against a plain port of
``PointCloudToImageMapper.compute_mapping`` + the mean, written here."""
from __future__ import annotations

import numpy as np
import pytest

from vlrc_eval.errors import ShapeError
from vlrc_eval.geometry.fusion import fuse_frames, map_vertices, sample_map
from vlrc_eval.kernels.fusion_kernel import fuse_frame

from _indoor_scene import box_room, look_at, openscene_mapping, render_depth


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
