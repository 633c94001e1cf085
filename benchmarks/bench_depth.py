"""Depth evaluation speed: `vlrc_eval.protocols.depth.run` against a straightforward
per-image loop of the same formulas (monodepth2's evaluate_depth.py style), on 697
KITTI-sized frames (the Eigen test split's size): sparse 16-bit PNG ground truth at
375 x 1242, predictions at 192 x 640 (monodepth2's output) resized to the GT.

    python benchmarks/bench_depth.py [--frames 697] [--repeats 3]

Prints frames per second of each (median over repeats, both run in the same process, I/O
included) and their ratio, and checks that both give the same abs_rel.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from vlrc_eval.protocols.depth import DepthConfig, DepthJob, run  # noqa: E402
from vlrc_eval.protocols.depth.example import street_depth  # noqa: E402

H, W = 375, 1242


def make_data(root: Path, n: int) -> tuple[Path, Path]:
    rng = np.random.default_rng(0)
    gt_dir, pred_dir = root / "gt", root / "pred"
    gt_dir.mkdir()
    pred_dir.mkdir()
    base = street_depth(W, H)
    for i in range(n):
        depth = base * (1 + 0.05 * np.sin(i))
        keep = (rng.random((H, W)) < 0.05) & (depth < 80)
        keep[:120] = False
        png = np.where(keep, np.round(depth * 256), 0).astype(np.uint16)
        cv2.imwrite(str(gt_dir / f"{i:06d}.png"), png)
        pred = cv2.resize(depth.astype(np.float32), (640, 192)) * 0.3
        np.save(pred_dir / f"{i:06d}.npy", pred * np.exp(0.1 * rng.standard_normal(pred.shape)).astype(np.float32))
    return gt_dir, pred_dir


def plain_loop(gt_dir: Path, pred_dir: Path) -> float:
    """monodepth2-style evaluation written the obvious way."""
    errors = []
    for gt_path in sorted(gt_dir.glob("*.png")):
        gt = cv2.imread(str(gt_path), cv2.IMREAD_UNCHANGED).astype(np.float32) / 256.0
        pred = np.load(pred_dir / (gt_path.stem + ".npy"))
        h, w = gt.shape
        pred = cv2.resize(pred, (w, h))
        mask = np.logical_and(gt > 1e-3, gt < 80)
        crop = np.array([0.40810811 * h, 0.99189189 * h, 0.03594771 * w, 0.96405229 * w]).astype(np.int32)
        crop_mask = np.zeros(mask.shape)
        crop_mask[crop[0]:crop[1], crop[2]:crop[3]] = 1
        mask = np.logical_and(mask, crop_mask)
        p, g = pred[mask].astype(np.float64), gt[mask].astype(np.float64)
        p *= np.median(g) / np.median(p)
        p = np.clip(p, 1e-3, 80)
        thresh = np.maximum(g / p, p / g)
        errors.append([np.mean(np.abs(g - p) / g), np.mean((g - p) ** 2 / g),
                       np.sqrt(np.mean((g - p) ** 2)), np.sqrt(np.mean((np.log(g) - np.log(p)) ** 2)),
                       (thresh < 1.25).mean(), (thresh < 1.25 ** 2).mean(), (thresh < 1.25 ** 3).mean()])
    return float(np.mean(errors, axis=0)[0])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--frames", type=int, default=697)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        gt_dir, pred_dir = make_data(Path(tmp), args.frames)
        print(f"generated {args.frames} frames in {time.perf_counter() - t0:.1f} s")
        ours, plain = [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            result = run(DepthJob(gt_dir, pred_dir, DepthConfig.from_preset("kitti")))
            ours.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            ref = plain_loop(gt_dir, pred_dir)
            plain.append(time.perf_counter() - t0)
        assert abs(result.metrics["abs_rel"] - ref) < 1e-6 * ref, (result.metrics["abs_rel"], ref)
        fps_ours = args.frames / statistics.median(ours)
        fps_plain = args.frames / statistics.median(plain)
        print(f"vlrc-eval depth : {fps_ours:8.1f} frames/s (median of {args.repeats})")
        print(f"plain loop      : {fps_plain:8.1f} frames/s")
        print(f"ratio           : {fps_ours / fps_plain:8.2f}x  (abs_rel {ref:.6f} both)")


if __name__ == "__main__":
    main()
