"""``scannet-seg --mode scene`` at ScanNet size: OpenScene's 2D fusion of every chosen frame
onto every vertex, the compiled kernel (kernels/fusion_kernel.py, running sums and counts)
against the plain vectorised numpy reimplementation (geometry/fusion.py ``fuse_frames``:
``map_vertices`` + ``sample_map`` per frame), in the same run, on the same arrays.

A box room of ``--vertices`` mesh vertices (150k, a ScanNet scene's size), ``--frames``
cameras (100: every 20th of 2,000 frames, OpenScene's sampling) with 640x480 depth splatted
from the vertices, and a (``--map-h``, ``--map-w``, ``--channels``) dense map per frame. Both
give the same counts and sums (checked). Frames/s are medians of ``--repeat`` runs (network
time excluded: the maps are given). Memory: the kernel's peak RSS in a fresh process at
``--frames`` and at ``--frames / 4`` frames (flat: the sums do not grow with the frames).

    python benchmarks/bench_scannet_seg.py [--vertices 150000] [--frames 100] [--repeat 3]
                                           [--channels 64] [--threads N]
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

H, W = 480, 640
K = np.array([[577.870605, 0, 319.5], [0, 577.870605, 239.5], [0, 0, 1.0]])  # ScanNet depth


def look_at(eye, target):
    f = np.asarray(target, float) - eye
    f /= np.linalg.norm(f)
    r = np.cross(f, [0, 0, 1.0])
    r /= np.linalg.norm(r)
    T = np.eye(4)
    T[:3, :3] = np.stack([r, np.cross(f, r), f], axis=1)
    T[:3, 3] = eye
    return T


def make_scene(n_vertices: int, n_frames: int, channels: int, map_hw, seed: int = 0):
    """Vertices on the floor and walls of a 6 x 5 x 3 m room; cameras on a loop inside; depth
    splatted 2 x 2 from the vertices (nearest wins); random dense maps (float32)."""
    rng = np.random.default_rng(seed)
    faces = []
    for axis, value in ((2, 0.0), (2, 3.0), (0, 0.0), (0, 6.0), (1, 0.0), (1, 5.0)):
        p = rng.uniform([0, 0, 0], [6, 5, 3], (n_vertices // 6, 3))
        p[:, axis] = value
        faces.append(p)
    xyz = np.concatenate(faces)
    # a mesh's vertex order is spatially coherent (ScanNet's meshes come from a voxel grid,
    # marching cubes block by block): vertices sorted by their 10 cm voxel, z-order of blocks
    cell = np.floor(xyz / 0.1).astype(np.int64)
    xyz = xyz[np.lexsort((cell[:, 0], cell[:, 1], cell[:, 2]))]
    frames = []
    for k in range(n_frames):
        a = 2 * np.pi * k / n_frames
        eye = np.array([3 + 1.5 * np.cos(a), 2.5 + 1.2 * np.sin(a), 1.5])
        T = look_at(eye, [3 + 2.5 * np.cos(a + 1.2), 2.5 + 2.0 * np.sin(a + 1.2), 1.0])
        p = (xyz - T[:3, 3]) @ T[:3, :3]
        z = p[:, 2]
        ok = z > 0.1
        u = np.floor(p[ok, 0] * K[0, 0] / z[ok] + K[0, 2]).astype(int)
        v = np.floor(p[ok, 1] * K[1, 1] / z[ok] + K[1, 2]).astype(int)
        depth = np.full((H, W), np.inf)
        for du in (0, 1):
            for dv in (0, 1):
                uu, vv = u + du, v + dv
                m = (uu >= 0) & (uu < W) & (vv >= 0) & (vv < H)
                np.minimum.at(depth, (vv[m], uu[m]), z[ok][m])
        depth[~np.isfinite(depth)] = 0
        fm = rng.normal(size=(map_hw[0], map_hw[1], channels)).astype(np.float32)
        frames.append((T, K, depth.astype(np.float32), fm))
    return xyz, frames


def run_kernel(xyz, frames, threads):
    from vlrc_eval.kernels.fusion_kernel import fuse_frame

    C = frames[0][3].shape[2]
    sums = np.zeros((len(xyz), C), np.float32)
    counts = np.zeros(len(xyz), np.int64)
    zmin = np.full(len(xyz), np.inf)
    for T, K_, depth, fm in frames:
        fuse_frame(xyz, T, K_, depth, fm, sums, counts, zmin, threads=threads)
    return sums, counts


def memory_worker(args) -> None:
    """One fresh process: build the scene frame by frame (no list of frames kept), fuse, print
    the peak RSS (MiB)."""
    from _memory import peak_rss_mib

    from vlrc_eval.kernels.fusion_kernel import fuse_frame

    xyz, first = make_scene(args.vertices, 1, args.channels, (args.map_h, args.map_w))
    sums = np.zeros((len(xyz), args.channels), np.float32)
    counts = np.zeros(len(xyz), np.int64)
    zmin = np.full(len(xyz), np.inf)
    base = peak_rss_mib()
    for k in range(args.frames):  # each frame made and dropped: memory is the kernel's
        _, fr = make_scene(args.vertices, 1, args.channels, (args.map_h, args.map_w), seed=k)
        T, K_, depth, fm = fr[0]
        fuse_frame(xyz, T, K_, depth, fm, sums, counts, zmin, threads=args.threads)
    print(json.dumps({"frames": args.frames, "peak_rss_mib": peak_rss_mib(),
                      "after_setup_mib": base}))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vertices", type=int, default=150_000)
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--channels", type=int, default=64)
    parser.add_argument("--map-h", type=int, default=120)
    parser.add_argument("--map-w", type=int, default=160)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--memory-worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.memory_worker:
        memory_worker(args)
        return 0
    from vlrc_eval.geometry.fusion import fuse_frames
    from vlrc_eval.kernels.threaded import thread_count

    threads = args.threads or thread_count()
    print(f"load average at start: {open('/proc/loadavg').read().split()[0]}")
    print(f"{args.vertices} vertices, {args.frames} frames of {W}x{H} depth, maps "
          f"{args.map_w}x{args.map_h}x{args.channels}, kernel threads {threads}")
    xyz, frames = make_scene(args.vertices, args.frames, args.channels,
                             (args.map_h, args.map_w))
    run_kernel(xyz, frames[:1], threads)  # compile (or load numba's cache)
    t_kernel, t_one, t_ref = [], [], []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        sums, counts = run_kernel(xyz, frames, threads)
        t_kernel.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        run_kernel(xyz, frames, 1)
        t_one.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        ref_sums, ref_counts, _ = fuse_frames(xyz, frames)
        t_ref.append(time.perf_counter() - t0)
    assert np.array_equal(counts, ref_counts), "counts differ from the numpy reference"
    assert np.allclose(sums, ref_sums, rtol=1e-5, atol=1e-5), "sums differ"
    seen = float((counts > 0).mean())
    k, r, k1 = statistics.median(t_kernel), statistics.median(t_ref), statistics.median(t_one)
    print(f"vertices seen by >= 1 frame: {seen:.3f}; mean views per seen vertex "
          f"{counts[counts > 0].mean():.1f}")
    print(f"kernel, {threads} threads: {args.frames / k:8.1f} frames/s (median {k:.3f} s), "
          f"{r / k:.1f}x numpy")
    print(f"kernel, 1 thread  : {args.frames / k1:8.1f} frames/s (median {k1:.3f} s), "
          f"{r / k1:.1f}x numpy")
    print(f"numpy reference   : {args.frames / r:8.1f} frames/s (median {r:.3f} s)")
    rss = []
    for n in (max(1, args.frames // 4), args.frames):
        out = subprocess.run([sys.executable, __file__, "--memory-worker", "--frames", str(n),
                              "--vertices", str(args.vertices), "--channels",
                              str(args.channels), "--map-h", str(args.map_h), "--map-w",
                              str(args.map_w), "--threads", str(threads)],
                             check=True, capture_output=True, text=True)
        rss.append(json.loads(out.stdout.strip().splitlines()[-1]))
    for row in rss:
        print(f"peak RSS at {row['frames']:4d} frames: {row['peak_rss_mib']:.0f} MiB")
    print(f"peak RSS growth {rss[0]['frames']} -> {rss[1]['frames']} frames: "
          f"{rss[1]['peak_rss_mib'] - rss[0]['peak_rss_mib']:+.1f} MiB")
    print(f"load average at end: {open('/proc/loadavg').read().split()[0]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
