"""Pictures of point clouds: colour the points, render them headless, draw the cameras, write PNG.

The rendering itself is :mod:`vlrc_eval.geometry.render` (numpy z-buffer with splats); this
module colours the points (a scalar through a matplotlib colour map, or Cityscapes trainIds
through the Cityscapes palette), draws the sequence's camera frusta with OpenCV (the first
camera in red, the others in dark grey) and writes a matplotlib (Agg) figure with a title and a
colour bar or a legend naming the classes shown. Every file is written atomically.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ..cityscapes import CLASSES, PALETTE
from ..errors import ShapeError
from ..geometry.render import (Render, VirtualCamera, auto_camera, frustum_segments,
                               project_segments, render_points)
from ..io.atomic import atomic_path

IGNORE_RGB = (160, 160, 160)  # points with label 255 (or NaN values) are drawn grey
INVALID_HEX = "#d9d9d9"  # invalid depth / no value in every picture (named in its legend)
INVALID_RGB = (217, 217, 217)
FIRST_CAMERA_RGB = (220, 30, 30)
CAMERA_RGB = (60, 60, 60)
RIGHT_RGB = (40, 170, 70)  # right / wrong overlay of scored points (mmseg / OpenScene style)
WRONG_RGB = (225, 40, 40)


def pyplot():
    """matplotlib.pyplot on the Agg backend (headless), imported on first use."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def colour_map(name: str):
    import matplotlib

    return matplotlib.colormaps[name]


def scalar_colours(values: np.ndarray, vmin: float, vmax: float, cmap: str = "turbo",
                   bad: Sequence[int] = IGNORE_RGB) -> np.ndarray:
    """values: (N,) float, any unit; NaN = no value (drawn ``bad``).
    Returns (N, 3) uint8 RGB of ``cmap`` over [vmin, vmax] (clipped)."""
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    span = max(float(vmax) - float(vmin), 1e-12)
    t = np.clip((values - float(vmin)) / span, 0.0, 1.0)
    rgba = colour_map(cmap)(np.nan_to_num(t, nan=0.0))
    out = np.round(rgba[:, :3] * 255.0).astype(np.uint8)
    out[~np.isfinite(values)] = np.asarray(bad, dtype=np.uint8)
    return out


def label_colours(labels: np.ndarray, palette: Sequence[Sequence[int]] = PALETTE) -> np.ndarray:
    """labels: (...) int Cityscapes trainIds (0..18; 255 = ignore, drawn grey).
    Returns (..., 3) uint8 RGB of the Cityscapes palette."""
    labels = np.asarray(labels)
    table = np.tile(np.asarray(IGNORE_RGB, dtype=np.uint8), (256, 1))
    table[: len(palette)] = np.asarray(palette, dtype=np.uint8)
    if labels.size and (labels.min() < 0 or labels.max() > 255):
        raise ShapeError(where="labels", expected="trainIds 0..18 or 255",
                         found=f"values {int(labels.min())}..{int(labels.max())}",
                         fix="pass Cityscapes trainIds")
    return table[labels.astype(np.intp)]


def class_legend_handles(labels: np.ndarray, names: Sequence[str] = CLASSES,
                         palette: Sequence[Sequence[int]] = PALETTE) -> list:
    """matplotlib patches, one per class present in ``labels`` (..., int), in trainId order."""
    from matplotlib.patches import Patch

    present = np.unique(np.asarray(labels).reshape(-1))
    return [Patch(facecolor=np.asarray(palette[k]) / 255.0, edgecolor="none", label=names[k])
            for k in present if 0 <= k < len(names)]


def draw_cameras(image: np.ndarray, camera: VirtualCamera, poses: np.ndarray,
                 K: np.ndarray, image_hw: Sequence[int], size: float) -> np.ndarray:
    """Draw camera frusta on a rendered picture (in place, and returned).

    image: (H, W, 3) uint8 RGB, the picture of ``camera``.
    poses: (T, 4, 4) float64 T_world_cam of the cameras. K: (3, 3) or (T, 3, 3) float64, their
    intrinsics for images of (h, w) = ``image_hw``. size: metres, depth of each pyramid.
    """
    import cv2

    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    K = np.asarray(K, dtype=np.float64)
    Ks = np.broadcast_to(K, (len(poses), 3, 3)) if K.ndim == 2 else K
    shift = 4  # sub-pixel precision of cv2.line
    order = list(range(1, len(poses))) + [0] if len(poses) else []  # first camera on top
    for i in order:
        segs = project_segments(frustum_segments(poses[i], Ks[i], image_hw, size), camera)
        colour = FIRST_CAMERA_RGB if i == 0 else CAMERA_RGB
        for a, b in segs:
            pa = tuple(int(round(c * (1 << shift))) for c in a)
            pb = tuple(int(round(c * (1 << shift))) for c in b)
            cv2.line(image, pa, pb, colour, 2 if i == 0 else 1, cv2.LINE_AA, shift)
    return image


