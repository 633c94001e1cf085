"""Pictures for people (vlrc_eval.vis.render_png, vlrc_eval.vis.figures): what they show."""
import cv2
import numpy as np
import pytest

from vlrc_eval.cityscapes import CLASSES, PALETTE
from vlrc_eval.errors import ShapeError
from vlrc_eval.geometry.render import VirtualCamera, look_at
from vlrc_eval.vis import figures, render_png

K = np.array([[100.0, 0.0, 40.0], [0.0, 100.0, 30.0], [0.0, 0.0, 1.0]])


def read_rgb(path):
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert img is not None, f"{path} is not a readable PNG"
    return img[..., ::-1]


def test_label_colours_are_the_cityscapes_palette():
    labels = np.array([[0, 13], [255, 18]])
    rgb = render_png.label_colours(labels)
    assert rgb.shape == (2, 2, 3) and rgb.dtype == np.uint8
    assert rgb[0, 0].tolist() == list(PALETTE[0])        # road
    assert rgb[0, 1].tolist() == [0, 0, 142]             # car, cityscapesScripts' colour
    assert rgb[1, 0].tolist() == list(render_png.IGNORE_RGB)
    with pytest.raises(ShapeError, match="trainIds 0..18 or 255"):
        render_png.label_colours(np.array([-1, 3]))


def test_scalar_colours_follow_the_colour_map():
    import matplotlib

    c = render_png.scalar_colours(np.array([0.0, 0.5, 1.0, 7.0, np.nan]), 0.0, 1.0, "viridis")
    cmap = matplotlib.colormaps["viridis"]
    for i, t in enumerate([0.0, 0.5, 1.0, 1.0]):  # 7 is clipped to the top
        np.testing.assert_array_equal(c[i], np.round(np.array(cmap(t)[:3]) * 255))
    assert c[4].tolist() == list(render_png.IGNORE_RGB)


def test_heat_overlay_blends_where_scored_and_greys_elsewhere():
    import matplotlib

    rgb = np.zeros((4, 5, 3), np.uint8)
    rgb[..., 0] = 90  # grey value 30
    heat = np.full((4, 5), np.nan)
    heat[1, 2] = 1.0
    out = figures.heat_overlay(rgb, heat, 0.0, 1.0, alpha=0.5, cmap="turbo")
    top = np.array(matplotlib.colormaps["turbo"](1.0)[:3]) * 255
    np.testing.assert_allclose(out[1, 2], np.round(0.5 * 30 + 0.5 * top), atol=1)
    assert out[0, 0].tolist() == [30, 30, 30]
    with pytest.raises(ShapeError, match="resample the heat map to the image grid"):
        figures.heat_overlay(rgb, np.zeros((3, 3)), 0, 1)


def test_points_picture_draws_each_point_at_its_pixel():
    rgb = np.full((20, 30, 3), 100, np.uint8)
    uv = np.array([[5.0, 4.0], [20.2, 15.7]])
    out = figures.points_picture(rgb, uv, np.array([[255, 0, 0], [0, 255, 0]], np.uint8),
                                 radius=1)
    assert out[4, 5].tolist() == [255, 0, 0]
    assert out[16, 20].tolist() == [0, 255, 0]
    assert out[0, 0].tolist() != [255, 0, 0]


def test_cloud_png_shows_points_frusta_and_a_legend(tmp_path):
    # a car-labelled plane 10 m in front of a camera, rendered from that camera itself
    u, v = np.meshgrid(np.linspace(-2, 2, 60), np.linspace(-1, 1, 30))
    pts = np.column_stack([u.ravel(), v.ravel(), np.full(u.size, 10.0)])
    labels = np.full(len(pts), CLASSES.index("car"))
    cam = VirtualCamera(T_world_cam=np.eye(4), K=K, image_hw=(60, 80))
    image, _, render = render_png.render_cloud(pts, render_png.label_colours(labels), camera=cam)
    assert image[30, 40].tolist() == [0, 0, 142]           # the plane's centre, car blue
    assert image[0, 0].tolist() == [255, 255, 255]         # background
    # frusta: a camera 5 m ahead looking back at the virtual camera draws red lines
    T = look_at([0.0, 0.0, 5.0], [0.0, 0.0, 20.0], [0, -1, 0])
    img2, _, _ = render_png.render_cloud(pts[:0], np.zeros((0, 3), np.uint8), camera=cam,
                                         poses=T[None], K=K, frame_hw=(60, 80),
                                         frustum_size=2.0)
    red = (img2[..., 0] > 150) & (img2[..., 1] < 100) & (img2[..., 2] < 100)
    assert red.sum() > 20
    path = tmp_path / "cloud.png"
    got = render_png.save_cloud_png(path, pts, labels=labels, camera=cam, title="a plane")
    assert got is cam
    assert read_rgb(path).shape[2] == 3
    handles = render_png.class_legend_handles(labels)
    assert [h.get_label() for h in handles] == ["car"]


