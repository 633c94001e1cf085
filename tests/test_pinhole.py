"""geometry.pinhole: unproject/project, the docs/design.md section 1 resampling map, bilinear
taps."""
import numpy as np
import pytest

from vlrc_eval.errors import ShapeError
from vlrc_eval.geometry.pinhole import (GridMap, bilinear_sample, bilinear_taps, project,
                                        resample_coords, sample_valid_depth, unproject)

K = np.array([[700.0, 0.0, 600.0], [0.0, 710.0, 180.0], [0.0, 0.0, 1.0]])


def test_unproject_project_roundtrip():
    rng = np.random.default_rng(0)
    uv = rng.uniform([0, 0], [1240, 375], size=(500, 2))
    depth = rng.uniform(0.5, 80, size=500)
    pts = unproject(uv, depth, K)
    assert pts.shape == (500, 3)
    np.testing.assert_allclose(pts[:, 2], depth)  # z-depth, not ray length
    uv2, z = project(pts, K)
    np.testing.assert_allclose(uv2, uv, atol=1e-9)
    np.testing.assert_allclose(z, depth)


def test_convention_principal_point_is_on_axis():
    pts = unproject(np.array([[600.0, 180.0]]), np.array([5.0]), K)
    np.testing.assert_allclose(pts, [[0.0, 0.0, 5.0]])
    # +x right, +y down: a pixel right of and below the centre maps to x > 0, y > 0
    pts = unproject(np.array([[700.0, 280.0]]), np.array([7.0]), K)
    np.testing.assert_allclose(pts, [[1.0, 7.0 * 100 / 710, 7.0]])


def test_shapes_rejected():
    with pytest.raises(ShapeError, match=r"uv of shape \(N, 2\)"):
        unproject(np.zeros((4, 3)), np.ones(4), K)
    with pytest.raises(ShapeError, match=r"points_cam of shape \(N, 3\)"):
        project(np.zeros((4, 2)), K)
    with pytest.raises(ShapeError, match=r"K of shape \(3, 3\)"):
        project(np.zeros((4, 3)), np.eye(4))


def test_resample_coords_half_pixel_golden():
    # image 4 px wide, map 2 px wide: image pixels 0..3 read map x' = -0.25, 0.25, 0.75, 1.25
    x, _ = resample_coords(np.arange(4.0), np.zeros(4), (4, 4), (4, 2))
    np.testing.assert_allclose(x, [-0.25, 0.25, 0.75, 1.25])
    # same size: identity
    x, y = resample_coords(np.array([3.0]), np.array([7.0]), (10, 10), (10, 10))
    assert (x[0], y[0]) == (3.0, 7.0)


def test_gridmap_crop_roundtrip_and_scale_K():
    gm = GridMap.between((375, 1242), (192, 640), crop=(10, 20, 1200, 350))
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 1242, 50), rng.uniform(0, 375, 50)
    xm, ym = gm.to_map(x, y)
    xb, yb = gm.to_image(xm, ym)
    np.testing.assert_allclose(xb, x)
    np.testing.assert_allclose(yb, y)
    # a 3D point projects with scale_K(K) to the map pixel of its image pixel
    P = np.array([[1.0, -0.5, 10.0]])
    uv, _ = project(P, K)
    uvm, _ = project(P, gm.scale_K(K))
    np.testing.assert_allclose(uvm[0], gm.to_map(uv[0, 0], uv[0, 1]), atol=1e-9)
    # unscale_K inverts scale_K (batched too), and a map pixel of a map-K projection is the
    # image pixel of the image-K projection
    stack = np.stack([K, 2.0 * K])
    stack[:, 2, 2] = 1.0
    np.testing.assert_allclose(gm.unscale_K(gm.scale_K(stack)), stack, atol=1e-9)
    uv_back, _ = project(P, gm.unscale_K(gm.scale_K(K)))
    np.testing.assert_allclose(uv_back, uv, atol=1e-9)


