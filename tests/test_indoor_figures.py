"""vis/indoor_figures.py: the top view of a labelled vertex set and the per-class IoU bars, from
arrays only."""
from __future__ import annotations

import numpy as np
import pytest

from vlrc_eval.errors import ShapeError
from vlrc_eval.vis.indoor_figures import (BACKGROUND, class_palette, save_iou_bars_png,
                                          save_top_view_png, top_view_raster)
from vlrc_eval.vis.render_png import IGNORE_RGB


def test_palette_shapes_and_distinct():
    for n in (9, 20, 200):
        pal = class_palette(n)
        assert pal.shape == (n, 3) and pal.dtype == np.uint8
        assert len({tuple(c) for c in pal}) == n


def test_top_view_golden_highest_vertex_wins():
    """Golden (by hand): a 5 x 3 picture of points at the corners of [0, 4] x [0, 2]; the
    upper-left pixel holds two vertices, the higher one (class 2) is drawn; -1 is grey."""
    xyz = np.array([[0, 2, 0.0], [0, 2, 1.0], [4, 0, 0.0], [4, 2, 0.0], [0, 0, 0.0]])
    labels = np.array([0, 2, 1, -1, 1])
    img = top_view_raster(xyz, labels, n_classes=3, width=5)
    pal = class_palette(3)
    assert img.shape[1] == 5
    np.testing.assert_array_equal(img[0, 0], pal[2])  # y = 2 is the top row
    np.testing.assert_array_equal(img[-1, -1], pal[1])
    np.testing.assert_array_equal(img[0, -1], IGNORE_RGB)
    np.testing.assert_array_equal(img[-1, 0], pal[1])


def test_top_view_background_where_no_vertex():
    """A 0.1 m grid in one corner of a 10 m square: splats close that grid, the rest stays
    white."""
    a, b = np.meshgrid(np.arange(0, 2.05, 0.1), np.arange(0, 2.05, 0.1))
    xyz = np.column_stack([a.ravel(), b.ravel(), np.zeros(a.size)])
    xyz = np.vstack([xyz, [[10, 10, 0]]])
    img = top_view_raster(xyz, np.zeros(len(xyz), np.int64), 1, width=101)
    white = (img == BACKGROUND).all(axis=2)
    assert not white[-21:, :21].any()  # the corner grid: covered
    assert white.mean() > 0.9


def test_top_view_exception_shapes():
    with pytest.raises(ShapeError, match=r"labels: expected \(2,\) integer class indices"):
        top_view_raster(np.zeros((2, 3)), np.zeros(3, np.int64), 2)
    with pytest.raises(ShapeError, match=r"xyz: expected \(N, 3\) finite vertex coordinates"):
        top_view_raster(np.full((2, 3), np.nan), np.zeros(2, np.int64), 2)
    with pytest.raises(ShapeError, match=r"iou: expected 3 values"):
        save_iou_bars_png("unused.png", [0.1, 0.2], ["a", "b", "c"])


def test_smoke_pictures_are_written(tmp_path):
    rng = np.random.default_rng(0)
    xyz = rng.random((500, 3)) * [6, 5, 3]
    gt = rng.integers(-1, 4, 500)
    p = save_top_view_png(tmp_path / "top.png", xyz, np.where(gt < 0, 0, gt), gt,
                          ["wall", "floor", "chair", "table"], "room")
    q = save_iou_bars_png(tmp_path / "iou.png", {"wall": 0.5, "floor": None, "chair": 1.0},
                          ["wall", "floor", "chair", "table"])
    for path in (p, q):
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