def render_cloud(points_world: np.ndarray, colours: np.ndarray,
                 camera: VirtualCamera | None = None, poses: np.ndarray | None = None,
                 K: np.ndarray | None = None, frame_hw: Sequence[int] | None = None,
                 picture_hw: Sequence[int] = (540, 960), radius: int = 1,
                 background: Sequence[int] = (255, 255, 255),
                 frustum_size: float | None = None) -> tuple[np.ndarray, VirtualCamera, Render]:
    """Render coloured points, with the cameras' frusta when ``poses`` are given.

    points_world: (N, 3) float, metres. colours: (N, 3) uint8 RGB.
    camera: the virtual camera, or None for :func:`~vlrc_eval.geometry.render.auto_camera`
        behind and above ``poses[0]`` (needs ``poses``).
    poses: (T, 4, 4) float64 T_world_cam of the sequence's cameras, or None.
    K: (3, 3) or (T, 3, 3) float64 and frame_hw (h, w): the cameras' intrinsics and image size
        (for the frusta; without them no frusta are drawn).
    frustum_size: metres (default: 2 % of the picture's reach, at least 0.5 m).
    Returns the picture (H, W, 3) uint8 RGB, the camera used and the :class:`Render`.
    """
    points_world = np.asarray(points_world, dtype=np.float64)
    if camera is None:
        if poses is None or len(poses) == 0:
            raise ShapeError(where="render", expected="a camera, or the sequence's poses for "
                             "the automatic viewpoint", found="neither",
                             fix="pass poses (T_world_cam) or a VirtualCamera")
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        camera = auto_camera(points_world, poses[0], picture_hw,
                             extra_points=poses[:, :3, 3])
    render = render_points(points_world, camera, radius=radius)
    image = render.colourise(colours, background=background)
    if poses is not None and K is not None and frame_hw is not None and len(poses):
        if frustum_size is None:
            finite = points_world[np.isfinite(points_world).all(axis=1)]
            extent = float(np.ptp(finite, axis=0).max()) if len(finite) else 10.0
            frustum_size = max(0.5, 0.02 * extent)
        draw_cameras(image, camera, poses, K, frame_hw, frustum_size)
    return image, camera, render


def save_cloud_png(path: str | Path, points_world: np.ndarray, *,
                   values: np.ndarray | None = None, labels: np.ndarray | None = None,
                   colours: np.ndarray | None = None, title: str = "",
                   value_label: str = "", vmin: float | None = None, vmax: float | None = None,
                   cmap: str = "turbo", tau: float | None = None,
                   camera: VirtualCamera | None = None, poses: np.ndarray | None = None,
                   K: np.ndarray | None = None, frame_hw: Sequence[int] | None = None,
                   picture_hw: Sequence[int] = (540, 960), radius: int = 1,
                   class_names: Sequence[str] = CLASSES, correct: np.ndarray | None = None,
                   first_frame: int | None = 0) -> VirtualCamera:
    """Write a PNG of a point cloud with a title and a colour bar or a class legend.

    points_world: (N, 3) float, metres. Exactly one of:
    values: (N,) float scores (colour bar labelled ``value_label`` over [vmin, vmax], default
        the 2nd..98th percentiles; ``tau`` is marked on the bar);
    labels: (N,) int Cityscapes trainIds (legend with the names of the classes shown);
    colours: (N, 3) uint8 RGB (no bar, no legend).
    correct: with ``labels``, (N,) int (1 right, 0 wrong, else no reference): the same view
    coloured right / wrong is drawn under the labels. first_frame: the frame of ``poses[0]``
    (named in the legend beside its red frustum).
    The other arguments are :func:`render_cloud`'s. Returns the camera used (so several
    pictures can share one viewpoint).
    """
    if sum(x is not None for x in (values, labels, colours)) != 1:
        raise ShapeError(where="save_cloud_png", expected="exactly one of values, labels, "
                         "colours", found="none or several", fix="colour the points one way")
    n = len(points_world)
    norm = None
    if values is not None:
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        if values.shape[0] != n:
            raise ShapeError(where="save_cloud_png", expected=f"{n} values (one per point)",
                             found=f"{values.shape[0]}", fix="give one score per point")
        vmin, vmax = value_range(values, vmin, vmax)
        colours = scalar_colours(values, vmin, vmax, cmap)
        norm = (vmin, vmax)
    elif labels is not None:
        labels = np.asarray(labels).reshape(-1)
        if labels.shape[0] != n:
            raise ShapeError(where="save_cloud_png", expected=f"{n} labels (one per point)",
                             found=f"{labels.shape[0]}", fix="give one trainId per point")
        colours = label_colours(labels)
    image, camera, render = render_cloud(points_world, colours, camera=camera, poses=poses,
                                         K=K, frame_hw=frame_hw, picture_hw=picture_hw,
                                         radius=radius)
    if correct is not None:
        correct = np.asarray(correct).reshape(-1)
        if labels is None or correct.shape[0] != n:
            raise ShapeError(where="save_cloud_png", expected=f"labels and {n} right/wrong "
                             "flags (one per point)", found=f"{correct.shape[0]} flags",
                             fix="give one flag per labelled point")
        right, _, _ = render_cloud(points_world, correctness_colours(correct), camera=camera,
                                   poses=poses, K=K, frame_hw=frame_hw,
                                   picture_hw=picture_hw, radius=radius)
        gap = np.full((12, image.shape[1], 3), 255, np.uint8)
        image = np.concatenate([image, gap, right], axis=0)  # labels above, right / wrong below
    cameras = camera_legend_handles(first_frame) if poses is not None and K is not None \
        and frame_hw is not None else []
    fig, ax, side = picture_figure(image.shape[:2], side="bar" if norm is not None else
                                   "legend" if labels is not None or cameras else None)
    ax.imshow(image, interpolation="nearest")
    ax.set_title(title, fontsize=11)
    if norm is not None:
        add_colour_bar(fig, side, cmap, norm[0], norm[1], value_label, tau)
        if cameras:
            ax.legend(handles=cameras, loc="lower left", fontsize=8)
    elif labels is not None:
        shown = labels[render.index[render.covered]] if render.covered.any() else labels[:0]
        add_class_legend(side, shown, class_names)
        extra = cameras + (correctness_legend_handles() if correct is not None else [])
        if extra:
            ax.legend(handles=extra, loc="lower right", fontsize=8, framealpha=0.9)
    elif cameras:
        side.legend(handles=cameras, loc="upper left", fontsize=8, frameon=False)
    save_figure(fig, path)
    return camera


