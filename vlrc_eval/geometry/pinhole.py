"""Pinhole cameras and the resampling map between pixel grids (docs/design.md section 1). Numpy
only.

Convention: OpenCV camera axes (+x right, +y down, +z forward); depth is z-depth; the centre of
pixel (col u, row v) sits at integer (u, v); K is (3, 3) in pixels of the grid it belongs to.

Two grids of one image (the RGB image of size (H, W) and a map of size (h, w) made from it, e.g.
a depth map, a logit map) are related by the half-pixel rule of docs/design.md section 1::

    x' = (x + 0.5) * w / W - 0.5,    y' = (y + 0.5) * h / H - 0.5

:class:`GridMap` generalises it to a map cut from a crop ``[x0, y0, cw, ch]`` of the image and
resized to (h, w) (a prediction dump's ``meta.json``); without a crop it is exactly the rule above.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .._checks import check_shape


def unproject(uv: np.ndarray, depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Back-project pixels: ``X = depth * K^-1 [u v 1]``.

    uv: (N, 2) float, pixels (u = column, v = row) of the grid K belongs to.
    depth: (N,) float, metres, z-depth along the optical axis (not ray length).
    K: (3, 3) float64, pixels. Returns points_cam: (N, 3) float64, camera frame (OpenCV).
    """
    uv = np.asarray(uv, dtype=np.float64)
    check_shape(uv, ("N", 2), "uv")
    K = np.asarray(K, dtype=np.float64)
    check_shape(K, (3, 3), "K")
    depth = np.asarray(depth, dtype=np.float64).reshape(-1)
    fx, fy, cx, cy, skew = K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]
    y = (uv[:, 1] - cy) / fy
    x = (uv[:, 0] - cx - skew * y) / fx
    return np.stack([x * depth, y * depth, depth], axis=1)


