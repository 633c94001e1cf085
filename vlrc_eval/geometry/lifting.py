"""Window reprojection and multi-view fusion of dense per-pixel scores (docs/design.md section 5).

For a target frame t and the pixels p = (u, v) of its image (LiDAR pixels in ``kitti-seg``):

1. ``window_range``: ``lo = clamp(t - W // 2, 0, N - W)``, frames ``lo .. lo + W - 1``.
2. back-project p with the predicted depth and K of frame t (depth read at p, docs/design.md
section 1
   resampling when the depth grid is not the image grid), move it to the world with
   ``T_world_cam[t]``, project it into every window frame s with ``T_world_cam[s]^-1`` and K_s.
3. visibility ``m_s``: z_s > 0 and inside the image (``bounds``); ``depth`` also needs
   ``|D_s(q) - z_s| <= r * D_s(q)``. The target view always counts, at p itself; a pixel
   whose depth is invalid uses the target view alone.
4. sample every visible view's map bilinearly (border clamp) and fuse: ``mean-logits`` (mean of
   the sampled logits, the default), ``mean-probs`` (mean of per-view softmax), ``confidence``
   (logits weighted by each view's max softmax probability), ``vote`` (per-view argmax counts).

Numpy only, no files. The one hot product (sampled taps times a stacked feature table) is
``weighted_rows_sum``; callers may pass a faster kernel with the same contract as ``rows_sum``
(``vlrc_eval.kernels.threaded.threaded_rows_sum``: a sparse product over threads).

Convention: OpenCV camera axes; ``T_world_cam`` camera-to-world; K in pixels of the depth
grid; image pixel centres at integer coordinates.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from .._checks import check_shape
from ..errors import ConfigError, ShapeError
from .pinhole import GridMap, bilinear_taps, sample_valid_depth, unproject
from .transforms import invert_se3

FUSIONS = ("mean-logits", "mean-probs", "confidence", "vote")
VISIBILITIES = ("bounds", "depth")


def window_range(t: int, n: int, size: int) -> tuple[int, int]:
    """Window of target ``t`` in a sequence of ``n`` frames: (lo, hi), frames lo .. hi - 1.

    ``lo = clamp(t - size // 2, 0, n - size)`` (shifted, not shrunk, at the ends). When the
    sequence is shorter than the window, the window is the whole sequence.
    """
    if size < 1:
        raise ConfigError(where="--window", expected="a window of at least 1 frame",
                          found=str(size), fix="pass --window 10 (the protocol's)")
    if not 0 <= t < n:
        raise ConfigError(where="window", expected=f"a target frame in 0..{n - 1}",
                          found=str(t), fix="pick frames of the sequence")
    if n <= size:
        return 0, n
    lo = min(max(t - size // 2, 0), n - size)
    return lo, lo + size


@dataclass(frozen=True)
class ViewGeometry:
    """The predicted geometry of one frame.

    T_world_cam: (4, 4) float64, SE(3), camera-to-world, OpenCV axes.
    K: (3, 3) float64, pixels of the depth grid.
    depth: (Hd, Wd) float32, metres (the dump's unit), z-depth; 0, negative, NaN, inf = invalid.
        May be None for a view that is only projected into (``bounds`` visibility).
    image_hw: (H, W) of the RGB image the LiDAR pixels and the bounds test refer to.
    to_depth: image pixels -> depth-grid pixels (identity when the grid is the image).
    """

    T_world_cam: np.ndarray
    K: np.ndarray
    depth: np.ndarray | None
    image_hw: tuple[int, int]
    to_depth: GridMap = field(default_factory=lambda: GridMap(0.0, 0.0, 1.0, 1.0))


@dataclass(frozen=True)
class FeatureMap:
    """Dense per-pixel scores of one frame at the model's output grid.

    table: (R, C) float32 rows of scores (class logits, or D-dim embeddings).
    grid_hw: (h, w) of the output grid; cell ``row * w + col`` reads ``table[rows[cell]]``.
    rows: (h * w,) intp cell -> table row (region pooling), or None (row = cell, R = h * w).
    to_grid: image pixels -> grid pixels (docs/design.md section 1 for a whole-image output).
    """

    table: np.ndarray
    grid_hw: tuple[int, int]
    to_grid: GridMap
    rows: np.ndarray | None = None

    @classmethod
    def from_dense(cls, scores_hwc: np.ndarray, image_hw: Sequence[int]) -> "FeatureMap":
        """scores_hwc: (h, w, C) float, a map made for an (H, W) = ``image_hw`` image."""
        scores_hwc = np.asarray(scores_hwc)
        if scores_hwc.ndim != 3:
            raise ShapeError(expected="scores of shape (h, w, C)",
                             found=f"shape {scores_hwc.shape}", fix="pass one map per frame")
        h, w, c = scores_hwc.shape
        table = np.ascontiguousarray(scores_hwc.reshape(h * w, c), dtype=np.float32)
        return cls(table=table, grid_hw=(h, w), to_grid=GridMap.between(image_hw, (h, w)))

    @classmethod
    def from_labels(cls, labels: np.ndarray, num_classes: int,
                    image_hw: Sequence[int]) -> "FeatureMap":
        """One-hot logits of a label image (the label oracle).

        labels: (h, w) int class ids 0..C-1 per pixel; any other value (255) abstains (a row of
        zeros). C = ``num_classes``. The table holds C + 1 rows (the identity and a zero row);
        each cell reads the row of its label, so memory does not grow with the image.
        """
        labels = np.asarray(labels)
        if labels.ndim != 2:
            raise ShapeError(expected="a label image of shape (h, w)",
                             found=f"shape {labels.shape}", fix="pass one label map per frame")
        h, w = labels.shape
        table = np.concatenate([np.eye(num_classes, dtype=np.float32),
                                np.zeros((1, num_classes), np.float32)])
        flat = labels.reshape(-1).astype(np.intp)
        rows = np.where((flat >= 0) & (flat < num_classes), flat, num_classes).astype(np.intp)
        return cls(table=table, grid_hw=(h, w), to_grid=GridMap.between(image_hw, (h, w)),
                   rows=rows)

    @property
    def channels(self) -> int:
        return int(self.table.shape[1])

    def sample(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear samples at image pixels: (N,) x, y -> (N, C) float32."""
        rows, weights = self.taps(np.asarray(x, np.float64), np.asarray(y, np.float64))
        return weighted_rows_sum(self.table, rows, weights)

    def taps(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Table rows (N, 4) intp and weights (N, 4) float32 of the bilinear taps at image
        pixels x, y (N,)."""
        xm, ym = self.to_grid.to_map(x, y)
        cells, weights = bilinear_taps(xm, ym, self.grid_hw[0], self.grid_hw[1])
        return (cells if self.rows is None else self.rows[cells]), weights


def padded_width(channels: int) -> int:
    """Columns of a window table row for ``channels`` features: the next multiple of 4 (zero
    columns past ``channels``). The sparse product vectorises better on such rows, and the
    compiled lifting (``kernels/lift_kernel.py``) sums 20, 8 or 4 channels at a time."""
    return -(-int(channels) // 4) * 4


class WindowFeatures:
    """The feature tables of the frames of one window stacked into one (sum R, C) table.

    Built by :meth:`FeatureStack.window` (slots reused from one window to the next, so a frame's
    map is copied once per sequence) or from a plain list by :meth:`of`.
    """

    def __init__(self, table: np.ndarray, offsets: Sequence[int], maps: Sequence[FeatureMap]):
        self.table = table  # (R, C') float32, C' >= C (zero padding columns are sliced off)
        self.offsets = [int(o) for o in offsets]
        self.maps = list(maps)
        self.channels = maps[0].channels if maps else table.shape[1]

    @classmethod
    def of(cls, maps: Sequence[FeatureMap]) -> "WindowFeatures":
        channels = {m.channels for m in maps}
        if len(channels) != 1:
            raise ShapeError(expected="one channel count in every view",
                             found=f"{sorted(channels)}", fix="use one model for the window")
        offsets = np.cumsum([0] + [m.table.shape[0] for m in maps])[:-1]
        C = channels.pop()
        table = np.zeros((sum(m.table.shape[0] for m in maps), padded_width(C)), np.float32)
        for o, m in zip(offsets, maps):
            table[o:o + m.table.shape[0], :C] = m.table
        return cls(table, offsets, maps)


class FeatureStack:
    """Slots of feature tables keyed by frame index (slot = frame % slots).

    Any ``slots`` consecutive frames sit in distinct slots, so the windows of a sequence reuse
    the table without copying a frame twice. Memory: slots x largest table.
    """

    def __init__(self, slots: int):
        self.slots = int(slots)
        self._rows_per_slot = 0
        self._channels: int | None = None
        self._buffer: np.ndarray | None = None
        self._held: dict[int, tuple[int, FeatureMap]] = {}  # slot -> (frame, map)

    def __contains__(self, frame: int) -> bool:
        held = self._held.get(int(frame) % self.slots)
        return held is not None and held[0] == int(frame)

    def put(self, frame: int, fmap: FeatureMap) -> None:
        frame = int(frame)
        rows, channels = fmap.table.shape
        if self._channels is not None and channels != self._channels:
            raise ShapeError(expected=f"{self._channels} channels like the other frames",
                             found=f"{channels}", fix="use one model for the sequence")
        self._channels = channels
        if rows > self._rows_per_slot:
            old, old_rows = self._buffer, self._rows_per_slot
            self._rows_per_slot = rows
            self._buffer = np.zeros((self.slots * rows, padded_width(channels)),
                                    dtype=np.float32)
            if old is not None:
                for slot in self._held:
                    self._buffer[slot * rows:slot * rows + old_rows] = \
                        old[slot * old_rows:(slot + 1) * old_rows]
        slot = frame % self.slots
        start = slot * self._rows_per_slot
        self._buffer[start:start + rows, :channels] = fmap.table
        self._held[slot] = (frame, fmap)

    def window(self, frames: Sequence[int]) -> WindowFeatures:
        maps, offsets = [], []
        for f in frames:
            slot = int(f) % self.slots
            held = self._held.get(slot)
            if held is None or held[0] != int(f):
                raise KeyError(f"frame {f} is not in the stack")
            maps.append(held[1])
            offsets.append(slot * self._rows_per_slot)
        return WindowFeatures(self._buffer, offsets, maps)


@dataclass
class LiftResult:
    """Fused scores of N target pixels.

    scores: (N, C) float32 fused scores (mean logits for ``mean-logits`` and ``confidence``,
        mean probabilities for ``mean-probs``, vote counts for ``vote``); None when the
        caller asked the compiled lifting for the labels only (``keep_scores=False``).
    n_views: (N,) int32 views that counted (the target included, so >= 1, unless it was
        excluded: then 0 for a point no other view sees, whose scores are all 0).
    depth_valid: (N,) bool, the target depth at p was valid.
    points_world: (N, 3) float64, the lifted points (NaN where the depth was invalid).
    visible: (V, N) bool per window view (the target's row is all True).
    argmax: (N,) int64 the labels when the producer computed them with the scores (a compiled
        kernel does), else None and :attr:`labels` takes the argmax of ``scores``.
    """

    scores: np.ndarray
    n_views: np.ndarray
    depth_valid: np.ndarray
    points_world: np.ndarray
    visible: np.ndarray
    argmax: np.ndarray | None = None

    @property
    def labels(self) -> np.ndarray:
        """(N,) int64 argmax over the fused scores (first class on ties)."""
        if self.argmax is None:
            self.argmax = np.argmax(self.scores, axis=1)
        return self.argmax


def backproject(uv: np.ndarray, view: ViewGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Lift image pixels of ``view`` to the world with its predicted depth.

    uv: (N, 2) float, image pixels (u = column, v = row).
    Returns points_world (N, 3) float64 (NaN where invalid) and valid (N,) bool (the depth at
    the pixel is valid and the pixel lies on the depth grid).
    """
    uv = np.asarray(uv, dtype=np.float64)
    check_shape(uv, ("N", 2), "uv")
    points_world, valid, _ = _backproject(uv, view)
    return points_world, valid


def visibility(u: np.ndarray, v: np.ndarray, xd: np.ndarray, yd: np.ndarray, z: np.ndarray,
               view: ViewGeometry, mode: str = "bounds", depth_ratio: float = 0.25) -> np.ndarray:
    """m_s of docs/design.md section 5 step 4 for one view.

    u, v: (N,) float64 image pixels; xd, yd: (N,) depth-grid pixels; z: (N,) metres.
    Returns (N,) bool: z > 0 and 0 <= u <= W - 1, 0 <= v <= H - 1; in ``depth`` mode also
    ``|D_s(q) - z| <= depth_ratio * D_s(q)`` with D_s read bilinearly (invalid -> not visible).
    """
    H, W = view.image_hw
    with np.errstate(invalid="ignore"):
        m = (z > 0) & (u >= 0) & (u <= W - 1) & (v >= 0) & (v <= H - 1)
    if mode == "depth":
        if view.depth is None:
            raise ShapeError(expected="depth maps of every window view for --visibility depth",
                             found="a view without depth", fix="load the window's depth")
        idx = np.flatnonzero(m)
        d, ok = sample_valid_depth(view.depth, xd[idx], yd[idx])
        m[idx] = ok & (np.abs(d - z[idx]) <= depth_ratio * d)
    elif mode != "bounds":
        raise ConfigError(where="--visibility", expected=f"one of {', '.join(VISIBILITIES)}",
                          found=repr(mode), fix="pick a listed value")
    return m


def lift_window(uv: np.ndarray, target: int, views: Sequence[ViewGeometry],
                features: Sequence[FeatureMap] | WindowFeatures, visibility_mode: str = "bounds",
                depth_ratio: float = 0.25, fusion: str = "mean-logits",
                rows_sum: RowsSum | None = None, *, points_cam: np.ndarray | None = None,
                exclude_target: bool = False) -> LiftResult:
    """Fuse the window's per-pixel scores at the target frame's pixels (docs/design.md section 5).

    uv: (N, 2) float, image pixels of the target frame (u = column, v = row); row-major
        order (sorted by v, then u) is fastest (the gathers then stay in cache).
    target: index of the target frame in ``views``.
    views: (V,) the window's predicted geometry, in window order.
    features: (V,) the window's score maps (same order), or a :class:`WindowFeatures`.
    rows_sum: the gather-and-weight kernel (default :func:`weighted_rows_sum`).
    points_cam: (N, 3) float64, metres, target-camera frame (OpenCV axes): the 3D points
        themselves (e.g. LiDAR points moved into the camera) instead of back-projecting ``uv``
        with the target's depth; ``uv`` still says where the target view is sampled. A point
        with a non-finite coordinate or z <= 0 is seen by the target alone.
    exclude_target: leave the target view out of the fusion (what the other views alone say);
        a point no other view sees then has ``n_views`` 0 and all-zero scores.
    Returns a :class:`LiftResult`; ``labels`` is the protocol's per-point prediction.

    All views are processed at once as (V, N) arrays (one row per view); the only per-view
    loops are the depth test (``depth`` visibility) and region-pooled maps.
    """
    wf = features if isinstance(features, WindowFeatures) else WindowFeatures.of(features)
    uv = check_lift_args(uv, views, wf, fusion, visibility_mode)
    n, V = uv.shape[0], len(views)
    points, valid, points_cam = target_points(uv, views[target], points_cam)
    # row 0 is the target, rows 1.. the other views in window order; (V, N) arrays
    order = [target] + [i for i in range(V) if i != target]
    X = np.zeros((V, n), dtype=np.float32)
    Y = np.zeros((V, n), dtype=np.float32)
    visible = np.zeros((V, n), dtype=bool)
    X[0], Y[0], visible[0] = uv[:, 0], uv[:, 1], not exclude_target
    if V > 1 and valid.any():
        u, v, m = _project_into(points_cam, valid, views[target], [views[i] for i in order[1:]],
                                visibility_mode, depth_ratio)
        np.copyto(X[1:], u, where=m)
        np.copyto(Y[1:], v, where=m)
        visible[1:] = m
    n_views = visible.sum(axis=0).astype(np.int32)
    mean = fusion == "mean-logits"
    # mean-logits folds 1 / n_views into the tap weights: one weighted sum gives the mean
    if mean:
        inverse = np.divide(1.0, n_views, out=np.zeros(n, np.float64), where=n_views > 0)
        scale = visible * inverse.astype(np.float32)
    else:
        scale = visible
    rows, weights = _window_taps(X, Y, scale, wf, order)  # (V, 4, N)
    kernel = rows_sum or weighted_rows_sum
    if mean:
        taps = rows.shape[0] * rows.shape[1]  # V * 4 (explicit: N may be 0)
        scores = kernel(wf.table, np.ascontiguousarray(rows.transpose(2, 0, 1)).reshape(n, taps),
                        np.ascontiguousarray(weights.transpose(2, 0, 1)).reshape(n, taps))
        if scores.shape[1] != wf.channels:
            scores = np.ascontiguousarray(scores[:, :wf.channels])
    else:
        scores = _fuse_per_view(wf.table, [rows[i].T for i in range(V)],
                                [weights[i].T for i in range(V)], visible, fusion, kernel,
                                wf.channels)
    visible_windows = np.empty((V, n), dtype=bool)
    visible_windows[order] = visible
    return LiftResult(scores=scores, n_views=n_views, depth_valid=valid, points_world=points,
                      visible=visible_windows)


def check_lift_args(uv, views: Sequence[ViewGeometry], wf: WindowFeatures, fusion: str,
                    visibility_mode: str) -> np.ndarray:
    """Refuse what :func:`lift_window` cannot do; returns uv as (N, 2) float64 with its
    columns contiguous."""
    check_lift_options(views, wf, fusion, visibility_mode)
    uv = np.asarray(uv, dtype=np.float64)
    check_shape(uv, ("N", 2), "uv")
    return np.ascontiguousarray(uv.T).T  # column-major: u and v are contiguous


def check_lift_options(views: Sequence[ViewGeometry], wf: WindowFeatures, fusion: str,
                       visibility_mode: str) -> None:
    """The checks of :func:`check_lift_args` that do not read the pixels."""
    if fusion not in FUSIONS:
        raise ConfigError(where="--fusion", expected=f"one of {', '.join(FUSIONS)}",
                          found=repr(fusion), fix="pick a listed value")
    if visibility_mode not in VISIBILITIES:
        raise ConfigError(where="--visibility", expected=f"one of {', '.join(VISIBILITIES)}",
                          found=repr(visibility_mode), fix="pick a listed value")
    if len(wf.maps) != len(views):
        raise ShapeError(expected=f"{len(views)} feature maps (one per view)",
                         found=f"{len(wf.maps)}", fix="pass one map per window frame")


def target_points(uv: np.ndarray, view: ViewGeometry, points_cam: np.ndarray | None = None):
    """Step 2's 3D points of N target pixels: (points_world (N, 3) float64 world frame, metres,
    NaN where invalid; valid (N,) bool; points_cam (N, 3) float64 target-camera frame, NaN
    where invalid). uv: (N, 2) float64 image pixels. With ``points_cam`` given (metres,
    target camera), those points are used instead of back-projecting ``uv`` with the depth;
    see :func:`lift_window`."""
    if points_cam is None:
        return _backproject(uv, view)
    points_cam, valid, points = _given_points(points_cam, uv.shape[0], view)
    return points, valid, points_cam


def _backproject(uv: np.ndarray, view: ViewGeometry):
    """(points_world, valid, points_cam) of target pixels; see :func:`backproject`."""
    if view.depth is None:
        raise ShapeError(expected="the target view's depth map", found="None",
                         fix="load the depth of the target frame")
    hd, wd = view.depth.shape
    xd, yd = view.to_depth.to_map(uv[:, 0], uv[:, 1])
    inside = (xd >= -0.5) & (xd <= wd - 0.5) & (yd >= -0.5) & (yd <= hd - 0.5)
    if view.to_depth.is_identity and inside.all() and np.array_equal(xd, np.round(xd)) \
            and np.array_equal(yd, np.round(yd)):
        d = view.depth[yd.astype(np.intp), xd.astype(np.intp)].astype(np.float64)
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(d) & (d > 0)
        d = np.where(valid, d, np.nan)
    else:
        d, valid = sample_valid_depth(view.depth, xd, yd)
        valid &= inside
        d = np.where(valid, d, np.nan)
    pts = unproject(np.stack([xd, yd], axis=1), d, view.K)
    return _rigid(view.T_world_cam, pts), valid, pts


def _given_points(points_cam: np.ndarray, n: int, view: ViewGeometry):
    """(points_cam, valid, points_world) of target-camera points given by the caller."""
    pts = np.asarray(points_cam, dtype=np.float64)
    check_shape(pts, (n, 3), "points_cam")
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(pts).all(axis=1) & (pts[:, 2] > 0)
    pts = np.where(valid[:, None], pts, np.nan)
    return pts, valid, _rigid(view.T_world_cam, pts)


def _rigid(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(N, 3) points moved by a (4, 4) transform (broadcast products, no BLAS call)."""
    T = np.asarray(T, dtype=np.float64)
    cols = np.ascontiguousarray(pts.T)
    out = T[:3, 0:1] * cols[0]
    out += T[:3, 1:2] * cols[1]
    out += T[:3, 2:3] * cols[2]
    out += T[:3, 3:4]
    return out.T


@dataclass(frozen=True)
class ProjectionRows:
    """Target camera -> image pixels of S other views, in the float32 numbers step 3 computes
    with (relative error ~1e-7: ~1e-4 px at 1000 px from the principal point).

    M: (S, 3, 4) float32, ``K_s [R | t]`` of ``T_world_cam[s]^-1 T_world_cam[t]`` (depth-grid
        pixels of view s from target-camera metres).
    grid: (S, 4) float32, x0, y0, sx, sy of each view's ``to_depth`` map.
    identity: every view's depth grid is its image grid (then grid is not applied).
    bounds: (S, 2) float32, W - 1 and H - 1 of each view's image.
    """

    M: np.ndarray
    grid: np.ndarray
    identity: bool
    bounds: np.ndarray

    @classmethod
    def of(cls, target: ViewGeometry, others: Sequence[ViewGeometry]) -> "ProjectionRows":
        T_t = np.asarray(target.T_world_cam, dtype=np.float64)
        S = len(others)
        Ks = np.array([o.K for o in others], dtype=np.float64).reshape(S, 3, 3)
        Ts = np.array([o.T_world_cam for o in others], dtype=np.float64).reshape(S, 4, 4)
        # K_s @ (T_s^-1 @ T_t)[:3], stacked (the same products as one view at a time)
        P = np.matmul(Ks, np.matmul(invert_se3(Ts), T_t)[:, :3])
        grid = np.array([[o.to_depth.x0, o.to_depth.y0, o.to_depth.sx, o.to_depth.sy]
                         for o in others], dtype=np.float32).reshape(len(others), 4)
        identity = bool(np.all(grid[:, 2:] == 1) and not grid[:, :2].any())
        bounds = np.array([[o.image_hw[1] - 1, o.image_hw[0] - 1] for o in others],
                          dtype=np.float32).reshape(len(others), 2)
        return cls(P.astype(np.float32), grid, identity, bounds)


def camera_rows(points_cam: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(3, N) float32 coordinate rows of (N, 3) target-camera points, 0 where not ``valid``
    (what step 3 projects)."""
    pts = np.ascontiguousarray(points_cam.T, dtype=np.float32)
    if not valid.all():
        pts[:, ~valid] = 0.0
    return pts


def _project_into(points_cam: np.ndarray, valid: np.ndarray, target: ViewGeometry,
                  others: Sequence[ViewGeometry], mode: str, depth_ratio: float):
    """Image pixels u, v (S, N) float32 of target-camera points in S other views and their
    visibility m (S, N) bool (step 4)."""
    rows = ProjectionRows.of(target, others)
    pts = camera_rows(points_cam, valid)
    M = rows.M.transpose(1, 0, 2)  # (3, S, 4): x rows of every view, y.., z..
    # broadcast products, not BLAS: a (27, 3) x (3, N) product is slower through a threaded
    # BLAS on a loaded machine than three fused multiply-adds
    hom = M[:, :, 0:1] * pts[0]
    hom += M[:, :, 1:2] * pts[1]
    hom += M[:, :, 2:3] * pts[2]
    hom += M[:, :, 3:4]
    z = hom[2]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        inv_z = np.float32(1.0) / z
        xd = hom[0] * inv_z
        yd = hom[1] * inv_z
    gx0, gy0, gsx, gsy = (rows.grid[:, k:k + 1] for k in range(4))
    if rows.identity:
        u, v = xd, yd
    else:
        u = (xd + 0.5) / gsx - 0.5 + gx0
        v = (yd + 0.5) / gsy - 0.5 + gy0
    Ws, Hs = rows.bounds[:, 0:1], rows.bounds[:, 1:2]
    with np.errstate(invalid="ignore"):
        m = z > 0
        m &= u >= 0
        m &= u <= Ws
        m &= v >= 0
        m &= v <= Hs
    m &= valid
    if mode == "depth":
        for j, o in enumerate(others):
            m[j] &= visibility(u[j], v[j], xd[j], yd[j], z[j], o, "depth", depth_ratio)
    return u, v, m


@dataclass(frozen=True)
class TapParams:
    """Image pixels -> bilinear taps of the V maps of a window, in the float32 / int32 numbers
    step 5 computes with; row j is window view ``order[j]``.

    scale: (V, 4) float32, sx, sy, bx, by: map pixel = image pixel * s + b (before the clamp).
    grid: (V, 3) int32, w, h of each map and the offset of its rows in the window's table.
    """

    scale: np.ndarray
    grid: np.ndarray

    @classmethod
    def of(cls, wf: WindowFeatures, order: Sequence[int]) -> "TapParams":
        maps = [wf.maps[i] for i in order]
        col = lambda vals, dt=np.float32: np.array(vals, dtype=dt)[:, None]  # noqa: E731
        fsx = col([m.to_grid.sx for m in maps])
        fsy = col([m.to_grid.sy for m in maps])
        bx = (0.5 - col([m.to_grid.x0 for m in maps])) * fsx - 0.5
        by = (0.5 - col([m.to_grid.y0 for m in maps])) * fsy - 0.5
        grid = np.concatenate([col([m.grid_hw[1] for m in maps], np.int32),
                               col([m.grid_hw[0] for m in maps], np.int32),
                               col([wf.offsets[i] for i in order], np.int32)], axis=1)
        return cls(np.concatenate([fsx, fsy, bx, by], axis=1), grid)


def _window_taps(X: np.ndarray, Y: np.ndarray, scale: np.ndarray, wf: WindowFeatures,
                 order: Sequence[int]):
    """Bilinear taps of every (view row, point): rows (V, 4, N) int32 into ``wf.table`` and
    weights (V, 4, N) float32, multiplied by ``scale`` (V, N) (0 where the view is not
    visible). Row j reads the map of window view ``order[j]``; coordinates are clamped to the
    map border (docs/design.md section 1)."""
    maps = [wf.maps[i] for i in order]
    params = TapParams.of(wf, order)
    fsx, fsy, bx, by = (params.scale[:, k:k + 1] for k in range(4))
    fw, fh, offsets = (params.grid[:, k:k + 1] for k in range(3))
    xm = X * fsx
    xm += bx
    np.clip(xm, np.float32(0), (fw - 1).astype(np.float32), out=xm)
    ym = Y * fsy
    ym += by
    np.clip(ym, np.float32(0), (fh - 1).astype(np.float32), out=ym)
    x0 = xm.astype(np.int32)  # xm >= 0: truncation is floor
    y0 = ym.astype(np.int32)
    ax = xm - x0.astype(np.float32)  # float32 - int32 would promote to float64
    ay = ym - y0.astype(np.float32)
    dx = (x0 < fw - 1).astype(np.int32)
    dy = (y0 < fh - 1) * fw
    V, n = X.shape
    rows = np.empty((V, 4, n), dtype=np.int32)
    r0 = rows[:, 0]
    np.multiply(y0, fw, out=r0)
    r0 += x0
    r0 += offsets
    np.add(r0, dx, out=rows[:, 1])
    np.add(r0, dy, out=rows[:, 2])
    np.add(rows[:, 2], dx, out=rows[:, 3])
    for j, m in enumerate(maps):
        if m.rows is not None:
            off = wf.offsets[order[j]]
            rows[j] = m.rows[rows[j] - off] + off
    gx = 1.0 - ax
    gx *= scale
    ax *= scale
    gy = 1.0 - ay
    weights = np.empty((V, 4, n), dtype=np.float32)
    np.multiply(gx, gy, out=weights[:, 0])
    np.multiply(ax, gy, out=weights[:, 1])
    np.multiply(gx, ay, out=weights[:, 2])
    np.multiply(ax, ay, out=weights[:, 3])
    return rows, weights


def _softmax(x: np.ndarray) -> np.ndarray:
    e = np.exp(x - x.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)


def _fuse_per_view(table, rows_list, weights_list, visible, fusion: str,
                   rows_sum: RowsSum, channels: int) -> np.ndarray:
    n = visible.shape[1]
    acc = np.zeros((n, channels), dtype=np.float64)
    norm = np.zeros(n, dtype=np.float64)
    for rows, weights, m in zip(rows_list, weights_list, visible):
        idx = np.flatnonzero(m)
        if idx.size == 0:
            continue
        logits = rows_sum(table, rows[idx], weights[idx])[:, :channels].astype(np.float64)
        if fusion == "mean-probs":
            acc[idx] += _softmax(logits)
            norm[idx] += 1.0
        elif fusion == "confidence":
            conf = _softmax(logits).max(axis=1)
            acc[idx] += conf[:, None] * logits
            norm[idx] += conf
        else:  # vote
            acc[idx, np.argmax(logits, axis=1)] += 1.0
            norm[idx] = 1.0
    out = np.divide(acc, norm[:, None], out=np.zeros_like(acc), where=norm[:, None] > 0)
    return out.astype(np.float32)


RowsSum = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def weighted_rows_sum(table: np.ndarray, rows: np.ndarray, weights: np.ndarray,
                      block: int = 1024) -> np.ndarray:
    """``out[n] = sum_k weights[n, k] * table[rows[n, k]]`` (numpy; blocks stay in cache).

    table: (R, C) float32. rows: (N, K) int indices into table. weights: (N, K) float32.
    Returns (N, C) float32. ``vlrc_eval.kernels.threaded.threaded_rows_sum`` computes the
    same with a sparse product over several threads; pass it as ``rows_sum``.
    """
    n, k = rows.shape
    out = np.empty((n, table.shape[1]), dtype=np.float32)
    weights = np.asarray(weights, dtype=np.float32)
    for a in range(0, n, block):
        b = min(a + block, n)
        gathered = np.take(table, rows[a:b], axis=0)  # (B, K, C)
        out[a:b] = np.matmul(weights[a:b, None, :], gathered)[:, 0]
    return out