def value_range(values: np.ndarray, vmin: float | None = None,
                vmax: float | None = None) -> tuple[float, float]:
    """[vmin, vmax] for a colour bar: the given bounds, else the 2nd / 98th percentile of the
    finite ``values`` (N,) float (0..1 when there are none)."""
    finite = np.asarray(values, dtype=np.float64)
    finite = finite[np.isfinite(finite)]
    lo = float(np.percentile(finite, 2)) if vmin is None and finite.size else vmin
    hi = float(np.percentile(finite, 98)) if vmax is None and finite.size else vmax
    lo = 0.0 if lo is None else float(lo)
    hi = 1.0 if hi is None else float(hi)
    if hi <= lo:
        hi = lo + 1e-6
    return lo, hi


def picture_figure(image_hw: Sequence[int], side: str | None = None, width_in: float = 10.0):
    """A figure for one picture of (h, w) = ``image_hw`` pixels and, right of it, a thin axis
    for a colour bar (``side="bar"``), a wider one for a legend (``"legend"``) or none.
    Returns (fig, picture axis, side axis or None)."""
    plt = pyplot()
    h, w = (int(x) for x in image_hw)
    side_in = {"bar": 1.3, "legend": 1.9, None: 0.0}[side]
    title_in = 0.45
    fig = plt.figure(figsize=(width_in + side_in, width_in * h / w + title_in), dpi=110)
    W, H = fig.get_size_inches()
    ax = fig.add_axes([0.0, 0.0, width_in / W, (H - title_in) / H])
    ax.set_axis_off()
    side_ax = None
    if side == "bar":
        side_ax = fig.add_axes([(width_in + 0.15) / W, 0.06, 0.22 / W, (H - title_in) / H - 0.1])
    elif side == "legend":
        side_ax = fig.add_axes([(width_in + 0.05) / W, 0.0, (side_in - 0.05) / W,
                                (H - title_in) / H])
        side_ax.set_axis_off()
    return fig, ax, side_ax


def camera_legend_handles(first_frame: int | None = 0) -> list:
    """Legend lines for the frusta :func:`draw_cameras` draws (the first camera in red)."""
    from matplotlib.lines import Line2D

    first = "first camera" + ("" if first_frame is None else f" (frame {first_frame})")
    return [Line2D([], [], color=np.array(FIRST_CAMERA_RGB) / 255, linewidth=2, label=first),
            Line2D([], [], color=np.array(CAMERA_RGB) / 255, linewidth=1,
                   label="other cameras")]


def correctness_colours(correct: np.ndarray) -> np.ndarray:
    """correct: (N,) int, 1 right, 0 wrong, anything else no reference -> (N, 3) uint8 RGB
    (green, red, grey)."""
    correct = np.asarray(correct).reshape(-1)
    out = np.tile(np.array(IGNORE_RGB, np.uint8), (len(correct), 1))
    out[correct == 1] = RIGHT_RGB
    out[correct == 0] = WRONG_RGB
    return out


