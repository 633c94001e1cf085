"""Today's consistency scores, frozen as the benchmark's reference (copied from
``vlrc_eval/metrics/consistency.py`` and ``vlrc_eval/geometry/warping.py`` at commit b7a1974,
before they were made faster): ``benchmarks/bench_consistency.py`` checks that the library's
scores equal these to 1e-6 and times both side by side. Do not edit: it is the "before".

Feature sampling is frozen too (``FeatureMap.sample`` of that commit: bilinear taps, then a
batched (1, 4) x (4, D) product per pixel, in blocks of 1024 pixels).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vlrc_eval._checks import check_shape
from vlrc_eval.errors import ShapeError
from vlrc_eval.geometry.pinhole import (GridMap, bilinear_sample, bilinear_taps, project,
                                        sample_valid_depth, unproject)
from vlrc_eval.geometry.transforms import invert_se3, transform_points

ALPHA = 0.85


def _weighted_rows_sum(table, rows, weights, block=1024):
    n, k = rows.shape
    out = np.empty((n, table.shape[1]), dtype=np.float32)
    weights = np.asarray(weights, dtype=np.float32)
    for a in range(0, n, block):
        b = min(a + block, n)
        gathered = np.take(table, rows[a:b], axis=0)
        out[a:b] = np.matmul(weights[a:b, None, :], gathered)[:, 0]
    return out


def _feature_sample(fmap, x, y):
    """``FeatureMap.sample`` as of b7a1974."""
    xm, ym = fmap.to_grid.to_map(np.asarray(x, np.float64), np.asarray(y, np.float64))
    cells, weights = bilinear_taps(xm, ym, fmap.grid_hw[0], fmap.grid_hw[1])
    rows = cells if fmap.rows is None else fmap.rows[cells]
    return _weighted_rows_sum(fmap.table, rows, weights)

def relative_pose(T_world_cam_t: np.ndarray, T_world_cam_s: np.ndarray) -> np.ndarray:
    """T_s_t: (4, 4) float64, maps camera-t points into camera s.

    T_world_cam_t, T_world_cam_s: (4, 4) float64, SE(3), camera-to-world.
    """
    check_shape(T_world_cam_t, (4, 4), "T_world_cam_t")
    check_shape(T_world_cam_s, (4, 4), "T_world_cam_s")
    return invert_se3(T_world_cam_s) @ np.asarray(T_world_cam_t, dtype=np.float64)


def warp_pixels(xy_t: np.ndarray, depth_t: np.ndarray, K_t: np.ndarray, K_s: np.ndarray,
                T_s_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Target pixels -> source pixels.

    xy_t: (N, 2) float, pixels of the target's depth grid (x = column, y = row).
    depth_t: (N,) float, metres, z-depth of those pixels in camera t (invalid entries give
        non-finite or behind-camera outputs; callers mask them).
    K_t, K_s: (3, 3) float64, pixels of the target's / source's depth grid.
    T_s_t: (4, 4) float64, SE(3), camera t -> camera s (:func:`relative_pose`).
    Returns xy_s: (N, 2) float64 pixels of the source's depth grid (non-finite where z_s == 0)
    and z_s: (N,) float64, metres, z-depth in camera s (callers test z_s > 0).
    """
    points_t = unproject(xy_t, depth_t, K_t)
    points_s = transform_points(T_s_t, points_t)
    return project(points_s, K_s)


@dataclass(frozen=True)
class TargetGrid:
    """The pixels a pair is scored on: every ``stride``-th pixel of the target's depth grid.

    xd, yd: (Hg, Wg) float64, pixels of the depth grid (integers, rows/columns 0, stride, ...).
    x, y: (Hg, Wg) float64, the same points in pixels of the target's image
    (docs/design.md section 1,
    or the dump's crop and resize). stride: the step between scored depth-grid pixels.
    """

    xd: np.ndarray
    yd: np.ndarray
    x: np.ndarray
    y: np.ndarray
    stride: int = 1

    @classmethod
    def of(cls, depth_hw: tuple[int, int], to_depth: GridMap, stride: int = 1) -> "TargetGrid":
        """depth_hw: (Hd, Wd) of the depth grid. to_depth: image pixels -> depth-grid pixels."""
        stride = max(1, int(stride))
        ys = np.arange(0, int(depth_hw[0]), stride, dtype=np.float64)
        xs = np.arange(0, int(depth_hw[1]), stride, dtype=np.float64)
        xd, yd = np.meshgrid(xs, ys)
        x, y = to_depth.to_image(xd, yd)
        return cls(xd=xd, yd=yd, x=x, y=y, stride=stride)

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.xd.shape)

    def take(self, depth: np.ndarray) -> np.ndarray:
        """(Hg, Wg) float64: ``depth`` (Hd, Wd) read at the grid's pixels (exact, no resampling)."""
        return np.asarray(depth, dtype=np.float64)[::self.stride, ::self.stride]


