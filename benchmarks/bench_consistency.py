"""Consistency scoring speed: ``metrics.consistency.score_pair`` against a straightforward
implementation of the same formulas with OpenCV and scikit-image (``cv2.remap`` for the
warped image and features, ``cv2.resize`` for the target's features, skimage's SSIM), on
KITTI-sized pairs: images and depth at 376 x 1241, 64-dim features at a quarter of that.

    python benchmarks/bench_consistency.py [--pairs 4] [--repeats 3] [--dim 64]

Prints pairs per second of each (median over repeats, both in the same process) and their
ratio, and checks that both give the same scores.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from _consistency_scenes import K as K_SMALL, features, render, street_poses, texture  # noqa: E402
from vlrc_eval.geometry.lifting import FeatureMap, ViewGeometry  # noqa: E402
from vlrc_eval.geometry.pinhole import GridMap  # noqa: E402
from vlrc_eval.metrics.consistency import score_pair, scores_from_sums  # noqa: E402

H, W = 376, 1241


def make_frames(n: int, dim: int):
    K = GridMap.between((48, 96), (H, W)).scale_K(K_SMALL)
    fhw = (H // 4, W // 4)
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


def ours_pair(K, target, source):
    views = [ViewGeometry(T_world_cam=f[0], K=K, depth=f[1], image_hw=(H, W))
             for f in (target, source)]
    out = score_pair(views[0], views[1], image_t=target[2], image_s=source[2],
                     features_t=FeatureMap.from_dense(target[3], (H, W)),
                     features_s=FeatureMap.from_dense(source[3], (H, W)))
    s = scores_from_sums(out)
    return s["vlrc"], s["photometric"]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--pairs", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--dim", type=int, default=64)
    args = parser.parse_args()
    K, frames = make_frames(args.pairs + 1, args.dim)
    pairs = [(frames[i], frames[i + 1]) for i in range(args.pairs)]
    times = {"ours": [], "plain": []}
    results = {}
    for _ in range(args.repeats):
        for name, func in (("ours", ours_pair), ("plain", plain_pair)):
            t0 = time.perf_counter()
            results[name] = [func(K, a, b) for a, b in pairs]
            times[name].append(time.perf_counter() - t0)
    for (v1, p1), (v2, p2) in zip(results["ours"], results["plain"]):
        assert abs(v1 - v2) < 1e-4 * max(1.0, abs(v2)), (v1, v2)
        assert abs(p1 - p2) < 1e-4, (p1, p2)
    rate = {k: args.pairs / statistics.median(v) for k, v in times.items()}
    print(f"{H}x{W}, {args.dim}-dim features at {H // 4}x{W // 4}, {args.pairs} pairs, "
          f"median of {args.repeats}")
    print(f"score_pair: {rate['ours']:.2f} pairs/s; plain OpenCV + skimage: "
          f"{rate['plain']:.2f} pairs/s; ratio {rate['ours'] / rate['plain']:.2f}")


if __name__ == "__main__":
    main()
