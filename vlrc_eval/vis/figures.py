"""Figures for people: heat maps over images, label pictures, ``kitti-seg --save-vis`` panels,
confusion matrices and the seed-paper-like query panel (input frame, point cloud, prompt heat
map, depth). matplotlib (Agg) and OpenCV, imported on first use; files written atomically.

Every picture carries a title, and a colour bar (with its unit) or a legend naming the
Cityscapes classes it shows.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ..cityscapes import CLASSES, IGNORE
from ..errors import ShapeError
from .render_png import (INVALID_HEX, add_class_legend, add_colour_bar, colour_map,
                         label_colours, pyplot, save_figure, value_range)

DEPTH_CMAP = "magma_r"  # near = bright, as monodepth2's pictures
HEAT_CMAP = "turbo"


def heat_overlay(rgb: np.ndarray, heat: np.ndarray, vmin: float, vmax: float,
                 alpha: float = 0.6, cmap: str = HEAT_CMAP) -> np.ndarray:
    """Blend a heat map over an image.

    rgb: (H, W, 3) uint8 RGB. heat: (H, W) float scores; NaN = no score (the image shows
    through, greyed). Returns (H, W, 3) uint8 RGB: ``(1 - alpha) * grey(rgb) + alpha *
    cmap(heat)`` where a score exists, ``grey(rgb)`` elsewhere.
    """
    rgb = np.asarray(rgb)
    heat = np.asarray(heat, dtype=np.float64)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or heat.shape != rgb.shape[:2]:
        raise ShapeError(where="heat overlay", expected="an (H, W, 3) image and an (H, W) map",
                         found=f"shapes {rgb.shape} and {heat.shape}",
                         fix="resample the heat map to the image grid")
    grey = rgb.astype(np.float32).mean(axis=2, keepdims=True).repeat(3, axis=2)
    span = max(vmax - vmin, 1e-12)
    t = np.clip((np.nan_to_num(heat, nan=vmin) - vmin) / span, 0.0, 1.0)
    colours = colour_map(cmap)(t)[..., :3].astype(np.float32) * 255.0
    has = np.isfinite(heat)[..., None]
    out = np.where(has, (1.0 - alpha) * grey + alpha * colours, grey)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def points_picture(rgb: np.ndarray, uv: np.ndarray, colours: np.ndarray, radius: int = 2,
                   dim: float = 0.45) -> np.ndarray:
    """Sparse points (LiDAR pixels) drawn as filled discs over a dimmed grey image.

    rgb: (H, W, 3) uint8. uv: (N, 2) float image pixels (u = column, v = row).
    colours: (N, 3) uint8 RGB. Returns (H, W, 3) uint8.
    """
    import cv2

    grey = rgb.astype(np.float32).mean(axis=2, keepdims=True).repeat(3, axis=2)
    out = np.ascontiguousarray(np.round(grey * dim + 255 * (1 - dim) * 0.35).astype(np.uint8))
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    order = np.argsort(-uv[:, 1], kind="stable")  # nearer rows last (roughly on top)
    for (u, v), c in zip(np.round(uv[order]).astype(int), np.asarray(colours)[order]):
        cv2.circle(out, (int(u), int(v)), radius, tuple(int(x) for x in c), -1, cv2.LINE_8)
    return out


def label_picture(labels: np.ndarray, rgb: np.ndarray | None = None,
                  blend: float = 0.75) -> np.ndarray:
    """labels: (H, W) int trainIds (255 = ignore, grey) -> (H, W, 3) uint8 palette colours,
    blended with ``rgb`` (H, W, 3) uint8 when given (``blend`` = weight of the labels)."""
    out = label_colours(labels).astype(np.float32)
    if rgb is not None:
        out = blend * out + (1 - blend) * np.asarray(rgb, dtype=np.float32)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def _panel_figure(n_rows: int, image_hw: Sequence[int], width_in: float = 9.0,
                  side_in: float = 3.0):
    """A column of ``n_rows`` picture axes, each with a side axis (legend or colour bar)."""
    plt = pyplot()
    h, w = (int(x) for x in image_hw)
    row_in = width_in * h / w + 0.4
    fig = plt.figure(figsize=(width_in + side_in, row_in * n_rows + 0.1), dpi=110)
    W, H = fig.get_size_inches()
    rows = []
    for i in range(n_rows):
        bottom = (H - 0.1 - (i + 1) * row_in) / H
        ax = fig.add_axes([0.0, bottom, width_in / W, (row_in - 0.4) / H])
        ax.set_axis_off()
        side = fig.add_axes([(width_in + 0.15) / W, bottom + 0.05 * row_in / H,
                             0.2 / W, (row_in - 0.55) / H])
        rows.append((ax, side))
    return fig, rows


def save_seg_panel(path: str | Path, rgb: np.ndarray, pseudo_labels: np.ndarray | None,
                   uv: np.ndarray, pred_labels: np.ndarray, depth: np.ndarray,
                   gt_labels: np.ndarray | None = None, title: str = "",
                   class_names: Sequence[str] = CLASSES, depth_max: float | None = None,
                   reference: str = "pseudo labels") -> Path:
    """The ``kitti-seg --save-vis`` picture of one frame: input | the reference that was
    scored | fused prediction | depth, stacked top to bottom.

    reference: what ``gt_labels`` are, named in the second row's title and in the accuracy
    ("pseudo labels", or "LiDAR labels", which are drawn at their points: pass
    ``pseudo_labels=None``).

    rgb: (H, W, 3) uint8, image_2. pseudo_labels: (H, W) uint8 trainIds (255 = ignore), or None
    (then the scored points' labels ``gt_labels`` are drawn in that panel).
    uv: (N, 2) float, the scored LiDAR pixels. pred_labels: (N,) int fused prediction.
    gt_labels: (N,) int pseudo label of each scored point (for the accuracy in the title).
    depth: (h, w) float, metres, the predicted depth (any grid; drawn over the image's extent;
    invalid = grey). depth_max: metres at the end of the colour bar (default 95th percentile).
    """
    rgb = np.asarray(rgb)
    H, W = rgb.shape[:2]
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    pred_labels = np.asarray(pred_labels).reshape(-1)
    if pred_labels.shape[0] != uv.shape[0]:
        raise ShapeError(where="save_seg_panel", expected=f"{uv.shape[0]} predicted labels (one "
                         "per scored pixel)", found=f"{pred_labels.shape[0]}",
                         fix="pass the labels of the scored pixels")
    fig, rows = _panel_figure(4, (H, W))
    (a0, s0), (a1, s1), (a2, s2), (a3, s3) = rows
    a0.imshow(rgb)
    a0.set_title(f"{title}: input (camera 2)" if title else "input (camera 2)", fontsize=10)
    s0.set_axis_off()
    if pseudo_labels is not None:
        a1.imshow(label_picture(pseudo_labels, rgb), interpolation="nearest")
        shown1 = np.asarray(pseudo_labels)
        a1.set_title(f"reference: {reference} (dense, over the input; grey: ignore)",
                     fontsize=10)
    else:
        g = np.asarray(gt_labels).reshape(-1)
        a1.imshow(points_picture(rgb, uv, label_colours(g), radius=max(1, int(round(W / 600)))))
        shown1 = g
        a1.set_title(f"reference: {reference} at the {len(g)} scored LiDAR points",
                     fontsize=10)
    s1.set_axis_off()
    add_class_legend(s1, shown1, class_names)
    dot = max(1, int(round(W / 600)))  # 2 pixels at KITTI's 1241, 1 at 320
    a2.imshow(points_picture(rgb, uv, label_colours(pred_labels), radius=dot))
    acc = ""
    if gt_labels is not None:
        g = np.asarray(gt_labels).reshape(-1)
        keep = g != IGNORE
        if keep.any():
            acc = (f", accuracy {np.mean(pred_labels[keep] == g[keep]):.1%} against the "
                   f"{reference}")
    a2.set_title(f"fused 3D prediction at {len(uv)} LiDAR points{acc}", fontsize=10)
    s2.set_axis_off()
    add_class_legend(s2, pred_labels, class_names)
    depth = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(depth) & (depth > 0)
    vmax = depth_max if depth_max is not None else (
        float(np.percentile(depth[valid], 95)) if valid.any() else 1.0)
    cmap = colour_map(DEPTH_CMAP).with_extremes(bad=INVALID_HEX)
    a3.imshow(np.where(valid, depth, np.nan), cmap=cmap, vmin=0.0, vmax=vmax,
              interpolation="nearest", extent=(-0.5, W - 0.5, H - 0.5, -0.5))
    a3.set_title(f"predicted depth ({depth.shape[1]}x{depth.shape[0]}; grey: invalid)",
                 fontsize=10)
    add_colour_bar(fig, s3, DEPTH_CMAP, 0.0, vmax, "depth (m)")
    return save_figure(fig, path)


def save_seg_vis(folder: str | Path, seq: str, frame: int, rgb: np.ndarray,
                 pseudo_labels: np.ndarray | None, uv: np.ndarray, gt_labels: np.ndarray,
                 pred_labels: np.ndarray, depth: np.ndarray,
                 class_names: Sequence[str] = CLASSES, lidar_labels: bool = False) -> Path:
    """The ``kitti-seg --save-vis DIR`` hook for one evaluated frame: writes
    ``DIR/<seq>/<frame:06d>.png`` (:func:`save_seg_panel`).

    rgb: (H, W, 3) uint8 image_2. pseudo_labels: (H, W) uint8 dense trainIds, or None (an
    evaluation set without the label images). uv: (N, 2) int/float LiDAR pixels scored;
    gt_labels, pred_labels: (N,) int their pseudo labels and fused predictions. depth: (h, w)
    float metres, the dump's depth of the frame. lidar_labels: ``gt_labels`` are SemanticKITTI's
    (then they, not the pseudo labels, are drawn: the reference that was scored).
    """
    return save_seg_panel(Path(folder) / seq / f"{int(frame):06d}.png", rgb,
                          None if lidar_labels else pseudo_labels, uv, pred_labels, depth,
                          gt_labels=gt_labels, title=f"sequence {seq}, frame {int(frame)}",
                          class_names=class_names,
                          reference="LiDAR labels (SemanticKITTI)" if lidar_labels
                          else "pseudo labels")


def save_seg_confusion(folder: str | Path, confusion: np.ndarray,
                       class_names: Sequence[str] = CLASSES, title: str = "") -> Path:
    """The ``kitti-seg --save-vis DIR`` confusion picture: ``DIR/confusion.png`` of the whole
    evaluation's (C, C) int64 matrix (rows ground truth, columns prediction)."""
    return save_confusion_png(Path(folder) / "confusion.png", confusion, class_names, title)


def save_confusion_png(path: str | Path, confusion: np.ndarray,
                       class_names: Sequence[str] = CLASSES, title: str = "") -> Path:
    """The confusion matrix as a heat map: rows ground truth, columns prediction, each row
    divided by its ground-truth count (so the diagonal is the per-class accuracy); rows of
    classes without ground truth are grey. Cells show the percentage where >= 1 %.

    confusion: (C, C) int64 counts (rows ground truth, columns prediction).
    """
    cm = np.asarray(confusion)
    if cm.ndim != 2 or cm.shape[0] != cm.shape[1] or cm.shape[0] != len(class_names):
        raise ShapeError(where="save_confusion_png", expected=f"a ({len(class_names)}, "
                         f"{len(class_names)}) confusion matrix", found=f"shape {cm.shape}",
                         fix="pass the confusion over the evaluated classes")
    plt = pyplot()
    support = cm.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rows = np.where(support[:, None] > 0, cm / np.maximum(support[:, None], 1), np.nan)
    c = cm.shape[0]
    fig, ax = plt.subplots(figsize=(0.42 * c + 3.2, 0.42 * c + 2.2), dpi=110)
    cmap = colour_map("Blues").with_extremes(bad=INVALID_HEX)
    im = ax.imshow(rows, cmap=cmap, vmin=0.0, vmax=1.0, interpolation="nearest")
    ax.set_xticks(range(c), class_names, rotation=60, ha="right", fontsize=8)
    ax.set_yticks(range(c), [f"{n} ({s})" for n, s in zip(class_names, support)], fontsize=8)
    ax.set_xlabel("prediction", fontsize=9)
    ax.set_ylabel("ground truth (points)", fontsize=9)
    for i in range(c):
        for j in range(c):
            v = rows[i, j]
            if np.isfinite(v) and v >= 0.01:
                ax.text(j, i, f"{100 * v:.0f}", ha="center", va="center", fontsize=6,
                        color="white" if v > 0.5 else "black")
    bar = fig.colorbar(im, ax=ax, fraction=0.04, pad=0.02)
    bar.set_label("share of the row's ground-truth points", fontsize=8)
    ax.set_title(f"{title or 'confusion matrix'}\n(each row divided by its ground-truth "
                 "count; cells in %)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def save_heat_overlay_png(path: str | Path, rgb: np.ndarray, heat: np.ndarray, title: str,
                          vmin: float | None = None, vmax: float | None = None,
                          value_label: str = "score", tau: float | None = None) -> Path:
    """One image with a heat map blended over it, a title and a colour bar.

    rgb: (H, W, 3) uint8. heat: (H, W) float, NaN = no score.
    """
    vmin, vmax = value_range(heat, vmin, vmax)
    overlay = heat_overlay(rgb, heat, vmin, vmax)
    if tau is not None:
        overlay = _outline(overlay, np.nan_to_num(heat, nan=-np.inf) > tau)
    from .render_png import picture_figure

    fig, ax, side = picture_figure(rgb.shape[:2], side="bar")
    ax.imshow(overlay, interpolation="nearest")
    ax.set_title(title, fontsize=11)
    add_colour_bar(fig, side, HEAT_CMAP, vmin, vmax, value_label, tau)
    return save_figure(fig, path)


def crop_to_content(picture: np.ndarray, background: Sequence[int] = (255, 255, 255),
                    margin: int = 8) -> np.ndarray:
    """picture: (H, W, 3) uint8. Returns the smallest window (plus ``margin`` pixels) holding
    every pixel that is not ``background``; the picture itself when it is all background."""
    content = np.any(picture != np.asarray(background, dtype=picture.dtype), axis=2)
    if not content.any():
        return picture
    rows, cols = np.flatnonzero(content.any(axis=1)), np.flatnonzero(content.any(axis=0))
    r0, r1 = max(rows[0] - margin, 0), min(rows[-1] + margin + 1, picture.shape[0])
    c0, c1 = max(cols[0] - margin, 0), min(cols[-1] + margin + 1, picture.shape[1])
    return picture[r0:r1, c0:c1]


def _outline(image: np.ndarray, mask: np.ndarray, colour=(255, 255, 255)) -> np.ndarray:
    """Draw the border of ``mask`` (H, W) bool on ``image`` (H, W, 3) uint8 (a copy)."""
    import cv2

    m = mask.astype(np.uint8)
    edge = cv2.dilate(m, np.ones((3, 3), np.uint8)) - cv2.erode(m, np.ones((3, 3), np.uint8))
    out = image.copy()
    out[edge > 0] = colour
    return out


def save_query_panel(path: str | Path, rgb: np.ndarray, cloud_picture: np.ndarray,
                     heat: np.ndarray, depth: np.ndarray, query: str,
                     vmin: float | None = None, vmax: float | None = None,
                     value_label: str = "score", tau: float | None = None,
                     frame_label: str = "") -> Path:
    """The seed-paper-like figure: input frame | point cloud | prompt heat map | depth.

    rgb: (H, W, 3) uint8 input frame. cloud_picture: (h, w, 3) uint8, a render of the cloud
    coloured by the query's score. heat: (H, W) float score per pixel (NaN = none).
    depth: (hd, wd) float metres, predicted depth (drawn over the image's extent).
    """
    plt = pyplot()
    vmin, vmax = value_range(heat, vmin, vmax)
    H, W = rgb.shape[:2]
    cloud_picture = crop_to_content(cloud_picture)
    ch, cw = cloud_picture.shape[:2]
    col_in = 5.2
    img_h = col_in * H / W
    cloud_h = min(col_in * ch / cw, 3.2)  # a tall render is shown smaller, not the page longer
    fig = plt.figure(figsize=(2 * col_in + 1.4, img_h + cloud_h + 1.3), dpi=110)
    FW, FH = fig.get_size_inches()

    def axes(x_in, y_in, w_in, h_in):
        ax = fig.add_axes([x_in / FW, y_in / FH, w_in / FW, h_in / FH])
        ax.set_axis_off()
        return ax

    top = FH - 0.35 - img_h
    a_in = axes(0.05, top, col_in, img_h)
    a_in.imshow(rgb)
    a_in.set_title(f"input frame {frame_label}".strip(), fontsize=10)
    a_heat = axes(col_in + 0.25, top, col_in, img_h)
    overlay = heat_overlay(rgb, heat, vmin, vmax)
    if tau is not None:
        overlay = _outline(overlay, np.nan_to_num(heat, nan=-np.inf) > tau)
    a_heat.imshow(overlay, interpolation="nearest")
    a_heat.set_title(f'prompt heat map: "{query}"', fontsize=10)
    bottom = 0.3
    a_cloud = axes(0.05, bottom, col_in, cloud_h)
    a_cloud.imshow(cloud_picture, interpolation="nearest")
    a_cloud.set_title(f'point cloud, coloured by "{query}" (colour bar above)', fontsize=10)
    a_depth = axes(col_in + 0.25, bottom + max(cloud_h - img_h, 0) / 2, col_in, img_h)
    d = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    dmax = float(np.percentile(d[valid], 95)) if valid.any() else 1.0
    cmap = colour_map(DEPTH_CMAP).with_extremes(bad=INVALID_HEX)
    a_depth.imshow(np.where(valid, d, np.nan), cmap=cmap, vmin=0.0, vmax=dmax,
                   interpolation="nearest", extent=(-0.5, W - 0.5, H - 0.5, -0.5))
    a_depth.set_title("predicted depth (grey: invalid)", fontsize=10)
    heat_bar = fig.add_axes([(2 * col_in + 0.4) / FW, top / FH, 0.15 / FW, img_h / FH])
    add_colour_bar(fig, heat_bar, HEAT_CMAP, vmin, vmax, value_label, tau)
    depth_bar = fig.add_axes([(2 * col_in + 0.4) / FW,
                              (bottom + max(cloud_h - img_h, 0) / 2) / FH, 0.15 / FW,
                              img_h / FH])
    add_colour_bar(fig, depth_bar, DEPTH_CMAP, 0.0, dmax, "depth (m)")
    return save_figure(fig, path)
