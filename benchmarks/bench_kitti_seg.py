"""kitti-seg speed: lifting + scoring with a warm cache, against a plain per-view, per-point loop.

A generated KITTI-sized sequence: 1241 x 376 images (KITTI's P2 intrinsics), a street of
ground, facades and parked boxes, the camera driving 0.8 m a frame with sway and yaw, about
20,000 LiDAR points per frame projected into image_2, a 19-class palette "model" whose logits
come out at 1/8 of the image (47 x 155, float16 in the cache), window 10.

    python benchmarks/bench_kitti_seg.py [--frames 60] [--repeats 3] [--plain-points 3000]

Prints, in one run (medians over repeats, same process):
- target frames per second of lifting + scoring (``stats.seconds_lifting``: back-projection,
  projection into the window, visibility, bilinear sampling, fusion, argmax, confusion) and
  end to end (I/O of LiDAR, labels, depth and cached logits included), warm cache;
- the same for a plain loop over views and points (``tests/_seg_scenes.plain_fused_logits``)
  timed on ``--plain-points`` points of a few frames and scaled to a whole frame; and the ratio;
- side by side on the same in-memory window inputs (depth, poses, K, cached logit maps): the
  library's lifting (``kernels.parallel_lift``, as ``kitti-seg`` calls it, and the label
  argmax) against a plain vectorised numpy version of the protocol (``plain_vectorised``: a
  loop over the window's views, all points of the frame at once, float64), target frames per
  second of each (median over frames and repeats) and their ratio;
- that both give the same labels on the points the plain loop scored;
- peak traced memory (tracemalloc) of the warm run on a sequence of N frames and one of 3 N
  frames: it must not grow with the sequence length.
Threads: ``VLRC_EVAL_THREADS`` (default 2 here, the target machine's cores).
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
os.environ.setdefault("VLRC_EVAL_THREADS", "2")

from _seg_scenes import (Box, Plane, PERFECT_SIDECAR, calib_text, make_conv_model,  # noqa: E402
                         palette_image, plain_fused_logits, render, street_poses,
                         velodyne_from_pixels, write_png)
from vlrc_eval.models.onnx_model import DenseModel  # noqa: E402
from vlrc_eval.io.images import read_rgb  # noqa: E402
from vlrc_eval.kernels.threaded import tune_allocator  # noqa: E402
from vlrc_eval.protocols.kitti_seg import KittiSegConfig, KittiSegJob, run  # noqa: E402

H, W = 376, 1241
K = np.array([[718.856, 0.0, 607.1928], [0.0, 718.856, 185.2157], [0.0, 0.0, 1.0]])
POINTS = 20000
STRIDE = 8


def street() -> list:
    scene = [Plane((0, 1, 0), 1.65, 0), Plane((1, 0, 0), -7.0, 2), Plane((1, 0, 0), 7.0, 8),
             Plane((0, 0, 1), 200.0, 2), Plane((0, 1, 0), -12.0, 10)]
    for i in range(6):
        z = 6.0 + 17.0 * i
        side = -1 if i % 2 else 1
        scene.append(Box((side * 4.0 - 0.9, 0.1, z), (side * 4.0 + 0.9, 1.65, z + 4.0), 13))
    return scene


def make_sequence(root: Path, n: int) -> dict:
    rng = np.random.default_rng(0)
    seq = root / "kitti" / "sequences" / "00"
    poses = street_poses(n)
    root.mkdir(parents=True, exist_ok=True)
    depths = np.lib.format.open_memmap(root / "depth.npy", mode="w+", dtype=np.float32,
                                       shape=(n, H, W))
    scene = street()
    uvs = []
    for i, T in enumerate(poses):
        depth, labels = render(scene, T, K, (H, W))
        depths[i] = depth
        write_png(seq / "image_2" / f"{i:06d}.png", palette_image(labels))
        write_png(root / "labels" / "00" / f"{i:06d}.png", labels)
        valid = np.flatnonzero((depth.ravel() > 0) & (labels.ravel() != 10))
        pick = np.sort(rng.choice(valid, size=min(POINTS, valid.size), replace=False))
        uv = np.stack([pick % W, pick // W], axis=1)
        uvs.append(uv)
        (seq / "velodyne").mkdir(parents=True, exist_ok=True)
        velodyne_from_pixels(uv, depth, K).tofile(seq / "velodyne" / f"{i:06d}.bin")
    (seq / "calib.txt").write_text(calib_text(K_=K))
    (seq / "times.txt").write_text("".join(f"{0.1 * i:.6e}\n" for i in range(n)))
    pred = root / "pred"
    pred.mkdir()
    np.savez(pred / "00.npz", depth=depths, poses=poses, intrinsics=K)  # stored: memory-mapped
    del depths
    (root / "depth.npy").unlink()
    model = make_conv_model(root / "model.onnx", pool=STRIDE, sidecar=PERFECT_SIDECAR)
    return {"kitti": root / "kitti", "pred": pred, "labels": root / "labels", "model": model,
            "poses": poses, "uv": uvs}


def job(data: dict, cache: Path, frames: str | None = None) -> KittiSegJob:
    return KittiSegJob(kitti=data["kitti"], pred=data["pred"], model=data["model"],
                       labels=data["labels"], cache=cache,
                       config=KittiSegConfig(window=10, frames=frames))


def traced_peak(fn) -> tuple[float, object]:
    tracemalloc.start()
    tracemalloc.reset_peak()
    out = fn()
    peak = tracemalloc.get_traced_memory()[1] / 2 ** 20
    tracemalloc.stop()
    return peak, out


def plain_time(data: dict, cache_result, frames: list[int], n_points: int) -> tuple[float, float]:
    """Seconds per point of the plain loop, and the fraction of points whose label agrees."""
    from vlrc_eval.io.dumps import PredictionDump

    dump = PredictionDump.open(data["pred"] / "00.npz")
    model = DenseModel.open(data["model"])
    n = len(dump)
    rng = np.random.default_rng(1)
    seconds, agree, total = 0.0, 0, 0
    for t in frames:
        lo = min(max(t - 5, 0), n - 10)
        window = range(lo, lo + 10)
        depths = {s: dump.depth(s) for s in window}
        maps = {}
        for s in window:
            rgb = read_rgb(data["kitti"] / "sequences" / "00" / "image_2" / f"{s:06d}.png")
            maps[s] = model.run(rgb).transpose(1, 2, 0).astype(np.float16).astype(np.float32)
        dl = [depths.get(s) for s in range(n)]
        ml = [maps.get(s) for s in range(n)]
        uv = data["uv"][t]
        pick = rng.choice(len(uv), size=min(n_points, len(uv)), replace=False)
        t0 = time.perf_counter()
        inv_poses = [np.linalg.inv(T) for T in dump.poses]  # once, outside the loops
        labels = [int(np.argmax(plain_fused_logits(int(uv[i, 0]), int(uv[i, 1]), t, dl,
                                                    dump.poses, dump.intrinsics, ml, (H, W),
                                                    inv_poses=inv_poses)[0]))
                  for i in pick]
        seconds += time.perf_counter() - t0
        fast = cache_result[t]
        agree += int(np.sum(fast[pick] == np.array(labels)))
        total += len(pick)
    return seconds / total, agree / total


def plain_vectorised(uv: np.ndarray, t: int, depths: list, poses: np.ndarray, Ks: np.ndarray,
                     maps: list, image_hw: tuple[int, int]) -> np.ndarray:
    """The protocol written plainly with numpy (mean-logits, bounds visibility): back-project
    the target's pixels, then for each window view project all points at once, test the
    bounds, sample the view's logit map bilinearly (half-pixel rule, border clamp) and add.
    uv: (N, 2) int pixels of frame t; depths, maps: per window frame (t's index is ``t``).
    Returns (N,) labels."""
    H, W = image_hw
    u, v = uv[:, 0].astype(np.float64), uv[:, 1].astype(np.float64)
    d = depths[t][uv[:, 1], uv[:, 0]].astype(np.float64)
    valid = np.isfinite(d) & (d > 0)
    K = Ks[t]
    cam = np.stack([(u - K[0, 2]) / K[0, 0] * d, (v - K[1, 2]) / K[1, 1] * d, d], axis=1)
    world = cam @ poses[t][:3, :3].T + poses[t][:3, 3]
    total = np.zeros((len(uv), maps[0].shape[2]))
    count = np.zeros(len(uv))
    for s, (T, Ks_, fmap) in enumerate(zip(poses, Ks, maps)):
        if s == t:
            x, y, m = u, v, np.ones(len(uv), bool)
        else:
            Tinv = np.linalg.inv(T)
            pc = world @ Tinv[:3, :3].T + Tinv[:3, 3]
            with np.errstate(divide="ignore", invalid="ignore"):
                x = Ks_[0, 0] * pc[:, 0] / pc[:, 2] + Ks_[0, 2]
                y = Ks_[1, 1] * pc[:, 1] / pc[:, 2] + Ks_[1, 2]
                m = valid & (pc[:, 2] > 0) & (x >= 0) & (x <= W - 1) & (y >= 0) & (y <= H - 1)
        h, w = fmap.shape[:2]
        xm = np.clip((np.where(m, x, 0) + 0.5) * w / W - 0.5, 0, w - 1)
        ym = np.clip((np.where(m, y, 0) + 0.5) * h / H - 0.5, 0, h - 1)
        x0, y0 = np.floor(xm).astype(int), np.floor(ym).astype(int)
        x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
        ax, ay = (xm - x0)[:, None], (ym - y0)[:, None]
        sample = ((1 - ax) * (1 - ay) * fmap[y0, x0] + ax * (1 - ay) * fmap[y0, x1]
                  + (1 - ax) * ay * fmap[y1, x0] + ax * ay * fmap[y1, x1])
        total += np.where(m[:, None], sample, 0.0)
        count += m
    return np.argmax(total / count[:, None], axis=1)


def side_by_side(data: dict, cache: Path, frames: list[int], repeats: int) -> dict:
    """Frames per second of the library's lifting and of ``plain_vectorised`` on the same
    in-memory inputs of ``frames``, and their label agreement."""
    from vlrc_eval.cityscapes import CLASSES
    from vlrc_eval.geometry.lifting import FeatureMap, ViewGeometry, window_range
    from vlrc_eval.io.dumps import PredictionDump
    from vlrc_eval.models.cache import OutputCache
    from vlrc_eval.models.scoring import ClassScorer
    from vlrc_eval.kernels.threaded import parallel_lift

    dump = PredictionDump.open(data["pred"] / "00.npz")
    scorer = ClassScorer(DenseModel.open(data["model"]), CLASSES, OutputCache(cache / "outputs"))
    image = data["kitti"] / "sequences" / "00" / "image_2"
    lib, plain, agree, total = [], [], 0, 0
    for t in frames:
        lo, hi = window_range(t, len(dump), 10)
        depths = [np.asarray(dump.depth(s)) for s in range(lo, hi)]
        maps = [np.asarray(scorer.scores(image / f"{s:06d}.png"), np.float32)
                for s in range(lo, hi)]
        views = [ViewGeometry(dump.poses[s], dump.intrinsics[s], depths[s - lo], (H, W))
                 for s in range(lo, hi)]
        feats = [FeatureMap.from_dense(m, (H, W)) for m in maps]
        uv = data["uv"][t]
        for _ in range(repeats):
            t0 = time.perf_counter()
            fast = parallel_lift(uv, t - lo, views, feats).labels
            lib.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            ref = plain_vectorised(uv, t - lo, depths, dump.poses[lo:hi], dump.intrinsics[lo:hi],
                                   maps, (H, W))
            plain.append(time.perf_counter() - t0)
        agree += int(np.sum(fast == ref))
        total += len(uv)
    return {"library_fps": 1.0 / statistics.median(lib),
            "plain_fps": 1.0 / statistics.median(plain), "agree": agree / total}


def fast_labels(data: dict, cache: Path, frames: list[int]) -> dict:
    """Per-point labels of the fast path for some targets (via the library's own lifting)."""
    from vlrc_eval.geometry.lifting import FeatureMap, ViewGeometry, lift_window, window_range
    from vlrc_eval.io.dumps import PredictionDump
    from vlrc_eval.models.cache import OutputCache
    from vlrc_eval.models.scoring import ClassScorer
    from vlrc_eval.kernels.threaded import threaded_rows_sum
    from vlrc_eval.cityscapes import CLASSES

    dump = PredictionDump.open(data["pred"] / "00.npz")
    scorer = ClassScorer(DenseModel.open(data["model"]), CLASSES, OutputCache(cache / "outputs"))
    out = {}
    for t in frames:
        lo, hi = window_range(t, len(dump), 10)
        views = [ViewGeometry(dump.poses[s], dump.intrinsics[s], dump.depth(s), (H, W))
                 for s in range(lo, hi)]
        feats = [FeatureMap.from_dense(scorer.scores(data["kitti"] / "sequences" / "00" /
                                                     "image_2" / f"{s:06d}.png"), (H, W))
                 for s in range(lo, hi)]
        out[t] = lift_window(data["uv"][t], t - lo, views, feats, rows_sum=threaded_rows_sum).labels
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--plain-points", type=int, default=3000)
    args = ap.parse_args()
    tune_allocator()  # what the kitti-seg command does once per process
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        data = make_sequence(tmp / "seq", args.frames * 3)
        print(f"generated {args.frames * 3} frames of {W}x{H} in {time.perf_counter() - t0:.1f} s"
              f" ({POINTS} LiDAR points a frame, logits at 1/{STRIDE})")
        cache = tmp / "cache"
        cold = run(job(data, cache))
        print(f"cold run: {cold.stats['model_runs']} model runs, "
              f"{cold.stats['seconds_total']:.1f} s; mIoU {cold.metrics['miou']:.4f}")
        frames = f"0:{args.frames}"
        lift, cpu, total = [], [], []
        for _ in range(args.repeats):
            r = run(job(data, cache, frames))
            assert r.stats["model_runs"] == 0
            lift.append(r.stats["seconds_lifting"] / r.stats["n_frames"])
            cpu.append(r.stats["cpu_seconds_lifting"] / r.stats["n_frames"])
            total.append(r.stats["seconds_total"] / r.stats["n_frames"])
        pts = r.stats["n_points"] / r.stats["n_frames"]
        fast_fps, e2e_fps = 1.0 / statistics.median(lift), 1.0 / statistics.median(total)
        cpu_fps, best_fps = 1.0 / statistics.median(cpu), 1.0 / min(lift)
        check = [3, args.frames // 2, args.frames - 2]
        per_point, agree = plain_time(data, fast_labels(data, cache, check), check,
                                      args.plain_points // len(check))
        plain_fps = 1.0 / (per_point * pts)
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        print(f"points per target frame: {pts:.0f}; threads: {os.environ['VLRC_EVAL_THREADS']}; "
              f"cores: {os.cpu_count()}; load average at the start: {load:.1f}")
        print(f"lifting + scoring (warm cache): {fast_fps:8.1f} target frames/s (median wall; "
              f"best repeat {best_fps:.1f}; per CPU-second {cpu_fps:.1f})")
        print(f"end to end (warm cache, I/O):   {e2e_fps:8.1f} target frames/s")
        print(f"plain per-view per-point loop:  {plain_fps:8.4f} target frames/s "
              f"({per_point * 1e6:.0f} us a point)")
        print(f"ratio lifting+scoring / plain:  {fast_fps / plain_fps:8.0f} x; labels agree on "
              f"{100 * agree:.2f} % of {args.plain_points} checked points")
        sbs = side_by_side(data, cache, check, args.repeats)
        print(f"same inputs in memory, lifting + argmax: library {sbs['library_fps']:8.1f} "
              f"target frames/s; plain vectorised numpy (per-view loop, all points) "
              f"{sbs['plain_fps']:8.1f}; ratio {sbs['library_fps'] / sbs['plain_fps']:.2f} x; "
              f"labels agree on {100 * sbs['agree']:.3f} % of the points")
        short, _ = traced_peak(lambda: run(job(data, cache, f"0:{args.frames}")))
        whole_data = dict(data)
        long_, _ = traced_peak(lambda: run(job(whole_data, cache)))
        print(f"peak traced memory, warm run: {short:.0f} MiB for {args.frames} frames, "
              f"{long_:.0f} MiB for {args.frames * 3} frames (dump "
              f"{(data['pred'] / '00.npz').stat().st_size / 2 ** 20:.0f} MiB, memory-mapped)")


if __name__ == "__main__":
    main()
