"""Label-free geometry consistency (docs/design.md section 6, "VLRC"): feature and photometric
scores.

For a frame pair (t, s) every scored pixel p of the target's depth grid is warped into the
source with the predicted depth, pose and intrinsics (:mod:`vlrc_eval.geometry.warping`) and
compared with what the source sees at p_s (bilinear, border clamp, docs/design.md section 1):

- feature score ``1 - cos(F_s(p_s), F_t(p_t))`` of dense model features (the VLRC signal);
- photometric score, monodepth2's ``alpha (1 - SSIM) / 2 + (1 - alpha) |I_t - I_s(p_s)|``
  (alpha = 0.85, SSIM on 3x3 windows, channels averaged), ``(1 - SSIM) / 2`` clipped to [0, 1];
- optionally a geometric score, the relative disagreement of the warped depth z_s with the
  source's own predicted depth at p_s (used by ``check`` when no images are given).

Both are averaged over the same valid pixels: valid target depth, z_s > 0, p_s inside the
source image, and the optional validity masks of both frames. Lower is better.

SSIM here is numpy: a 3x3 box window with symmetric border padding and population (not
sample) covariance, C1 = (0.01 L)^2, C2 = (0.03 L)^2. It equals scikit-image's
``structural_similarity(a, b, win_size=3, gaussian_weights=False, use_sample_covariance=False,
data_range=L, channel_axis=-1, full=True)`` map (tests/test_consistency_metrics.py checks it);
monodepth2 pads by reflection without repeating the edge, which differs on the outermost pixel
ring only. Numpy only, no files.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Callable, Sequence

import numpy as np

from .._checks import check_shape
from ..errors import ShapeError
from ..geometry.lifting import FeatureMap, RowsSum, ViewGeometry, weighted_rows_sum
from ..geometry.pinhole import sample_valid_depth
from ..geometry.warping import TargetGrid, in_image, relative_pose

ALPHA = 0.85  # monodepth2's SSIM weight
BoxFilter = Callable[[np.ndarray], np.ndarray]  # box3's contract
#: photometric_error's contract, less ``box``: (image_t, mean_t, sq_t, image_s, u_s, v_s,
#: ok_depth, alpha) -> (Hg, Wg) float64
PhotoError = Callable[..., np.ndarray]
#: sampled_cosine_error's contract: (fmap_t, taps_t, fmap_s, idx, u_s, v_s) -> (err, ok)
FeatureError = Callable[..., tuple[np.ndarray, np.ndarray]]
SUM_KEYS = ("n_grid", "n_depth", "n_valid", "vlrc_sum", "vlrc_n", "photo_sum", "photo_n",
            "geo_sum", "geo_n")


def box3(x: np.ndarray) -> np.ndarray:
    """Mean over 3x3 windows with symmetric padding (scipy's ``uniform_filter(size=3)``
    in its default 'reflect' mode) of the first two axes.

    x: (H, W) or (H, W, C) float. Returns the same shape, float64.
    """
    x = np.asarray(x, dtype=np.float64)
    pad = [(1, 1), (1, 1)] + [(0, 0)] * (x.ndim - 2)
    p = np.pad(x, pad, mode="symmetric")
    H, W = x.shape[:2]
    rows = p[0:H] + p[1:H + 1]
    rows += p[2:H + 2]
    out = rows[:, 0:W] + rows[:, 1:W + 1]
    out += rows[:, 2:W + 2]
    out /= 9.0
    return out


def ssim_map(a: np.ndarray, b: np.ndarray, data_range: float = 1.0) -> np.ndarray:
    """Per-pixel SSIM of two images on 3x3 windows.

    a, b: (H, W) or (H, W, C) float, same shape, values in a range of width ``data_range``.
    Returns the same shape, float64 in [-1, 1] (per channel).
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape or a.ndim not in (2, 3) or min(a.shape[:2]) < 3:
        raise ShapeError(expected="two images of one shape (H, W[, C]), H, W >= 3",
                         found=f"shapes {a.shape} and {b.shape}",
                         fix="pass the target image and the warped source on one grid")
    return _ssim_with(a, b, box3(a), box3(a * a), data_range)


def _ssim_with(a: np.ndarray, b: np.ndarray, mu_a: np.ndarray, box_aa: np.ndarray,
               data_range: float = 1.0, box=None) -> np.ndarray:
    """:func:`ssim_map` given a's box means ``mu_a = box3(a)`` and ``box_aa = box3(a * a)``
    (a target's half, shared by the sources of its window). a, b: float64, one shape."""
    box = box or box3
    c1 = (0.01 * data_range) ** 2
    c2 = (0.03 * data_range) ** 2
    # the operations of the formula below in its order, in place (few fresh full-size arrays)
    mu_b = box(b)
    ab = a * b
    cov = box(ab)
    mu_ab = mu_a * mu_b
    cov -= mu_ab  # cov = box3(a b) - mu_a mu_b
    np.multiply(b, b, out=ab)
    var_b = box(ab)
    mu_bb = np.multiply(mu_b, mu_b, out=mu_b)
    var_b -= mu_bb
    mu_aa = np.multiply(mu_a, mu_a, out=ab)
    # num = (2 mu_a mu_b + c1) (2 cov + c2); den = (mu_a^2 + mu_b^2 + c1) (var_a + var_b + c2)
    num = np.multiply(mu_ab, 2, out=mu_ab)
    num += c1
    cov *= 2
    cov += c2
    num *= cov
    var_a = np.subtract(box_aa, mu_aa, out=cov)
    den = np.add(mu_aa, mu_bb, out=mu_bb)
    den += c1
    var_a += var_b
    var_a += c2
    den *= var_a
    num /= den
    return num


