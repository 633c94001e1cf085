"""OpenScene's 2D-3D fusion of one frame into per-vertex sums and counts, compiled (numba):
``geometry.fusion.map_vertices`` + ``sample_map`` + the running sum of ``fuse_frames``, in one
pass over the vertices (docs/scannet-seg.md "Scene mode").

Arrays in, arrays out: the caller keeps ``sums`` (N, C) float32, ``counts`` (N,) int64 and
``zmin`` (N,) float64 and hands them to every frame in turn, so memory stays flat in the number
of frames (no (N, frames) visibility matrix, no stacked maps). Vertices are independent: numba's
threads (``prange``) take chunks of them and the result does not depend on who took what. The
float operations are the reference's, in its order (projection in float64 summed
``((r0 x + r1 y) + r2 z) + t``, round half to even, the four bilinear taps in float32 summed
left to right, then added to the running sum), so the sums equal ``fuse_frames``' bit for bit
on the same machine.

numba is imported (and the kernel compiled, or read from numba's cache) on the first call.
"""
from __future__ import annotations

import threading
from functools import lru_cache

import numpy as np

_LOCK = threading.Lock()
CHUNK = 4096


def _fuse(xyz, T, fx, fy, cx, cy, depth, cut, ratio, taps, fh, fw, table, sums, counts,
          zmin):  # pragma: no cover (compiled)
    n = xyz.shape[0]
    H, W = depth.shape
    C = table.shape[1]
    sx, sy, bx, by = taps[0], taps[1], taps[2], taps[3]
    one = np.float32(1.0)
    zero = np.float32(0.0)
    fw_max = np.float32(fw - 1)
    fh_max = np.float32(fh - 1)
    positive = fx > 0 and fy > 0
    # the pose in locals: the loop writes sums, so the compiler could not keep T in registers
    t00, t01, t02, t03 = T[0, 0], T[0, 1], T[0, 2], T[0, 3]
    t10, t11, t12, t13 = T[1, 0], T[1, 1], T[1, 2], T[1, 3]
    t20, t21, t22, t23 = T[2, 0], T[2, 1], T[2, 2], T[2, 3]
    lo_x, hi_x = (cut - 1.0 - cx), (W - cut + 1.0 - cx)
    lo_y, hi_y = (cut - 1.0 - cy), (H - cut + 1.0 - cy)
    n_chunks = (n + CHUNK - 1) // CHUNK
    for k in _prange(n_chunks):
        for i in range(k * CHUNK, min(n, (k + 1) * CHUNK)):
            x, y, zw = xyz[i, 0], xyz[i, 1], xyz[i, 2]
            px = ((t00 * x + t01 * y) + t02 * zw) + t03
            py = ((t10 * x + t11 * y) + t12 * zw) + t13
            z = ((t20 * x + t21 * y) + t22 * zw) + t23
            if not z > 0:
                continue
            # a conservative frustum test without division (a pixel of margin: the exact test
            # follows), so most vertices outside the image cost no division
            if positive:
                lx = px * fx
                if lx < lo_x * z or lx > hi_x * z:
                    continue
                ly = py * fy
                if ly < lo_y * z or ly > hi_y * z:
                    continue
            uf = px * fx / z + cx
            vf = py * fy / z + cy
            if not (np.isfinite(uf) and np.isfinite(vf)):
                continue
            uf = np.rint(uf)
            vf = np.rint(vf)
            if uf < cut or vf < cut or uf >= W - cut or vf >= H - cut:
                continue
            u = np.int64(uf)
            v = np.int64(vf)
            d = np.float64(depth[v, u])
            if not (d > 0 and abs(d - z) <= ratio * d):
                continue
            xm = min(max(np.float32(u) * sx + bx, zero), fw_max)
            ym = min(max(np.float32(v) * sy + by, zero), fh_max)
            x0 = np.int64(xm)
            y0 = np.int64(ym)
            ax = xm - np.float32(x0)
            ay = ym - np.float32(y0)
            x1 = min(x0 + 1, fw - 1)
            y1 = min(y0 + 1, fh - 1)
            w0 = (one - ax) * (one - ay)
            w1 = ax * (one - ay)
            w2 = (one - ax) * ay
            w3 = ax * ay
            r0 = y0 * fw + x0
            r1 = y0 * fw + x1
            r2 = y1 * fw + x0
            r3 = y1 * fw + x1
            t0 = table[r0]  # row views: the channel loop compiles to vector instructions
            t1 = table[r1]
            t2 = table[r2]
            t3 = table[r3]
            out = sums[i]
            for c in range(C):
                s = w0 * t0[c] + w1 * t1[c]
                s = s + w2 * t2[c]
                s = s + w3 * t3[c]
                out[c] += s
            counts[i] += 1
            if z < zmin[i]:
                zmin[i] = z


@lru_cache(maxsize=1)
def _compiled():
    import os

    from .numba_runtime import load_numba

    numba = load_numba()

    global _prange
    if "NUMBA_THREADING_LAYER_PRIORITY" not in os.environ:  # as lift_kernel: OpenMP first
        numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]
    _prange = numba.prange
    return numba.njit(parallel=True, cache=True, boundscheck=False,
                      error_model="numpy")(_fuse)


_prange = range  # replaced by numba.prange before the kernel compiles


def fuse_frame(xyz: np.ndarray, T_world_cam: np.ndarray, K: np.ndarray, depth: np.ndarray,
               feature_map: np.ndarray, sums: np.ndarray, counts: np.ndarray,
               zmin: np.ndarray, cut_bound: int = 10, ratio: float = 0.25,
               threads: int | None = None) -> None:
    """Add one frame to the running fusion (in place).

    xyz: (N, 3) float64 metres, world frame. T_world_cam: (4, 4) float64.
    K: (3, 3) float64 pixels of the depth grid. depth: (H, W) float32 metres (0, NaN = none).
    feature_map: (h, w, C) float32 the frame's dense map, made for the image the depth grid
    stretches over (read by docs/design.md section 1).
    sums: (N, C) float32, counts: (N,) int64, zmin: (N,) float64 metres (inf to start).
    threads: numba threads (default ``kernels.threaded.thread_count()``).
    """
    from ..geometry.fusion import map_taps
    from .numba_runtime import run_on_threads
    from .threaded import thread_count

    xyz = np.ascontiguousarray(xyz, np.float64)
    fm = np.asarray(feature_map, np.float32)
    h, w, C = fm.shape
    table = np.ascontiguousarray(fm.reshape(h * w, C))
    depth = np.ascontiguousarray(depth, np.float32)
    if sums.shape != (len(xyz), C) or sums.dtype != np.float32 or counts.shape != (len(xyz),) \
            or zmin.shape != (len(xyz),):
        from ..errors import ShapeError

        raise ShapeError(expected=f"running sums ({len(xyz)}, {C}) float32 and counts / zmin "
                         f"({len(xyz)},)", found=f"sums {sums.shape} {sums.dtype}, counts "
                         f"{counts.shape}, zmin {zmin.shape}: they do not fit",
                         fix="start the sums with zeros of the vertices and the map's channels")
    T = np.ascontiguousarray(np.linalg.inv(np.asarray(T_world_cam, np.float64)))
    kernel = _compiled()
    args = (xyz, T, float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), depth,
            int(cut_bound), float(ratio), map_taps((h, w), depth.shape), h, w, table, sums,
            counts, zmin)
    with _LOCK:
        run_on_threads(threads or thread_count(), kernel, args)