def in_image(u: np.ndarray, v: np.ndarray, z: np.ndarray, image_hw: tuple[int, int],
             tol: float = 1e-6) -> np.ndarray:
    """(...) bool: z > 0 and ``0 <= u <= W - 1``, ``0 <= v <= H - 1`` (docs/design.md section 5),
    the bounds widened by ``tol`` pixels so that rounding (an identity warp lands on the border
    pixels up to ~1e-13) does not drop border pixels.

    u, v: (...) float64, image pixels. z: (...) float64, metres. image_hw: (H, W).
    """
    H, W = image_hw
    with np.errstate(invalid="ignore"):
        return ((z > 0) & (u >= -tol) & (u <= W - 1 + tol) & (v >= -tol)
                & (v <= H - 1 + tol))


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
    rows = p[0:H] + p[1:H + 1] + p[2:H + 2]
    return (rows[:, 0:W] + rows[:, 1:W + 1] + rows[:, 2:W + 2]) / 9.0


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
    c1 = (0.01 * data_range) ** 2
    c2 = (0.03 * data_range) ** 2
    mu_a, mu_b = box3(a), box3(b)
    var_a = box3(a * a) - mu_a * mu_a
    var_b = box3(b * b) - mu_b * mu_b
    cov = box3(a * b) - mu_a * mu_b
    num = (2 * mu_a * mu_b + c1) * (2 * cov + c2)
    den = (mu_a * mu_a + mu_b * mu_b + c1) * (var_a + var_b + c2)
    return num / den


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
    Returns (..., C) or (...) float64.
    """
    shape = np.shape(x)
    out = bilinear_sample(image, np.ravel(x), np.ravel(y))
    return out.reshape(shape + out.shape[1:])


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

    grid: the scored pixels. image: (Hg, Wg, C) float64 target image on the grid, or None.
    features: (Hg * Wg, D) float32 target features at the grid's pixels, or None; norms:
    (Hg * Wg,) their norms. mask: (Hg * Wg,) bool target validity mask at the grid's pixels.
    """

    grid: TargetGrid
    image: np.ndarray | None
    features: np.ndarray | None
    norms: np.ndarray | None
    mask: np.ndarray


def prepare_target(target, stride: int = 1, image_t: np.ndarray | None = None,
                   features_t = None,
                   mask_t: np.ndarray | None = None) -> TargetSamples:
    """Sample the target's image, features and mask on its scored grid once.

    target: only ``depth.shape`` (the grid) and ``to_depth`` are read. Other arguments as in
    :func:`score_pair`.
    """
    if target.depth is None:
        raise ShapeError(expected="the target frame's depth", found="None",
                         fix="load the depth of every target frame")
    grid = TargetGrid.of(target.depth.shape, target.to_depth, stride)
    x, y = grid.x.ravel(), grid.y.ravel()
    image = None if image_t is None else sample_image(image_t, grid.x, grid.y)
    feats = norms = None
    if features_t is not None:
        feats = np.asarray(_feature_sample(features_t, x, y), dtype=np.float32)
        norms = np.sqrt(np.einsum("nd,nd->n", feats, feats))
    mask = (np.ones(x.shape, bool) if mask_t is None
            else mask_at(np.asarray(mask_t, dtype=bool), x, y))
    return TargetSamples(grid=grid, image=image, features=feats, norms=norms, mask=mask)


def score_pair(target, source, *, stride: int = 1,
               image_t: np.ndarray | None = None, image_s: np.ndarray | None = None,
               features_t = None, features_s = None,
               mask_t: np.ndarray | None = None, mask_s: np.ndarray | None = None,
               alpha: float = ALPHA, prepared: TargetSamples | None = None,
               geometric: bool = False) -> dict[str, float]:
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
    SSIM sees the warped source on the whole grid: out-of-view points read the border
    (monodepth2's ``padding_mode="border"``), pixels without valid depth take the target's own
    value; neither kind is scored.
    Returns {n_grid, n_depth, n_valid, vlrc_sum, vlrc_n, photo_sum, photo_n, geo_sum, geo_n}:
    pixels scored, with valid target depth, valid after warping and masks, and the sums of each
    score over its pixels (the feature score also drops zero-norm feature vectors).
    """
    if prepared is None:
        prepared = prepare_target(target, stride, image_t, features_t, mask_t)
    elif target.depth is None:
        raise ShapeError(expected="the target frame's depth", found="None",
                         fix="load the depth of every target frame")
    grid = prepared.grid
    d = grid.take(target.depth)
    with np.errstate(invalid="ignore"):
        ok_depth = np.isfinite(d) & (d > 0)
    xy = np.stack([grid.xd.ravel(), grid.yd.ravel()], axis=1)
    xy_s, z_s = warp_pixels(xy, np.where(ok_depth, d, 1.0).ravel(), target.K, source.K,
                            relative_pose(target.T_world_cam, source.T_world_cam))
    u_s, v_s = source.to_depth.to_image(xy_s[:, 0], xy_s[:, 1])
    valid = ok_depth.ravel() & in_image(u_s, v_s, z_s, source.image_hw) & prepared.mask
    if mask_s is not None:
        valid &= mask_at(np.asarray(mask_s, dtype=bool), u_s, v_s)
    out = dict.fromkeys(SUM_KEYS, 0.0)
    out.update(n_grid=float(d.size), n_depth=float(ok_depth.sum()), n_valid=float(valid.sum()))
    idx = np.flatnonzero(valid)
    if prepared.features is not None and features_s is not None and idx.size:
        err, ok = cosine_error(prepared.features[idx],
                               _feature_sample(features_s, u_s[idx], v_s[idx]),
                               prepared.norms[idx])
        out.update(vlrc_sum=float(err[ok].sum()), vlrc_n=float(ok.sum()))
    if prepared.image is not None and image_s is not None and idx.size:
        it = prepared.image
        warped = sample_image(image_s, u_s.reshape(grid.shape), v_s.reshape(grid.shape))
        warped = np.where(ok_depth[..., None] if warped.ndim == 3 else ok_depth, warped, it)
        photo = photometric_map(it, warped, alpha).ravel()
        out.update(photo_sum=float(photo[idx].sum()), photo_n=float(idx.size))
    if geometric and source.depth is not None and idx.size:
        d_s, ok = sample_valid_depth(source.depth, xy_s[idx, 0], xy_s[idx, 1])
        rel = np.minimum(np.abs(z_s[idx] - d_s) / np.where(ok, d_s, 1.0), 1.0)
        out.update(geo_sum=float(rel[ok].sum()), geo_n=float(ok.sum()))
    return out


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