def project(points_cam: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project camera-frame points with K.

    points_cam: (N, 3) float, camera frame (OpenCV). K: (3, 3) float64, pixels.
    Returns uv: (N, 2) float64 pixels (NaN/inf where z == 0) and z: (N,) float64, metres.
    Points behind the camera (z <= 0) get a uv too; callers test ``z > 0``.
    """
    points_cam = np.asarray(points_cam, dtype=np.float64)
    check_shape(points_cam, ("N", 3), "points_cam")
    K = np.asarray(K, dtype=np.float64)
    check_shape(K, (3, 3), "K")
    z = points_cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        hom = points_cam @ K.T
        uv = hom[:, :2] / z[:, None]
    return uv, z


def _to_map(v, origin: float, scale: float):
    """``(v - origin + 0.5) * scale - 0.5``, the same operations on one fresh array."""
    t = np.subtract(v, origin)
    t += 0.5
    t *= scale
    t -= 0.5
    return t


def _to_image(v, origin: float, scale: float):
    """``(v + 0.5) / scale - 0.5 + origin``, the same operations on one fresh array."""
    t = np.add(v, 0.5)
    t /= scale
    t -= 0.5
    t += origin
    return t


@dataclass(frozen=True)
class GridMap:
    """Per-axis affine map from image pixels (x, y) to map pixels (x', y').

    ``x' = (x - x0 + 0.5) * sx - 0.5`` with ``sx = w / cw`` (same for y): the map of size (h, w)
    was made from the crop ``[x0, y0, cw, ch]`` of the image (the whole image by default), with
    half-pixel centres (docs/design.md section 1, align_corners=False).
    """

    x0: float
    y0: float
    sx: float
    sy: float

    @classmethod
    def between(cls, image_hw: Sequence[int], map_hw: Sequence[int],
                crop: Sequence[float] | None = None) -> "GridMap":
        """The map for a (h, w) = ``map_hw`` grid made from an image of (H, W) = ``image_hw``.

        crop: [x0, y0, cw, ch] in image pixels (edges: the crop covers columns x0 .. x0+cw-1),
        or None for the whole image.
        """
        H, W = (int(image_hw[0]), int(image_hw[1]))
        h, w = (int(map_hw[0]), int(map_hw[1]))
        if crop is None:
            x0, y0, cw, ch = 0.0, 0.0, float(W), float(H)
        else:
            x0, y0, cw, ch = (float(c) for c in crop)
        return cls(x0=x0, y0=y0, sx=w / cw, sy=h / ch)

    @property
    def is_identity(self) -> bool:
        return self.x0 == 0 and self.y0 == 0 and self.sx == 1 and self.sy == 1

    def to_map(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Image pixels -> map pixels. x, y: (...) float. Returns two (...) float arrays."""
        return _to_map(x, self.x0, self.sx), _to_map(y, self.y0, self.sy)

    def to_image(self, xm: np.ndarray, ym: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Map pixels -> image pixels (the inverse of :meth:`to_map`)."""
        return _to_image(xm, self.x0, self.sx), _to_image(ym, self.y0, self.sy)

    def scale_K(self, K_image: np.ndarray) -> np.ndarray:
        """(..., 3, 3) float64 intrinsics of the map grid from image intrinsics ``K_image``
        (``K_map = A K_image`` with A the image -> map pixel affine of :meth:`to_map`)."""
        A = np.array([[self.sx, 0.0, (0.5 - self.x0) * self.sx - 0.5],
                      [0.0, self.sy, (0.5 - self.y0) * self.sy - 0.5],
                      [0.0, 0.0, 1.0]])
        return A @ np.asarray(K_image, dtype=np.float64)

    def unscale_K(self, K_map: np.ndarray) -> np.ndarray:
        """(..., 3, 3) float64 image intrinsics from intrinsics ``K_map`` of the map grid (the
        inverse of :meth:`scale_K`: ``fx = fx' / sx``, ``cx = (cx' + 0.5) / sx - 0.5 + x0``)."""
        A_inv = np.array([[1.0 / self.sx, 0.0, 0.5 / self.sx - 0.5 + self.x0],
                          [0.0, 1.0 / self.sy, 0.5 / self.sy - 0.5 + self.y0],
                          [0.0, 0.0, 1.0]])
        return A_inv @ np.asarray(K_map, dtype=np.float64)


def resample_coords(x: np.ndarray, y: np.ndarray, image_hw: Sequence[int],
                    map_hw: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """docs/design.md section 1: where image point (x, y) reads a (h, w) map made for an (H, W)
    image.

    x, y: (...) float, image pixels. Returns (x', y'): (...) float64, map pixels (unclamped).
    """
    return GridMap.between(image_hw, map_hw).to_map(np.asarray(x, np.float64),
                                                      np.asarray(y, np.float64))


def bilinear_taps(xm: np.ndarray, ym: np.ndarray, h: int, w: int,
                  dtype=np.float32) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear taps with border clamping (replicate padding, docs/design.md section 1).

    xm, ym: (N,) float, map pixels (any value: clamped to [0, w-1] x [0, h-1]).
    Returns cells: (N, 4) intp flat indices ``row * w + col`` of the taps (x0y0, x1y0, x0y1,
    x1y1) and weights: (N, 4) ``dtype`` summing to 1. NaN coordinates give cell 0, weight 0.
    """
    xm = np.asarray(xm, dtype=np.float64).reshape(-1)
    ym = np.asarray(ym, dtype=np.float64).reshape(-1)
    bad = ~(np.isfinite(xm) & np.isfinite(ym))
    if bad.any():
        xm = np.where(bad, 0.0, xm)
        ym = np.where(bad, 0.0, ym)
    xc = np.clip(xm, 0.0, w - 1.0)
    yc = np.clip(ym, 0.0, h - 1.0)
    xf = np.floor(xc)
    yf = np.floor(yc)
    fx = (xc - xf).astype(dtype)
    fy = (yc - yf).astype(dtype)
    x0 = xf.astype(np.intp)
    y0 = yf.astype(np.intp)
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    r0, r1 = y0 * w, y1 * w
    cells = np.stack([r0 + x0, r0 + x1, r1 + x0, r1 + x1], axis=1)
    gx = 1 - fx
    gy = 1 - fy
    weights = np.stack([gx * gy, fx * gy, gx * fy, fx * fy], axis=1)
    if bad.any():
        weights[bad] = 0
    return cells, weights


def bilinear_sample(grid: np.ndarray, xm: np.ndarray, ym: np.ndarray) -> np.ndarray:
    """Sample a map bilinearly at map pixels with border clamping.

    grid: (h, w) or (h, w, C) float. xm, ym: (N,) float, map pixels.
    Returns (N,) or (N, C) float64.
    """
    grid = np.asarray(grid)
    h, w = grid.shape[:2]
    cells, weights = bilinear_taps(xm, ym, h, w, dtype=np.float64)
    flat = grid.reshape(h * w, -1).astype(np.float64, copy=False)
    out = np.einsum("nk,nkc->nc", weights, flat[cells])
    return out[:, 0] if grid.ndim == 2 else out


def sample_valid_depth(depth: np.ndarray, xm: np.ndarray,
                       ym: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear depth at map pixels; valid only where every tap with weight > 0 is valid.

    depth: (h, w) float, metres, z-depth; 0, negative, NaN, inf = invalid.
    xm, ym: (N,) float, pixels of the depth grid (clamped to its border).
    Returns depth (N,) float64 (0 where invalid) and valid (N,) bool.
    At integer coordinates this is the pixel's own value.
    """
    depth = np.asarray(depth)
    h, w = depth.shape
    cells, weights = bilinear_taps(xm, ym, h, w, dtype=np.float64)
    flat = depth.reshape(-1)
    taps = flat[cells].astype(np.float64)
    with np.errstate(invalid="ignore"):
        tap_ok = np.isfinite(taps) & (taps > 0)
    valid = np.all(tap_ok | (weights == 0), axis=1) & (weights.sum(axis=1) > 0)
    out = np.einsum("nk,nk->n", weights, np.where(tap_ok, taps, 0.0))
    return np.where(valid, out, 0.0), valid


def resample_to_image(grid: np.ndarray, grid_map: GridMap,
                      image_hw: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """A map read at every pixel of the image it was made from (section 1's rule through
    ``grid_map``, bilinear, border clamped, invalid values blended as they are, as
    ``cv2.resize`` does for a whole-image map).

    grid: (h, w) float map. grid_map: image pixels -> map pixels (:meth:`GridMap.between`,
    with a dump's crop). image_hw: (H, W).
    Returns values (H, W) float64 and covered (H, W) bool: the pixel lies on the map's
    footprint (``-0.5 <= x' <= w - 0.5``, same for y'), i.e. inside the crop the map was
    made from; pixels outside it were never predicted.
    """
    grid = np.asarray(grid)
    h, w = grid.shape[:2]
    H, W = int(image_hw[0]), int(image_hw[1])
    xm, ym = grid_map.to_map(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    covered = ((ym >= -0.5) & (ym <= h - 0.5))[:, None] & ((xm >= -0.5) & (xm <= w - 0.5))[None]
    X = np.broadcast_to(xm[None, :], (H, W)).reshape(-1)
    Y = np.broadcast_to(ym[:, None], (H, W)).reshape(-1)
    values = bilinear_sample(grid, X, Y).reshape(H, W)
    return values, covered