def photometric_map(target: np.ndarray, warped: np.ndarray, alpha: float = ALPHA) -> np.ndarray:
    """monodepth2's per-pixel photometric error.

    target, warped: (H, W, C) or (H, W) float, intensities in [0, 1] on one grid.
    Returns (H, W) float64: mean over channels of
    ``alpha * clip((1 - SSIM) / 2, 0, 1) + (1 - alpha) * |target - warped|``.
    """
    target = np.asarray(target, dtype=np.float64)
    warped = np.asarray(warped, dtype=np.float64)
    dssim = np.clip((1.0 - ssim_map(target, warped)) / 2.0, 0.0, 1.0)
    err = alpha * dssim + (1.0 - alpha) * np.abs(target - warped)
    return err.mean(axis=2) if err.ndim == 3 else err


def cosine_error(f_t: np.ndarray, f_s: np.ndarray,
                 norm_t: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``1 - cos`` of feature vectors, row by row.

    f_t, f_s: (N, D) float, features (any scale); float32 stays float32 (dot products of
    float32 features, as the models write them), anything else is computed in float64.
    norm_t: (N,) norms of f_t when already known. Returns err (N,) float64 in [0, 2] and ok
    (N,) bool, False where either vector has zero norm or is not finite (err 0 there).
    """
    dtype = np.float32 if np.asarray(f_t).dtype == np.float32 and \
        np.asarray(f_s).dtype == np.float32 else np.float64
    a = np.asarray(f_t, dtype=dtype)
    b = np.asarray(f_s, dtype=dtype)
    check_shape(a, ("N", "D"), "f_t")
    check_shape(b, (a.shape[0], a.shape[1]), "f_s")
    na = np.sqrt(np.einsum("nd,nd->n", a, a)) if norm_t is None else norm_t
    nb = np.sqrt(np.einsum("nd,nd->n", b, b))
    ok = (na > 0) & (nb > 0) & np.isfinite(na) & np.isfinite(nb)
    dot = np.einsum("nd,nd->n", a, b)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.where(ok, dot / np.where(ok, na * nb, 1.0), 1.0)
    err = np.where(ok, 1.0 - np.clip(cos.astype(np.float64), -1.0, 1.0), 0.0)
    return err, ok


def sample_image(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples (border clamp) of an image at image pixels.

    image: (H, W, C) or (H, W) float. x, y: (...) float64, pixels (NaN gives 0).
    Returns (..., C) or (...) float64. The taps and weights of
    :func:`vlrc_eval.geometry.pinhole.bilinear_taps` (float64), without its (N, 4) copies.
    """
    image = np.asarray(image)
    shape = np.shape(x)
    h, w = image.shape[:2]
    flat = image.reshape(h * w, -1).astype(np.float64, copy=False)
    (r00, r01, r10, r11), (w00, w01, w10, w11) = _taps(np.ravel(x), np.ravel(y), h, w,
                                                       np.float64)
    # channel by channel on contiguous planes (np.take of a plane, products of whole vectors):
    # the same operations per value as the (N, C) rows, with fast inner loops
    out = np.empty((r00.size, flat.shape[1]))
    for c in range(flat.shape[1]):
        plane = np.ascontiguousarray(flat[:, c])
        acc = np.take(plane, r00)
        acc *= w00
        for r, w in ((r01, w01), (r10, w10), (r11, w11)):
            tap = np.take(plane, r)
            tap *= w
            acc += tap
        out[:, c] = acc
    out = out.reshape(shape + (flat.shape[1],))
    return out[..., 0] if image.ndim == 2 else out


def _taps(xm: np.ndarray, ym: np.ndarray, h: int, w: int, dtype):
    """The four bilinear taps of :func:`vlrc_eval.geometry.pinhole.bilinear_taps` as separate
    arrays: flat cells (x0y0, x1y0, x0y1, x1y1), each (N,) intp, and their weights, each (N,)
    ``dtype`` (the same values: fractions in float64, then cast). NaN coordinates give cell 0,
    weight 0."""
    xm = np.asarray(xm, dtype=np.float64)
    ym = np.asarray(ym, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(xm + ym)
    any_bad = bool(bad.any())
    if any_bad:
        xm = np.where(bad, 0.0, xm)
        ym = np.where(bad, 0.0, ym)
    # clip to the border (no NaN left: minimum(maximum()) is np.clip), in place
    xc = np.maximum(xm, 0.0)
    np.minimum(xc, w - 1.0, out=xc)
    yc = np.maximum(ym, 0.0)
    np.minimum(yc, h - 1.0, out=yc)
    x0 = xc.astype(np.intp)  # >= 0: truncation is floor
    y0 = yc.astype(np.intp)
    xc -= x0
    yc -= y0
    fx = xc.astype(dtype, copy=False)
    fy = yc.astype(dtype, copy=False)
    r00 = y0 * w
    r00 += x0
    r01 = r00 + (x0 < w - 1)
    dy = np.less(y0, h - 1).astype(np.intp)
    dy *= w
    r10 = r00 + dy
    r11 = np.add(r01, dy, out=dy)
    gx = np.subtract(1, fx, dtype=dtype)
    gy = np.subtract(1, fy, dtype=dtype)
    weights = [gx * gy, fx * gy]
    gx *= fy
    fy *= fx
    weights += [gx, fy]
    if any_bad:
        for k in weights:
            k[bad] = 0
    return (r00, r01, r10, r11), weights


def feature_taps(fmap: FeatureMap, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray,
                                                                          np.ndarray]:
    """``fmap.taps(x, y)``: table rows (N, 4) intp and weights (N, 4) float32 at image pixels
    x, y (N,) float64, the same values with fewer passes over the arrays."""
    xm, ym = fmap.to_grid.to_map(np.asarray(x, np.float64), np.asarray(y, np.float64))
    cells, weights = _taps(xm, ym, fmap.grid_hw[0], fmap.grid_hw[1], np.float32)
    rows = np.stack(cells, axis=1)
    return (rows if fmap.rows is None else fmap.rows[rows]), np.stack(weights, axis=1)


def mask_at(mask: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Nearest lookup of a validity mask. mask: (H, W) bool, image pixels; x, y: (...) float64
    image pixels (rounded, clamped to the border; NaN gives False). Returns (...) bool."""
    H, W = mask.shape
    finite = np.isfinite(x) & np.isfinite(y)
    col = np.clip(np.rint(np.where(finite, x, 0)), 0, W - 1).astype(np.intp)
    row = np.clip(np.rint(np.where(finite, y, 0)), 0, H - 1).astype(np.intp)
    return finite & mask[row, col]


@dataclass(frozen=True)
class TargetSamples:
    """What a pair reads of its target frame, independent of the geometry under test (so the
    hypotheses of ``check`` and the sources of a window share it).

    grid: the scored pixels. image: (Hg, Wg, C) float64 target image on the grid, or None;
    image_mean, image_sq: (Hg, Wg, C) float64 3x3 box means of the image and of its square
    (the target's half of SSIM), or None. features: the target's feature map, or None (read
    at the grid's pixels chunk by chunk, never as one (Hg * Wg, D) array); taps: its bilinear
    taps at the grid's pixels (:class:`GridTaps`, evaluated only at the pixels a source needs).
    mask: (Hg * Wg,) bool target validity mask at the grid's pixels.
    """

    grid: TargetGrid
    image: np.ndarray | None
    features: FeatureMap | None
    mask: np.ndarray
    taps: "GridTaps | None" = None
    image_mean: np.ndarray | None = None
    image_sq: np.ndarray | None = None


@dataclass(frozen=True)
class GridTaps:
    """The bilinear taps of a feature map at a regular grid's pixels, kept per column and per
    row (the grid's x depends on the column alone, y on the row alone, so every pixel's taps
    are a column's and a row's: the values of :func:`_taps` on the whole grid, computed on
    Wg + Hg points instead of Wg * Hg).

    width: Wg. x0, x_next: (Wg,) intp first map column and 1 where a second column exists;
    fx, gx: (Wg,) float32 fraction and 1 - fraction. y0w, dy: (Hg,) intp first map row times the
    map width and the step to the next row (0 on the last); fy, gy: (Hg,) float32.
    rows: the feature map's cell -> table row lookup, or None.
    """

    width: int
    x0: np.ndarray
    x_next: np.ndarray
    fx: np.ndarray
    gx: np.ndarray
    y0w: np.ndarray
    dy: np.ndarray
    fy: np.ndarray
    gy: np.ndarray
    rows: np.ndarray | None = None

    @classmethod
    def of(cls, fmap: FeatureMap, grid: TargetGrid) -> "GridTaps":
        h, w = fmap.grid_hw
        xm, ym = fmap.to_grid.to_map(np.asarray(grid.x[0], np.float64),
                                     np.asarray(grid.y[:, 0], np.float64))
        xc = np.clip(xm, 0.0, w - 1.0)
        yc = np.clip(ym, 0.0, h - 1.0)
        x0 = xc.astype(np.intp)  # >= 0: truncation is floor
        y0 = yc.astype(np.intp)
        fx = (xc - x0).astype(np.float32)
        fy = (yc - y0).astype(np.float32)
        return cls(width=int(grid.shape[1]), x0=x0, x_next=(x0 < w - 1).astype(np.intp),
                   fx=fx, gx=1 - fx, y0w=y0 * w, dy=(y0 < h - 1) * w, fy=fy, gy=1 - fy,
                   rows=fmap.rows)

    def at(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Table rows (n, 4) intp and weights (n, 4) float32 at flat grid pixels idx (n,)."""
        r, c = np.divmod(idx, self.width)
        n = idx.shape[0]
        cells = np.empty((n, 4), dtype=np.intp)
        weights = np.empty((n, 4), dtype=np.float32)
        np.add(self.y0w[r], self.x0[c], out=cells[:, 0])
        np.add(cells[:, 0], self.x_next[c], out=cells[:, 1])
        dy = self.dy[r]
        np.add(cells[:, 0], dy, out=cells[:, 2])
        np.add(cells[:, 1], dy, out=cells[:, 3])
        fx, gx, fy, gy = self.fx[c], self.gx[c], self.fy[r], self.gy[r]
        np.multiply(gx, gy, out=weights[:, 0])
        np.multiply(fx, gy, out=weights[:, 1])
        np.multiply(gx, fy, out=weights[:, 2])
        np.multiply(fx, fy, out=weights[:, 3])
        return (cells if self.rows is None else self.rows[cells]), weights


def check_feature_inputs(fmap_t: FeatureMap, taps_t: GridTaps, fmap_s: FeatureMap,
                         idx: np.ndarray, u_s: np.ndarray, v_s: np.ndarray):
    """The pixel arguments of :func:`sampled_cosine_error` as (n,) intp idx and (n,) float64
    u, v; raises ShapeError unless idx are pixels of ``taps_t``'s grid, u and v one per idx,
    both tables of one width and each map's table rows cover its grid (a compiled kernel reads
    these indices unchecked)."""
    idx = np.ascontiguousarray(idx, dtype=np.intp).reshape(-1)
    u = np.ascontiguousarray(u_s, dtype=np.float64).reshape(-1)
    v = np.ascontiguousarray(v_s, dtype=np.float64).reshape(-1)
    n_grid = int(taps_t.width) * int(taps_t.y0w.shape[0])
    problem = None
    if u.shape != idx.shape or v.shape != idx.shape:
        problem = f"{idx.size} pixels, {u.size} u and {v.size} v"
    elif idx.size and (int(idx.min()) < 0 or int(idx.max()) >= n_grid):
        problem = f"pixel indices {int(idx.min())}..{int(idx.max())} on a grid of {n_grid}"
    elif fmap_t.table.ndim != 2 or fmap_s.table.ndim != 2 or \
            fmap_t.table.shape[1] != fmap_s.table.shape[1]:
        problem = f"tables {fmap_t.table.shape} and {fmap_s.table.shape}"
    else:
        for fmap in (fmap_t, fmap_s):
            cells = fmap.grid_hw[0] * fmap.grid_hw[1]
            rows = np.arange(cells) if fmap.rows is None else np.asarray(fmap.rows)
            if rows.shape != (cells,) or (cells and (int(rows.min()) < 0 or
                                                     int(rows.max()) >= fmap.table.shape[0])):
                problem = (f"a {fmap.grid_hw} grid reading rows of a table of "
                           f"{fmap.table.shape[0]}")
    if problem is not None:
        raise ShapeError(expected="grid pixels of the target's taps with one source pixel u, v "
                         "each, and two feature maps of one width whose tables cover their "
                         "grids", found=problem,
                         fix="pass the pixels of prepare_target's grid and FeatureMap.from_dense "
                         "maps")
    return idx, u, v


def sampled_cosine_error(fmap_t: FeatureMap, taps_t: GridTaps, fmap_s: FeatureMap,
                         idx: np.ndarray, u_s: np.ndarray, v_s: np.ndarray,
                         rows_sum: RowsSum | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The feature score's per-pixel error of one source, numpy: ``cosine_error`` of the
    target's features sampled at grid pixels ``idx`` and the source's at (u_s, v_s).

    fmap_t, taps_t: the target's feature map and its taps on the scored grid
    (:class:`TargetSamples`' features and taps). fmap_s: the source's feature map.
    idx: (n,) intp flat pixels of the grid; u_s, v_s: (n,) float64 their source image pixels.
    rows_sum: the gather-and-weight kernel (default ``weighted_rows_sum``).
    Returns err (n,) float64 and ok (n,) bool as :func:`cosine_error` gives them, computed a
    chunk of pixels at a time (no (n, D) array). ``kernels.feature_kernel.
    sampled_cosine_error`` is the compiled twin.
    """
    idx, u, v = check_feature_inputs(fmap_t, taps_t, fmap_s, idx, u_s, v_s)
    kernel = rows_sum or weighted_rows_sum
    err = np.empty(idx.size)
    ok = np.empty(idx.size, dtype=bool)
    step = _chunk_rows(fmap_t.channels)
    for a in range(0, idx.size, step):
        b = min(a + step, idx.size)
        f_t = kernel(fmap_t.table, *taps_t.at(idx[a:b]))
        f_s = kernel(fmap_s.table, *feature_taps(fmap_s, u[a:b], v[a:b]))
        err[a:b], ok[a:b] = cosine_error(f_t, f_s)
    return err, ok


def _chunk_rows(channels: int) -> int:
    """Pixels per chunk of the feature score: about 8 MiB of float32 features a chunk."""
    return max(1024, (1 << 21) // max(1, int(channels)))


def prepare_target(target: ViewGeometry, stride: int = 1, image_t: np.ndarray | None = None,
                   features_t: FeatureMap | None = None,
                   mask_t: np.ndarray | None = None, box: BoxFilter | None = None) -> TargetSamples:
    """Sample the target's image and mask on its scored grid once, and the taps of its
    features there (the features themselves are read chunk by chunk when scoring).

    target: only ``depth.shape`` (the grid) and ``to_depth`` are read. box: the 3x3 box mean
    (contract of :func:`box3`; default box3). Other arguments as in :func:`score_pair`.
    """
    if target.depth is None:
        raise ShapeError(expected="the target frame's depth", found="None",
                         fix="load the depth of every target frame")
    grid = TargetGrid.of(target.depth.shape, target.to_depth, stride)
    image = mean = sq = None
    if image_t is not None:
        image = _grid_image(np.asarray(image_t), grid)
        box = box or box3
        mean = box(image)
        sq = box(image * image)
    taps = None if features_t is None else GridTaps.of(features_t, grid)
    mask = (np.ones(grid.x.size, bool) if mask_t is None
            else mask_at(np.asarray(mask_t, dtype=bool), grid.x.ravel(), grid.y.ravel()))
    return TargetSamples(grid=grid, image=image, features=features_t, mask=mask,
                         taps=taps, image_mean=mean, image_sq=sq)


def _grid_image(image: np.ndarray, grid: TargetGrid) -> np.ndarray:
    """The image at the grid's pixels, float64: a plain read when they are integer pixels of
    the image (bilinear sampling there returns the pixel's value exactly), else bilinear."""
    H, W = image.shape[:2]
    xs, ys = grid.x[0], grid.y[:, 0]
    if (np.array_equal(xs, np.round(xs)) and np.array_equal(ys, np.round(ys))
            and xs.size and ys.size and xs.min() >= 0 and xs.max() <= W - 1
            and ys.min() >= 0 and ys.max() <= H - 1
            and (grid.x.strides[0] == 0 or  # a broadcast row (TargetGrid.of)
                 np.array_equal(grid.x, np.broadcast_to(xs, grid.x.shape)))
            and (grid.y.strides[1] == 0 or
                 np.array_equal(grid.y, np.broadcast_to(ys[:, None], grid.y.shape)))):
        rows, cols = ys.astype(np.intp), xs.astype(np.intp)
        image = np.asarray(image, dtype=np.float64)
        rs, cs = _as_slice(rows), _as_slice(cols)
        if rs is not None and cs is not None:  # a strided view (the whole image at stride 1)
            return image[rs, cs]
        return image[rows[:, None], cols[None, :]]
    return sample_image(image, grid.x, grid.y)


def _as_slice(index: np.ndarray) -> slice | None:
    """The slice that reads ``index`` (n,) intp (ascending, evenly spaced), or None."""
    if index.size == 1:
        return slice(int(index[0]), int(index[0]) + 1)
    step = int(index[1] - index[0])
    if step <= 0 or not np.array_equal(np.diff(index), np.full(index.size - 1, step)):
        return None
    return slice(int(index[0]), int(index[-1]) + 1, step)


def score_pair(target: ViewGeometry, source: ViewGeometry, *, stride: int = 1,
               image_t: np.ndarray | None = None, image_s: np.ndarray | None = None,
               features_t: FeatureMap | None = None, features_s: FeatureMap | None = None,
               mask_t: np.ndarray | None = None, mask_s: np.ndarray | None = None,
               alpha: float = ALPHA, prepared: TargetSamples | None = None,
               geometric: bool = False, rows_sum: RowsSum | None = None,
               box: BoxFilter | None = None, photo_error: PhotoError | None = None,
               feature_error: FeatureError | None = None) -> dict[str, float]:
    """The sums of one pair (t, s): warp t's pixels into s and compare.

    target, source: the predicted geometry (``depth`` of the target is required; K of each
        for its depth grid; ``image_hw`` the image size; ``to_depth`` image -> depth grid).
    stride: score every ``stride``-th pixel of the target's depth grid (SSIM is computed on
        that grid).
    image_t, image_s: (H, W, 3) float, RGB in [0, 1], or None for no photometric score.
    features_t, features_s: dense features of each frame's image, or None for no feature score.
    mask_t, mask_s: (H, W) bool at image resolution, True = may be scored; None = all valid.
    prepared: :func:`prepare_target` of this target (then stride, image_t, features_t and
        mask_t are taken from it).
    geometric: also score the depth agreement ``min(|z_s - D_s(p_s)| / D_s(p_s), 1)`` with the
        source's own predicted depth (bilinear, only where every tap is valid; needs
        ``source.depth``), a label-free score that needs no image.
    rows_sum: the gather-and-weight kernel of the feature samples (default
        ``geometry.lifting.weighted_rows_sum``; the protocols pass a sparse product).
    box: the 3x3 box mean of SSIM (default :func:`box3`; the protocols pass OpenCV's).
    photo_error: the photometric error map (contract of :func:`photometric_error` less
        ``box``; default :func:`photometric_error` with ``box``; the protocols pass the
        compiled ``kernels.photometric_kernel.photometric_error``).
    feature_error: the feature score's per-pixel error of one source (contract of
        :func:`sampled_cosine_error`), or None: the target's features are then sampled once
        per chunk of pixels for all sources with ``rows_sum`` (the numpy path); the protocols
        pass the compiled ``kernels.feature_kernel.sampled_cosine_error``.
    SSIM sees the warped source on the whole grid: out-of-view points read the border
    (monodepth2's ``padding_mode="border"``), pixels without valid depth take the target's own
    value; neither kind is scored.
    Returns {n_grid, n_depth, n_valid, vlrc_sum, vlrc_n, photo_sum, photo_n, geo_sum, geo_n}:
    pixels scored, with valid target depth, valid after warping and masks, and the sums of each
    score over its pixels (the feature score also drops zero-norm feature vectors).
    """
    if prepared is None:
        prepared = prepare_target(target, stride, image_t, features_t, mask_t, box)
    return score_sources(target, [source], prepared=prepared, images_s=[image_s],
                         features_s=[features_s], masks_s=[mask_s], alpha=alpha,
                         geometric=geometric, rows_sum=rows_sum, box=box,
                         photo_error=photo_error, feature_error=feature_error)[0]


def score_sources(target: ViewGeometry, sources: Sequence[ViewGeometry], *,
                  prepared: TargetSamples, images_s: Sequence[np.ndarray | None] | None = None,
                  features_s: Sequence[FeatureMap | None] | None = None,
                  masks_s: Sequence[np.ndarray | None] | None = None, alpha: float = ALPHA,
                  geometric: bool = False, rows_sum: RowsSum | None = None,
                  box: BoxFilter | None = None, photo_error: PhotoError | None = None,
                  feature_error: FeatureError | None = None) -> list[dict[str, float]]:
    """:func:`score_pair` of one target against several sources (a window): the same sums, one
    dict per source in the order given. Without ``feature_error`` the target's features are
    sampled once per chunk of pixels for all sources; with it, per source (the compiled kernel
    samples both frames in one pass). Memory holds a chunk of features at most, never the
    whole grid's.

    images_s, features_s, masks_s: one entry per source (None entries, or None for all).
    """
    if target.depth is None:
        raise ShapeError(expected="the target frame's depth", found="None",
                         fix="load the depth of every target frame")
    S = len(sources)
    images_s = list(images_s) if images_s is not None else [None] * S
    features_s = list(features_s) if features_s is not None else [None] * S
    masks_s = list(masks_s) if masks_s is not None else [None] * S
    grid = prepared.grid
    d = grid.take(target.depth)
    with np.errstate(invalid="ignore"):
        ok_depth = np.isfinite(d) & (d > 0)
    rays = _rays(grid, target.K)  # (3, N) K_t^-1 [x y 1]
    depth_flat = np.where(ok_depth, d, 1.0).ravel()
    ok_flat = ok_depth.ravel()
    outs, warps = [], []
    for source, image_s, mask_s in zip(sources, images_s, masks_s):
        xs, ys, z_s = _warp(rays, depth_flat, target.T_world_cam, source)
        u_s, v_s = source.to_depth.to_image(xs, ys)
        valid = ok_flat & in_image(u_s, v_s, z_s, source.image_hw) & prepared.mask
        if mask_s is not None:
            valid &= mask_at(np.asarray(mask_s, dtype=bool), u_s, v_s)
        out = dict.fromkeys(SUM_KEYS, 0.0)
        out.update(n_grid=float(d.size), n_depth=float(ok_depth.sum()),
                   n_valid=float(valid.sum()))
        idx = np.flatnonzero(valid)
        if prepared.image is not None and image_s is not None and idx.size:
            photo = (photo_error or partial(photometric_error, box=box))(
                prepared.image, prepared.image_mean, prepared.image_sq, image_s, u_s, v_s,
                ok_depth, alpha).ravel()
            out.update(photo_sum=float(photo[idx].sum()), photo_n=float(idx.size))
        if geometric and source.depth is not None and idx.size:
            d_s, ok = sample_valid_depth(source.depth, xs[idx], ys[idx])
            rel = np.minimum(np.abs(z_s[idx] - d_s) / np.where(ok, d_s, 1.0), 1.0)
            out.update(geo_sum=float(rel[ok].sum()), geo_n=float(ok.sum()))
        outs.append(out)
        warps.append((u_s, v_s, valid) if idx.size else None)
    if prepared.features is not None and feature_error is not None:
        for j, (w, f) in enumerate(zip(warps, features_s)):
            if w is not None and f is not None:
                u_s, v_s, valid = w
                idx = np.flatnonzero(valid)
                err, ok = feature_error(prepared.features, prepared.taps, f, idx, u_s[idx],
                                        v_s[idx])
                outs[j].update(vlrc_sum=float(err[ok].sum()), vlrc_n=float(ok.sum()))
    elif prepared.features is not None:
        _feature_sums(prepared, features_s, warps, outs, rows_sum or weighted_rows_sum)
    return outs


def _rays(grid: TargetGrid, K: np.ndarray) -> np.ndarray:
    """(3, N) float64 rays ``K^-1 [x y 1]`` of the grid's depth-grid pixels (z = 1), as
    :func:`vlrc_eval.geometry.pinhole.unproject` computes them."""
    K = np.asarray(K, dtype=np.float64)
    check_shape(K, (3, 3), "K")
    fx, fy, cx, cy, skew = K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]
    out = np.empty((3,) + grid.shape)
    # y depends on the row alone and, without skew, x on the column alone: the same
    # element-wise operations on one row / column, broadcast
    y = (grid.yd[:, :1] - cy) / fy
    out[1] = y
    if skew == 0:
        out[0] = (grid.xd[:1] - cx - skew * y[:1]) / fx
    else:
        out[0] = (grid.xd - cx - skew * out[1]) / fx
    out[2] = 1.0
    return out.reshape(3, -1)


def _warp(rays: np.ndarray, depth: np.ndarray, T_world_cam_t: np.ndarray,
          source: ViewGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Depth-grid pixels x, y (N,) float64 in the source and z-depth z_s (N,) of the target's
    rays at ``depth`` (N,): :func:`warp_pixels` as broadcast products (no (N, 3) copies)."""
    T = relative_pose(T_world_cam_t, source.T_world_cam)
    K_s = np.asarray(source.K, dtype=np.float64)
    check_shape(K_s, (3, 3), "K_s")
    P = K_s @ T[:3]  # (3, 4): camera-t points -> homogeneous source pixels
    X = rays[0] * depth
    Y = rays[1] * depth
    tmp = np.empty_like(X)

    def row(M, r):  # M[r, 0] X + M[r, 1] Y + M[r, 2] depth + M[r, 3], left to right, in place
        out = np.multiply(M[r, 0], X)
        out += np.multiply(M[r, 1], Y, out=tmp)
        out += np.multiply(M[r, 2], depth, out=tmp)
        out += M[r, 3]
        return out

    xs, ys, z_t = row(P, 0), row(P, 1), row(T, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs /= z_t
        ys /= z_t
    return xs, ys, z_t


def check_photometric_inputs(image_t, mean_t, sq_t, image_s, u_s, v_s, ok_depth):
    """The arguments of :func:`photometric_error` as float64 (Hg, Wg, C) target image and box
    means, (H, W, C) float64 source image, (Hg, Wg) float64 u, v and (Hg, Wg) bool ok_depth,
    C-contiguous (copies only where needed); a 2-D image is one channel. Raises ShapeError
    when the shapes do not fit together."""
    def planes(x):
        x = np.ascontiguousarray(x, dtype=np.float64)
        return x[..., None] if x.ndim == 2 else x

    it, mu_a, box_aa, img = (planes(x) for x in (image_t, mean_t, sq_t, image_s))
    ok = np.ascontiguousarray(ok_depth, dtype=bool)
    if (it.ndim != 3 or mu_a.shape != it.shape or box_aa.shape != it.shape
            or img.ndim != 3 or img.shape[2] != it.shape[2] or ok.shape != it.shape[:2]
            or np.size(u_s) != ok.size or np.size(v_s) != ok.size or min(it.shape[:2]) < 3):
        raise ShapeError(expected="a target image, its box means and ok_depth on one (Hg, Wg) "
                         "grid (Hg, Wg >= 3), a source image of as many channels and one u, v "
                         "per grid pixel",
                         found=f"target {np.shape(image_t)}, means {np.shape(mean_t)} and "
                         f"{np.shape(sq_t)}, source {np.shape(image_s)}, u {np.shape(u_s)}, "
                         f"v {np.shape(v_s)}, ok_depth {np.shape(ok_depth)}",
                         fix="pass prepare_target's image, image_mean and image_sq with the "
                         "source pixels of that grid")
    u = np.ascontiguousarray(u_s, dtype=np.float64).reshape(ok.shape)
    v = np.ascontiguousarray(v_s, dtype=np.float64).reshape(ok.shape)
    return it, mu_a, box_aa, img, u, v, ok


def photometric_error(image_t: np.ndarray, mean_t: np.ndarray, sq_t: np.ndarray,
                      image_s: np.ndarray, u_s: np.ndarray, v_s: np.ndarray,
                      ok_depth: np.ndarray, alpha: float = ALPHA,
                      box: BoxFilter | None = None) -> np.ndarray:
    """The photometric error map of a warped source (see :func:`score_pair`), numpy.

    image_t: (Hg, Wg, C) or (Hg, Wg) float64 target image on the scored grid, intensities in
    [0, 1]; mean_t, sq_t: its 3x3 box means of a and a * a (:class:`TargetSamples`'
    image_mean, image_sq). image_s: (H, W, C) or (H, W) source image, [0, 1]. u_s, v_s:
    (Hg * Wg,) or (Hg, Wg) float64 source image pixels of the grid's pixels (NaN: sample 0).
    ok_depth: (Hg, Wg) bool, False where the target has no valid depth (the target's own value
    stands in for the sample there). box: the 3x3 box mean (default :func:`box3`).
    Returns (Hg, Wg) float64: the channel mean of
    ``alpha clip((1 - SSIM) / 2, 0, 1) + (1 - alpha) |image_t - warped|``.
    ``kernels.photometric_kernel.photometric_error`` is the compiled twin (same values).
    """
    it = np.asarray(image_t, dtype=np.float64)
    shape = it.shape[:2]
    ok_depth = np.asarray(ok_depth, dtype=bool)
    warped = sample_image(image_s, np.reshape(u_s, shape), np.reshape(v_s, shape))
    if not ok_depth.all():
        warped = np.where(ok_depth[..., None] if warped.ndim == 3 else ok_depth, warped, it)
    # alpha clip((1 - SSIM) / 2, 0, 1) + (1 - alpha) |it - warped|, the same operations in place
    err = _ssim_with(it, warped, np.asarray(mean_t, dtype=np.float64),
                     np.asarray(sq_t, dtype=np.float64), box=box)
    np.subtract(1.0, err, out=err)
    err /= 2.0
    np.clip(err, 0.0, 1.0, out=err)
    err *= alpha
    diff = np.subtract(it, warped, out=warped)
    np.abs(diff, out=diff)
    diff *= 1.0 - alpha
    err += diff
    if err.ndim == 2:
        return err
    total = err[..., 0].copy()  # the channel mean as np.mean sums it: ((e0 + e1) + e2) / C
    for c in range(1, err.shape[2]):
        total += err[..., c]
    total /= err.shape[2]
    return total


def _feature_sums(prepared: TargetSamples, features_s, warps, outs, kernel) -> None:
    """Add ``vlrc_sum`` / ``vlrc_n`` of every source to ``outs``, chunk by chunk of the grid."""
    fmap = prepared.features
    taps_t = prepared.taps
    n = prepared.mask.shape[0]
    step = _chunk_rows(fmap.channels)
    live = [j for j, (w, f) in enumerate(zip(warps, features_s))
            if w is not None and f is not None]
    if not live:
        return
    total = {j: [0.0, 0] for j in live}
    for a in range(0, n, step):
        b = min(a + step, n)
        sel = {j: np.flatnonzero(warps[j][2][a:b]) for j in live}
        if len(live) == 1:  # one source (adjacent pairs): its pixels are the union
            at = sel[live[0]]
        else:
            union = np.zeros(b - a, dtype=bool)
            for j in live:
                union[sel[j]] = True
            at = np.flatnonzero(union)
        if not at.size:
            continue
        f_t = kernel(fmap.table, *taps_t.at(at + a))
        norm_t = np.sqrt(np.einsum("nd,nd->n", f_t, f_t))
        if len(live) > 1:
            where = np.full(b - a, -1, dtype=np.intp)
            where[at] = np.arange(at.size)
        for j in live:
            k = sel[j]
            if not k.size:
                continue
            u_s, v_s, _ = warps[j]
            rows_s, weights_s = feature_taps(features_s[j], u_s[a:b][k], v_s[a:b][k])
            f_s = kernel(features_s[j].table, rows_s, weights_s)
            if len(live) == 1:
                err, ok = cosine_error(f_t, f_s, norm_t)
            else:
                err, ok = cosine_error(f_t[where[k]], f_s, norm_t[where[k]])
            total[j][0] += float(err[ok].sum())
            total[j][1] += int(ok.sum())
    for j in live:
        outs[j].update(vlrc_sum=total[j][0], vlrc_n=float(total[j][1]))


def add_sums(entries) -> dict[str, float]:
    """Key-wise sum of :func:`score_pair` outputs (in the order given)."""
    total = dict.fromkeys(SUM_KEYS, 0.0)
    for e in entries:
        for k in SUM_KEYS:
            total[k] += float(e.get(k, 0.0))
    return total


def scores_from_sums(sums: dict) -> dict[str, float | None]:
    """vlrc = vlrc_sum / vlrc_n, photometric = photo_sum / photo_n, geometric = geo_sum /
    geo_n (None when no pixel), coverage = n_valid / n_depth (None when no valid depth)."""
    def ratio(a, b):
        return float(sums[a]) / float(sums[b]) if float(sums.get(b, 0.0)) > 0 else None

    return {"vlrc": ratio("vlrc_sum", "vlrc_n"), "photometric": ratio("photo_sum", "photo_n"),
            "geometric": ratio("geo_sum", "geo_n"), "coverage": ratio("n_valid", "n_depth")}
