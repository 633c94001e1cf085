"""OpenScene's 2D-3D fusion, the plain numpy reference (docs/scannet-seg.md "Scene mode").

OpenScene (pengsongyou/openscene, ``scripts/feature_fusion/fusion_util.py``,
``PointCloudToImageMapper.compute_mapping``) maps every scene vertex into a frame: the vertex
is moved into the camera with ``inv(T_world_cam)``, projected with ``fx, fy, cx, cy`` (no skew),
the pixel rounded (numpy's round half to even), kept when it lies inside the image less a
border of ``cut_bound`` pixels and ``|depth(px) - z| <= ratio * depth(px)``. The fused feature
of a vertex is the mean of the features of every frame that keeps it. Here a pixel with no
depth (0, NaN) and a vertex behind the camera are never kept (OpenScene's depth test drops them
too, except the degenerate ``z = depth = 0``).

``kernels/fusion_kernel.py`` runs the same steps compiled; this module is its reference and is
used as is for the window mode's visible vertices. Numpy only.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import check_shape


@dataclass(frozen=True)
class FrameMapping:
    """The vertices one frame keeps.

    u, v: (N,) int64 pixel column / row on the depth grid (meaningful where ``keep``).
    z: (N,) float64 metres, the vertex's depth in the frame's camera.
    keep: (N,) bool, inside the grid less the border and passing the depth test.
    """

    u: np.ndarray
    v: np.ndarray
    z: np.ndarray
    keep: np.ndarray


def camera_points(xyz: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    """(N, 3) float64 metres in the camera of ``T_world_cam`` (4, 4): ``inv(T) [x y z 1]``,
    each coordinate summed ``((r0 x + r1 y) + r2 z) + t`` (the kernel's order)."""
    xyz = np.asarray(xyz, np.float64)
    T = np.linalg.inv(np.asarray(T_world_cam, np.float64))
    out = np.empty_like(xyz)
    for i in range(3):
        out[:, i] = ((T[i, 0] * xyz[:, 0] + T[i, 1] * xyz[:, 1]) + T[i, 2] * xyz[:, 2]) + T[i, 3]
    return out


def map_vertices(xyz: np.ndarray, T_world_cam: np.ndarray, K: np.ndarray, depth: np.ndarray,
                 cut_bound: int = 10, ratio: float = 0.25) -> FrameMapping:
    """OpenScene's mapping of N vertices into one frame.

    xyz: (N, 3) float, metres, world frame of ``T_world_cam``.
    T_world_cam: (4, 4) float64 camera-to-world.
    K: (3, 3) float64 pixels of the depth grid (fx, fy, cx, cy are read; skew is not).
    depth: (H, W) float32 metres, z-depth; 0, NaN = no value.
    cut_bound: border in pixels never used; ratio: the depth test's relative tolerance.
    """
    check_shape(np.asarray(xyz), ("N", 3), "vertices")
    depth = np.asarray(depth)
    H, W = depth.shape
    p = camera_points(xyz, T_world_cam)
    z = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uf = p[:, 0] * K[0, 0] / z + K[0, 2]
        vf = p[:, 1] * K[1, 1] / z + K[1, 2]
    front = z > 0
    inside = front & np.isfinite(uf) & np.isfinite(vf)
    u = np.zeros(len(z), np.int64)
    v = np.zeros(len(z), np.int64)
    u[inside] = np.round(uf[inside]).astype(np.int64)
    v[inside] = np.round(vf[inside]).astype(np.int64)
    inside &= (u >= cut_bound) & (v >= cut_bound) & (u < W - cut_bound) & (v < H - cut_bound)
    d = np.zeros(len(z), np.float64)
    d[inside] = depth[v[inside], u[inside]]
    with np.errstate(invalid="ignore"):
        keep = inside & (d > 0) & (np.abs(d - z) <= ratio * d)
    return FrameMapping(u=u, v=v, z=z, keep=keep)


def map_taps(map_hw: tuple[int, int], grid_hw: tuple[int, int]) -> np.ndarray:
    """(4,) float32 ``sx, sy, bx, by``: a pixel (u, v) of a grid of size ``grid_hw`` reads a
    map of size ``map_hw`` made for the same image at ``x' = u sx + bx``, ``y' = v sy + by``
    (docs/design.md section 1: ``x' = (u + 0.5) w / W - 0.5``)."""
    (h, w), (H, W) = map_hw, grid_hw
    sx, sy = np.float32(w / W), np.float32(h / H)
    return np.array([sx, sy, np.float32(0.5) * sx - np.float32(0.5),
                     np.float32(0.5) * sy - np.float32(0.5)], np.float32)


def sample_map(feature_map: np.ndarray, u: np.ndarray, v: np.ndarray,
               grid_hw: tuple[int, int]) -> np.ndarray:
    """(M, C) float32 the map (h, w, C) read bilinearly (docs/design.md section 1, clamped to
    the border) at integer pixels u, v (M,) of a grid of size ``grid_hw``; float32 throughout,
    the kernel's operations."""
    fm = np.asarray(feature_map, np.float32)
    h, w = fm.shape[:2]
    sx, sy, bx, by = map_taps((h, w), grid_hw)
    xm = np.clip(u.astype(np.float32) * sx + bx, np.float32(0), np.float32(w - 1))
    ym = np.clip(v.astype(np.float32) * sy + by, np.float32(0), np.float32(h - 1))
    x0 = xm.astype(np.int64)
    y0 = ym.astype(np.int64)
    ax = (xm - x0.astype(np.float32))[:, None]
    ay = (ym - y0.astype(np.float32))[:, None]
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    one = np.float32(1)
    return ((one - ax) * (one - ay) * fm[y0, x0] + ax * (one - ay) * fm[y0, x1]
            + (one - ax) * ay * fm[y1, x0] + ax * ay * fm[y1, x1]).astype(np.float32)


def fuse_frames(xyz: np.ndarray, frames, cut_bound: int = 10, ratio: float = 0.25
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mean feature of every vertex over the frames that keep it.

    frames: iterable of (T_world_cam (4, 4), K (3, 3), depth (H, W), feature_map (h, w, C)).
    Returns sums (N, C) float32, counts (N,) int64 frames that kept each vertex, and zmin
    (N,) float64 metres, the nearest camera depth among them (inf where none)."""
    n = len(xyz)
    sums = None
    counts = np.zeros(n, np.int64)
    zmin = np.full(n, np.inf)
    for T, K, depth, fm in frames:
        m = map_vertices(xyz, T, K, depth, cut_bound, ratio)
        if sums is None:
            sums = np.zeros((n, fm.shape[2]), np.float32)
        k = m.keep
        sums[k] += sample_map(fm, m.u[k], m.v[k], depth.shape)
        counts[k] += 1
        zmin[k] = np.minimum(zmin[k], m.z[k])
    return (np.zeros((n, 0), np.float32) if sums is None else sums), counts, zmin
