"""Warping target pixels into a source view with predicted depth, pose and intrinsics. Numpy only.

For a pixel p of the target frame t (pixels of t's depth grid), with predicted z-depth D_t(p)::

    X_t = D_t(p) K_t^-1 [u v 1]          (camera t, OpenCV axes)
    X_s = T_s_t X_t,  T_s_t = T_world_cam[s]^-1 T_world_cam[t]
    p_s = pi(K_s X_s)                     (pixels of s's depth grid), z_s = X_s.z

This is monodepth2's view synthesis (``BackprojectDepth`` / ``Project3D``) written for
camera-to-world poses; sampling the source at p_s follows docs/design.md section 1 (bilinear, border
clamp), done by the callers through :mod:`vlrc_eval.geometry.pinhole`.

Convention: OpenCV camera axes (+x right, +y down, +z forward); ``T_world_cam`` camera-to-world;
depth is z-depth; K in pixels of the depth grid, pixel centres at integer coordinates.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import check_shape
from .pinhole import GridMap, project, unproject
from .transforms import invert_se3, transform_points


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

    xd, yd: (Hg, Wg) float64, pixels of the depth grid (integers, rows/columns 0, stride, ...);
    from :meth:`of`, read-only broadcast views of one row (x) or column (y).
    x, y: (Hg, Wg) float64, the same points in pixels of the target's image (docs/design.md section
    1,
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
        shape = (ys.size, xs.size)
        x, y = to_depth.to_image(xs, ys)  # per column / row, broadcast (read-only views)
        return cls(xd=np.broadcast_to(xs, shape), yd=np.broadcast_to(ys[:, None], shape),
                   x=np.broadcast_to(x, shape), y=np.broadcast_to(y[:, None], shape),
                   stride=stride)

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.xd.shape)

    def take(self, depth: np.ndarray) -> np.ndarray:
        """(Hg, Wg) float64: ``depth`` (Hd, Wd) read at the grid's pixels (exact, no resampling)."""
        return np.asarray(depth, dtype=np.float64)[::self.stride, ::self.stride]


def in_image(u: np.ndarray, v: np.ndarray, z: np.ndarray, image_hw: tuple[int, int],
             tol: float = 1e-6) -> np.ndarray:
    """(...) bool: z > 0 and ``0 <= u <= W - 1``, ``0 <= v <= H - 1`` (docs/design.md section 5
    step 4),
    the bounds widened by ``tol`` pixels so that rounding (an identity warp lands on the border
    pixels up to ~1e-13) does not drop border pixels.

    u, v: (...) float64, image pixels. z: (...) float64, metres. image_hw: (H, W).
    """
    H, W = image_hw
    with np.errstate(invalid="ignore"):
        return ((z > 0) & (u >= -tol) & (u <= W - 1 + tol) & (v >= -tol)
                & (v <= H - 1 + tol))
