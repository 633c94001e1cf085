"""What each picture says (titles, legends, colour bars kept in the PNG) and the colours that
carry meaning (invalid grey, few-point bins grey, right / wrong)."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from vlrc_eval.errors import ShapeError
from vlrc_eval.vis.render_png import INVALID_RGB, png_description


def count_rgb(path, rgb) -> int:
    image = cv2.imread(str(path))[:, :, ::-1]
    return int(np.all(image == np.array(rgb, np.uint8), axis=2).sum())


def test_depth_picture_invalid_is_grey_and_the_title_has_the_frame_numbers(tmp_path):
    from vlrc_eval.vis.depth_vis import save_depth_vis
    from vlrc_eval.metrics.depth import error_sums, metrics_from_sums

    rng = np.random.default_rng(0)
    gt = rng.uniform(2, 30, (40, 120))
    pred = gt * 1.1
    mask = np.ones(gt.shape, bool)
    sky = np.zeros(gt.shape, bool)
    sky[:10] = True
    with_sky = np.where(sky, 0.0, pred)  # the dump's sky: 0 = invalid
    metrics = metrics_from_sums(error_sums(gt[~sky], pred[~sky]))
    assert metrics["abs_rel"] == pytest.approx(np.mean(np.abs(pred[~sky] - gt[~sky]) / gt[~sky]))
    a = save_depth_vis(tmp_path / "a.png", gt, pred, 1.0, 0.0, mask, 1e-3, 80.0,
                       title="sequence 00, frame 3", metrics=metrics)
    b = save_depth_vis(tmp_path / "b.png", gt, with_sky, 1.0, 0.0, mask & ~sky, 1e-3, 80.0,
                       title="sequence 00, frame 3", metrics=metrics)
    text = png_description(b)
    assert "sequence 00, frame 3, AbsRel 0.1000, δ1 100.0 %" in text
    assert "invalid / not evaluated" in text and "1200 invalid pixels" in text
    # the sky is grey in all three panels (1200 pixels each, drawn larger): more grey pixels
    assert count_rgb(b, INVALID_RGB) > count_rgb(a, INVALID_RGB) + 3 * 1200


def test_pose_plots_plane_legend_colour_bar_and_error_lines(tmp_path):
    from vlrc_eval.vis.trajectory_plots import (save_error_plot, save_rpe_plot,
                                               save_trajectory_plot)

    rng = np.random.default_rng(0)
    T = np.tile(np.eye(4), (20, 1, 1))
    T[:, 0, 3] = np.linspace(0, 5, 20)
    T[:, 2, 3] = np.linspace(0, 30, 20)
    E = T.copy()
    E[:, :3, 3] += rng.normal(0, 0.1, (20, 3))
    err = np.linalg.norm(E[:, :3, 3] - T[:, :3, 3], axis=1)
    texts = {}
    for plane, axes in (("xz", ("x (m)", "z (m)")), ("xy", ("x (m)", "y (m)")),
                        ("yz", ("y (m)", "z (m)"))):
        p = save_trajectory_plot(tmp_path / f"{plane}.png", T, E, err, "sequence 00",
                                 plane=plane)
        texts[plane] = png_description(p).splitlines()
        assert [t for t in texts[plane] if t.endswith(" (m)") and len(t) == 5] == list(axes)
        assert f"sequence 00\n{plane} plane" in png_description(p)
    for entry in ("reference", "estimate (aligned), coloured by APE", "start", "APE (m)"):
        assert entry in texts["xz"]
    rmse = float(np.sqrt(np.mean(err ** 2)))  # the plain definition
    text = png_description(save_error_plot(tmp_path / "ape.png", err, "APE", "m", "t"))
    assert f"rmse {rmse:.4g}" in text and f"median {np.median(err):.4g}" in text
    assert f"std {np.std(err):.4g}" in text and "APE (m)" in text
    text = png_description(save_rpe_plot(tmp_path / "rpe.png", err[:5], err[5:10],
                                         np.arange(5), "r"))
    assert "RPE trans (m)" in text and "RPE rot (deg)" in text


def test_coverage_bins_in_order_with_counts_and_few_points_grey(tmp_path):
    from _result_sets import COVERAGE
    from vlrc_eval.vis.seg_diagnostic_figures import bin_order, save_coverage_png

    assert sorted(COVERAGE["by_views"], key=bin_order) == ["1", "2-4", "5-9", "10+"]
    assert sorted(COVERAGE["by_range"], key=bin_order) == ["0-10 m", "10-20 m", "20-40 m",
                                                           ">40 m"]
    p = save_coverage_png(tmp_path / "c.png", COVERAGE, "kitti-seg coverage (1 frame)")
    text = png_description(p)
    assert "bins under 100 points in grey" in text and "(1 frame)" in text
    assert "mIoU" in text and "overall acc." in text
    grey = (200, 200, 200)  # the few-point bars (antialiased edges elsewhere hold a few)
    many = {k: v for k, v in COVERAGE.items()}
    many["by_views"] = {b: {**v, "n_points": 1000} for b, v in COVERAGE["by_views"].items()}
    many["by_range"] = {b: {**v, "n_points": 1000} for b, v in COVERAGE["by_range"].items()}
    assert count_rgb(p, grey) > count_rgb(save_coverage_png(tmp_path / "d.png", many),
                                          grey) + 2000


def test_class_iou_bars_say_undefined(tmp_path):
    from vlrc_eval.vis.seg_diagnostic_figures import class_iou, save_class_iou_png

    rows = [{"name": "road", "iou": 0.9}, {"name": "rider", "iou": None},
            {"name": "train", "iou": 0.0}]
    assert class_iou(rows) == {"road": 0.9, "rider": None, "train": 0.0}
    p = save_class_iou_png(tmp_path / "c.png", {"a": rows, "b": rows[::-1]}, "per class")
    text = png_description(p)
    assert "n/a: undefined (no point of the class)" in text and "a" in text.splitlines()


def test_cloud_legend_names_the_first_camera_and_right_wrong(tmp_path):
    from vlrc_eval.vis.render_png import RIGHT_RGB, WRONG_RGB, save_cloud_png

    rng = np.random.default_rng(0)
    pts = rng.uniform([-5, -2, 5], [5, 2, 30], (3000, 3))
    labels = rng.integers(0, 3, 3000)
    correct = (rng.uniform(size=3000) < 0.7).astype(int)
    poses = np.tile(np.eye(4), (3, 1, 1))
    poses[:, 2, 3] = [0, 1, 2]
    K = np.array([[100.0, 0, 80], [0, 100, 30], [0, 0, 1]])
    p = tmp_path / "cloud.png"
    save_cloud_png(p, pts, labels=labels, correct=correct, poses=poses, K=K,
                   frame_hw=(60, 160), first_frame=7, picture_hw=(120, 200), radius=2)
    text = png_description(p).splitlines()
    for entry in ("first camera (frame 7)", "other cameras", "right", "wrong", "road"):
        assert entry in text
    assert count_rgb(p, RIGHT_RGB) > count_rgb(p, WRONG_RGB) > 0
    with pytest.raises(ShapeError, match="right/wrong flags"):
        save_cloud_png(p, pts, labels=labels, correct=correct[:10], poses=poses, K=K,
                       frame_hw=(60, 160))