def correctness_legend_handles() -> list:
    from matplotlib.patches import Patch

    return [Patch(color=np.array(RIGHT_RGB) / 255, label="right"),
            Patch(color=np.array(WRONG_RGB) / 255, label="wrong"),
            Patch(color=np.array(IGNORE_RGB) / 255, label="no reference")]


def add_class_legend(ax, labels: np.ndarray, names: Sequence[str] = CLASSES,
                     title: str = "class", extra: Sequence = ()) -> None:
    """A legend in ``ax`` naming the classes present in ``labels`` (..., int trainIds), then
    the ``extra`` handles (cameras, right / wrong)."""
    handles = class_legend_handles(labels, names) + list(extra)
    if not handles:
        return
    # as many columns as it takes to fit the axis' height (about 0.2 inch an entry at 8 pt)
    height_in = ax.get_position().height * ax.figure.get_size_inches()[1]
    per_column = max(int((height_in + 0.3) / 0.2) - 1, 3)
    ncol = -(-len(handles) // per_column)
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.0, 1.0),
              fontsize=8 if ncol > 1 else 9, frameon=False, title=title, title_fontsize=9,
              borderaxespad=0.0, ncol=ncol, columnspacing=0.8, handlelength=1.4,
              labelspacing=0.25)


def add_colour_bar(fig, cax, cmap: str, vmin: float, vmax: float, label: str = "",
                   tau: float | None = None):
    """A colour bar in the axis ``cax`` for ``cmap`` over [vmin, vmax]; a black line marks
    ``tau``."""
    import matplotlib
    from matplotlib.cm import ScalarMappable

    mappable = ScalarMappable(norm=matplotlib.colors.Normalize(vmin=vmin, vmax=vmax),
                              cmap=colour_map(cmap))
    bar = fig.colorbar(mappable, cax=cax)
    bar.ax.tick_params(labelsize=8)
    if tau is not None and vmin <= tau <= vmax:
        bar.ax.axhline(tau, color="black", linewidth=2.5)
        label = f"{label}\n(black line: tau = {tau:g})" if label else f"tau = {tau:g}"
    bar.set_label(label, fontsize=8)
    return bar


def figure_texts(fig) -> list[str]:
    """Every title, axis label, colour-bar label and legend entry of ``fig``, in drawing
    order: what a reader of the picture is told (kept in the PNG, see :func:`save_figure`)."""
    out = []
    if getattr(fig, "_suptitle", None) is not None and fig._suptitle.get_text():
        out.append(fig._suptitle.get_text())
    legends = [ax.get_legend() for ax in fig.axes]
    for ax, legend in zip(fig.axes, legends):
        for text in (ax.get_title(), ax.get_xlabel(), ax.get_ylabel()):
            if text:
                out.append(text)
        if legend is not None:
            if legend.get_title().get_text():
                out.append(legend.get_title().get_text())
            out += [t.get_text() for t in legend.get_texts()]
    for legend in fig.legends:  # figure-level legends (fig.legend)
        out += [t.get_text() for t in legend.get_texts()]
    return out


def save_figure(fig, path: str | Path, bbox_inches: str | None = None) -> Path:
    """Write a matplotlib figure to ``path`` as PNG atomically and close it. The figure's
    texts (:func:`figure_texts`, one a line) go into the PNG's ``Description`` text chunk, so
    a test (or a person with an image viewer) can read what the picture says."""
    plt = pyplot()
    try:
        with atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, format="png", bbox_inches=bbox_inches,
                        metadata={"Description": "\n".join(figure_texts(fig)),
                                  "Software": "vlrc-eval"})
    finally:
        plt.close(fig)
    return Path(path)


def png_description(path: str | Path) -> str:
    """The ``Description`` text chunk of a PNG written by :func:`save_figure` ("" if none)."""
    import zlib

    data = Path(path).read_bytes()
    pos = 8
    while pos + 8 <= len(data):
        n = int.from_bytes(data[pos:pos + 4], "big")
        kind = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + n]
        if kind == b"tEXt" and body.startswith(b"Description\0"):
            return body[len(b"Description\0"):].decode("latin-1")
        if kind == b"zTXt" and body.startswith(b"Description\0"):
            return zlib.decompress(body[len(b"Description\0") + 1:]).decode("latin-1")
        if kind == b"iTXt" and body.startswith(b"Description\0"):
            rest = body[len(b"Description\0"):]
            compressed = rest[0] == 1
            rest = rest[2:]
            rest = rest[rest.index(b"\0") + 1:]  # language tag
            rest = rest[rest.index(b"\0") + 1:]  # translated keyword
            return (zlib.decompress(rest) if compressed else rest).decode("utf-8")
        pos += 12 + n
    return ""
