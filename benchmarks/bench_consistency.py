"""Consistency scoring speed and memory on KITTI-sized pairs: images and depth at 376 x 1241,
64-dim features at a quarter of that (the issue's setting), side by side in one process:

- ``reference``: today's implementation before it was made faster, frozen in
  ``benchmarks/_consistency_reference.py`` (the scores must equal it to 1e-6);
- ``library``: ``metrics.consistency`` as ``vlrc-eval consistency`` calls it (the sparse
  gather-and-weight kernel and OpenCV's box filter of ``kernels.threaded``);
- ``plain``: a straightforward OpenCV + scikit-image version (``cv2.remap`` for the warped image
  and features, ``cv2.resize`` for the target's features, skimage's SSIM; its bilinear weights
  are quantised to 1/32 pixel, so it agrees to ~1e-4 only).

    python benchmarks/bench_consistency.py [--pairs 3] [--repeats 3] [--dim 64]

Prints seconds per pair (median over repeats) for the feature score alone and with the
photometric score, adjacent pairs (one source per target) and the default window (one target
against its 9 sources, per pair), the full-sequence time of a 4,541-frame sequence with the
default window, and the peak traced memory of one pair with CLIP-like features (512-dim at
1/16 of the image) against the size of those features upsampled to every pixel.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from _consistency_scenes import K as K_SMALL, features, render, street_poses, texture  # noqa: E402
from vlrc_eval.geometry.lifting import FeatureMap, ViewGeometry  # noqa: E402
from vlrc_eval.geometry.pinhole import GridMap  # noqa: E402
import _consistency_reference as reference  # noqa: E402
from vlrc_eval.metrics.consistency import (prepare_target, score_pair, score_sources,  # noqa: E402
                                           scores_from_sums)
from vlrc_eval.kernels.threaded import box_filter3, sparse_rows_sum  # noqa: E402
from vlrc_eval.kernels.feature_kernel import sampled_cosine_error  # noqa: E402
from vlrc_eval.kernels.photometric_kernel import photometric_error  # noqa: E402

H, W = 376, 1241


def make_frames(n: int, dim: int, factor: int = 4):
    K = GridMap.between((48, 96), (H, W)).scale_K(K_SMALL)
    fhw = (H // factor, W // factor)
    K_feat = GridMap.between((H, W), fhw).scale_K(K)
    proj = np.random.default_rng(0).standard_normal((6, dim))
    frames = []
    for T in street_poses(n):
        depth, points, which = render(T, K, (H, W))
        rgb = np.rint(texture(points, which) * 255) / 255.0
        _, fp, fw = render(T, K_feat, fhw)
        feat = np.tanh(features(fp, fw) @ proj).astype(np.float32)
        frames.append((T, depth.astype(np.float32), rgb, feat))
    return K, frames


def plain_pair(K, target, source):
    """Straightforward OpenCV / scikit-image version of score_pair (stride 1, no masks)."""
    from skimage.metrics import structural_similarity

    T_t, d_t, img_t, f_t = target
    T_s, _, img_s, f_s = source
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    pix = np.stack([u, v, np.ones_like(u)], -1).reshape(-1, 3)
    pts = (pix @ np.linalg.inv(K).T) * d_t.reshape(-1, 1)
    T = np.linalg.inv(T_s) @ T_t
    ps = pts @ T[:3, :3].T + T[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        proj = ps @ K.T
        us, vs = proj[:, 0] / proj[:, 2], proj[:, 1] / proj[:, 2]
    valid = (d_t.reshape(-1) > 0) & (ps[:, 2] > 0) & (us >= -1e-6) & (us <= W - 1 + 1e-6) \
        & (vs >= -1e-6) & (vs <= H - 1 + 1e-6)
    mx = np.nan_to_num(us.reshape(H, W)).astype(np.float32)
    my = np.nan_to_num(vs.reshape(H, W)).astype(np.float32)
    warped = cv2.remap(img_s.astype(np.float32), mx, my, cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_REPLICATE).astype(np.float64)
    warped = np.where((d_t > 0)[..., None], warped, img_t)
    _, ssim = structural_similarity(img_t, warped, win_size=3, gaussian_weights=False,
                                    use_sample_covariance=False, data_range=1.0,
                                    channel_axis=-1, full=True)
    photo = (0.85 * np.clip((1 - ssim) / 2, 0, 1) + 0.15 * np.abs(img_t - warped)).mean(-1)
    h, w = f_t.shape[:2]
    fx = (mx + 0.5) * w / W - 0.5
    fy = (my + 0.5) * h / H - 0.5
    chunks = [cv2.remap(f_s[..., c:c + 4], fx, fy, cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_REPLICATE).reshape(H, W, -1)
              for c in range(0, f_s.shape[2], 4)]
    fs = np.concatenate(chunks, -1).reshape(-1, f_s.shape[2])
    ft = cv2.resize(f_t, (W, H), interpolation=cv2.INTER_LINEAR).reshape(-1, f_t.shape[2])
    a, b = ft[valid].astype(np.float64), fs[valid].astype(np.float64)
    cos = (a * b).sum(1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    return 1 - cos.mean(), photo.reshape(-1)[valid].mean()


def views_of(K, frames):
    return [ViewGeometry(T_world_cam=f[0], K=K, depth=f[1], image_hw=(H, W)) for f in frames]


def pair_scores(fn, K, target, source, photometric: bool, **kw):
    views = views_of(K, (target, source))
    out = fn(views[0], views[1], image_t=target[2] if photometric else None,
             image_s=source[2] if photometric else None,
             features_t=FeatureMap.from_dense(target[3], (H, W)),
             features_s=FeatureMap.from_dense(source[3], (H, W)), **kw)
    s = scores_from_sums(out)
    return s["vlrc"], s["photometric"]


def library_pair(K, target, source, photometric):
    return pair_scores(score_pair, K, target, source, photometric, rows_sum=sparse_rows_sum,
                       box=box_filter3, photo_error=photometric_error,
                       feature_error=sampled_cosine_error)


def reference_pair(K, target, source, photometric):
    return pair_scores(reference.score_pair, K, target, source, photometric)


def window_library(K, frames, photometric):
    """One target (the middle frame) against every other frame, as the protocol does."""
    views = views_of(K, frames)
    fms = [FeatureMap.from_dense(f[3], (H, W)) for f in frames]
    t = len(frames) // 2
    others = [i for i in range(len(frames)) if i != t]
    prepared = prepare_target(views[t], 1, frames[t][2] if photometric else None, fms[t],
                              box=box_filter3)
    outs = score_sources(views[t], [views[i] for i in others], prepared=prepared,
                         images_s=[frames[i][2] if photometric else None for i in others],
                         features_s=[fms[i] for i in others], rows_sum=sparse_rows_sum,
                         box=box_filter3, photo_error=photometric_error,
                         feature_error=sampled_cosine_error)
    return [(scores_from_sums(o)["vlrc"], scores_from_sums(o)["photometric"]) for o in outs]


def window_reference(K, frames, photometric):
    views = views_of(K, frames)
    fms = [FeatureMap.from_dense(f[3], (H, W)) for f in frames]
    t = len(frames) // 2
    prepared = reference.prepare_target(views[t], 1, frames[t][2] if photometric else None,
                                        fms[t])
    out = []
    for i in range(len(frames)):
        if i != t:
            o = reference.score_pair(views[t], views[i], prepared=prepared,
                                     image_s=frames[i][2] if photometric else None,
                                     features_s=fms[i])
            out.append((scores_from_sums(o)["vlrc"], scores_from_sums(o)["photometric"]))
    return out


def timed(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def same(a, b, tol):
    for (v1, p1), (v2, p2) in zip(a, b):
        assert abs(v1 - v2) <= tol, (v1, v2)
        assert (p1 is None and p2 is None) or abs(p1 - p2) <= tol, (p1, p2)
    return max(max(abs(x[0] - y[0]), abs((x[1] or 0) - (y[1] or 0))) for x, y in zip(a, b))


def clip_memory() -> tuple[float, float]:
    """Peak traced MiB of one library pair with 512-dim features at 1/16 (with photometric),
    and the MiB of those features upsampled to every pixel (what must not be allocated)."""
    import tracemalloc

    K, frames = make_frames(2, 512, factor=16)
    views = views_of(K, frames)
    fms = [FeatureMap.from_dense(f[3], (H, W)) for f in frames]
    tracemalloc.start()
    score_pair(views[0], views[1], image_t=frames[0][2], image_s=frames[1][2],
               features_t=fms[0], features_s=fms[1], rows_sum=sparse_rows_sum, box=box_filter3,
               photo_error=photometric_error, feature_error=sampled_cosine_error)
    peak = tracemalloc.get_traced_memory()[1] / 2 ** 20
    tracemalloc.stop()
    return peak, H * W * 512 * 4 / 2 ** 20


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--dim", type=int, default=64)
    parser.add_argument("--window", type=int, default=10)
    parser.add_argument("--sequence-frames", type=int, default=4541)
    args = parser.parse_args()
    print(f"load average at the start: {open('/proc/loadavg').read().split()[:3]}; "
          f"{os.cpu_count()} cores")
    K, frames = make_frames(max(args.pairs + 1, args.window), args.dim)
    pairs = [(frames[i], frames[i + 1]) for i in range(args.pairs)]
    print(f"{H}x{W}, {args.dim}-dim features at {H // 4}x{W // 4}, {args.pairs} adjacent "
          f"pairs, median of {args.repeats} repeats (seconds per pair)")
    rows = {}
    for photometric in (False, True):
        label = "features + photometric" if photometric else "feature score alone"
        res = {}
        for name, func in (("reference", reference_pair), ("library", library_pair),
                           ("plain", plain_pair)):
            if name == "plain" and not photometric:
                continue
            t, out = timed(lambda: [func(K, a, b, photometric) if name != "plain"
                                    else func(K, a, b) for a, b in pairs], args.repeats)
            res[name] = (t / args.pairs, out)
        diff = same(res["library"][1], res["reference"][1], 1e-6)
        if photometric:
            same(res["library"][1], res["plain"][1], 1e-3)
        rows[photometric] = res
        extra = (f"; plain OpenCV + skimage {res['plain'][0]:.3f}" if photometric else "")
        print(f"  {label:24s} reference {res['reference'][0]:.3f}, library "
              f"{res['library'][0]:.3f} ({res['reference'][0] / res['library'][0]:.1f}x)"
              f"{extra}; max |library - reference| of the scores {diff:.1e}")
    window = frames[:args.window]
    for photometric in (False, True):
        label = "features + photometric" if photometric else "feature score alone"
        t_ref, ref = timed(lambda: window_reference(K, window, photometric), args.repeats)
        t_lib, lib = timed(lambda: window_library(K, window, photometric), args.repeats)
        diff = same(lib, ref, 1e-6)
        n = len(window) - 1
        print(f"  window of {len(window)}, {label:22s} reference {t_ref / n:.3f}, library "
              f"{t_lib / n:.3f} ({t_ref / t_lib:.1f}x) per pair; a {args.sequence_frames}-frame "
              f"sequence: {args.sequence_frames * t_ref / 3600:.2f} h -> "
              f"{args.sequence_frames * t_lib / 3600:.2f} h; max diff {diff:.1e}")
    peak, full = clip_memory()
    print(f"512-dim features at 1/16 ({H // 16}x{W // 16}), one pair with photometric: peak "
          f"traced {peak:.0f} MiB (those features upsampled to every pixel: {full:.0f} MiB)")


if __name__ == "__main__":
    main()