def test_cloud_png_colour_bar_and_auto_view(tmp_path):
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(-5, 5, 500), rng.uniform(0, 2, 500),
                           rng.uniform(2, 30, 500)])
    poses = np.tile(np.eye(4), (3, 1, 1))
    poses[:, 2, 3] = [0.0, 1.0, 2.0]
    cam = render_png.save_cloud_png(tmp_path / "v.png", pts, values=pts[:, 2],
                                    value_label="z (m)", tau=10.0, poses=poses, K=K,
                                    frame_hw=(60, 80), picture_hw=(90, 160))
    assert cam.image_hw == (90, 160)
    assert read_rgb(tmp_path / "v.png").shape[0] > 90
    with pytest.raises(ShapeError, match="exactly one of values, labels, colours"):
        render_png.save_cloud_png(tmp_path / "x.png", pts, values=pts[:, 0], labels=pts[:, 0])
    with pytest.raises(ShapeError, match="500 values"):
        render_png.save_cloud_png(tmp_path / "x.png", pts, values=pts[:3, 0], camera=cam)
    with pytest.raises(ShapeError, match="500 labels"):
        render_png.save_cloud_png(tmp_path / "x.png", pts, labels=np.zeros(3, int), camera=cam)
    with pytest.raises(ShapeError, match="a camera, or the sequence's poses"):
        render_png.save_cloud_png(tmp_path / "x.png", pts, values=pts[:, 0])
    assert not (tmp_path / "x.png").exists()


def test_value_range():
    assert render_png.value_range(np.array([np.nan]), None, None) == (0.0, 1.0)
    lo, hi = render_png.value_range(np.arange(101.0))
    assert (lo, hi) == (2.0, 98.0)
    assert render_png.value_range(np.ones(4), 0.5, None) == (0.5, 1.0)


def test_seg_vis_confusion_heat_and_panel_files(tmp_path):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (40, 120, 3), dtype=np.uint8)
    labels = rng.integers(0, 19, (40, 120)).astype(np.uint8)
    uv = np.column_stack([rng.uniform(0, 119, 50), rng.uniform(0, 39, 50)])
    pred = rng.integers(0, 19, 50)
    depth = rng.uniform(1, 50, (20, 60)).astype(np.float32)
    depth[0, 0] = 0
    for pseudo in (labels, None):
        p = figures.save_seg_vis(tmp_path / "vis", "00", 7, rgb, pseudo, uv, pred, pred, depth)
        assert p == tmp_path / "vis" / "00" / "000007.png"
        assert read_rgb(p).ndim == 3
    with pytest.raises(ShapeError, match="50 predicted labels"):
        figures.save_seg_panel(tmp_path / "bad.png", rgb, labels, uv, pred[:3], depth)
    cm = np.zeros((19, 19), np.int64)
    np.add.at(cm, (pred, pred), 1)
    assert read_rgb(figures.save_confusion_png(tmp_path / "cm.png", cm)).ndim == 3
    assert figures.save_seg_confusion(tmp_path / "vis", cm) == tmp_path / "vis" / "confusion.png"
    with pytest.raises(ShapeError, match=r"a \(19, 19\) confusion matrix"):
        figures.save_confusion_png(tmp_path / "bad.png", cm[:3, :3])
    heat = rng.uniform(0, 1, (40, 120))
    heat[:5] = np.nan
    assert read_rgb(figures.save_heat_overlay_png(tmp_path / "h.png", rgb, heat, "h",
                                                  tau=0.5)).ndim == 3
    cloud = rng.integers(0, 255, (54, 96, 3), dtype=np.uint8)
    assert read_rgb(figures.save_query_panel(tmp_path / "q.png", rgb, cloud, heat, depth,
                                             "car", tau=0.5)).ndim == 3
    assert not (tmp_path / "bad.png").exists()


def test_crop_to_content():
    pic = np.full((50, 60, 3), 255, np.uint8)
    pic[20:25, 30:41] = 0
    out = figures.crop_to_content(pic, margin=2)
    assert out.shape == (9, 15, 3)
    assert (out[2:7, 2:13] == 0).all() and (out[0] == 255).all()
    blank = np.full((5, 6, 3), 255, np.uint8)
    assert figures.crop_to_content(blank) is blank