def test_unscale_K_is_the_pixel_centre_rule():
    """Plain formulas (docs/design.md section 1): a grid of (w, h) made from the crop
    (x0, y0, cw, ch): fx = fx' cw / w, cx = (cx' + 0.5) cw / w - 0.5 + x0."""
    gm = GridMap.between((375, 1242), (192, 640), crop=(10, 20, 1200, 350))
    Km = np.array([[300.0, 0.0, 310.0], [0.0, 290.0, 95.0], [0.0, 0.0, 1.0]])
    Ki = gm.unscale_K(Km)
    assert np.isclose(Ki[0, 0], 300.0 * 1200 / 640) and np.isclose(Ki[1, 1], 290.0 * 350 / 192)
    assert np.isclose(Ki[0, 2], (310.0 + 0.5) * 1200 / 640 - 0.5 + 10)
    assert np.isclose(Ki[1, 2], (95.0 + 0.5) * 350 / 192 - 0.5 + 20)


def test_bilinear_against_plain_and_border_clamp():
    rng = np.random.default_rng(0)
    grid = rng.standard_normal((5, 7, 3))
    xs, ys = rng.uniform(-2, 9, 40), rng.uniform(-2, 7, 40)
    out = bilinear_sample(grid, xs, ys)
    for i in range(40):
        x, y = min(max(xs[i], 0), 6), min(max(ys[i], 0), 4)
        x0, y0 = int(x), int(y)
        x1, y1 = min(x0 + 1, 6), min(y0 + 1, 4)
        a, b = x - x0, y - y0
        ref = ((1 - a) * (1 - b) * grid[y0, x0] + a * (1 - b) * grid[y0, x1]
               + (1 - a) * b * grid[y1, x0] + a * b * grid[y1, x1])
        np.testing.assert_allclose(out[i], ref, atol=1e-12)
    cells, weights = bilinear_taps(np.array([np.nan]), np.array([1.0]), 5, 7)
    assert weights.sum() == 0


def test_sample_valid_depth_rules():
    depth = np.array([[1.0, 2.0, 0.0], [3.0, 4.0, 5.0]], dtype=np.float32)
    d, ok = sample_valid_depth(depth, np.array([0.0, 0.5, 1.5, 1.0]), np.array([0.0, 0.5, 0.0, 1.0]))
    np.testing.assert_allclose(d[:2], [1.0, 2.5])
    assert ok.tolist() == [True, True, False, True]  # tap on the 0 pixel -> invalid
    assert d[3] == 4.0  # integer coordinates read the pixel itself


from hypothesis import given, settings, strategies as st  # noqa: E402


@settings(max_examples=60, deadline=None)
@given(fx=st.floats(50, 2000), fy=st.floats(50, 2000), cx=st.floats(-100, 1500),
       cy=st.floats(-100, 500), u=st.floats(-500, 2000), v=st.floats(-500, 800),
       d=st.floats(0.05, 500))
def test_property_unproject_then_project_returns_the_pixel(fx, fy, cx, cy, u, v, d):
    K_ = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    pts = unproject(np.array([[u, v]]), np.array([d]), K_)
    uv, z = project(pts, K_)
    np.testing.assert_allclose(uv[0], [u, v], rtol=1e-9, atol=1e-7)
    assert z[0] == pytest.approx(d)


@settings(max_examples=60, deadline=None)
@given(H=st.integers(2, 400), W=st.integers(2, 1300), h=st.integers(1, 200),
       w=st.integers(1, 700), x=st.floats(-0.5, 1300), y=st.floats(-0.5, 400))
def test_property_gridmap_inverse_and_half_pixel_rule(H, W, h, w, x, y):
    gm = GridMap.between((H, W), (h, w))
    xm, ym = gm.to_map(np.array([x]), np.array([y]))
    np.testing.assert_allclose(xm, (x + 0.5) * w / W - 0.5, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(ym, (y + 0.5) * h / H - 0.5, rtol=1e-12, atol=1e-9)
    xb, yb = gm.to_image(xm, ym)
    np.testing.assert_allclose([xb[0], yb[0]], [x, y], rtol=1e-9, atol=1e-7)
