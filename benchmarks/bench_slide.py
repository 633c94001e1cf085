"""The toolkit's own cost around a slide-inference network (mmseg's keep-ratio + slide mode,
docs/design.md section 4): a near-zero-cost labeler (4x4 average pool and a 1x1 convolution to
19 classes, ONNX written with onnx.helper) over KITTI-sized frames, so what is measured is the
resizing to 2048x620, the windows, the stitching at full resolution, the resizing back and the
argmax, not a network.

Paths, each in its own subprocess (so that its peak memory, VmHWM, is its own):
- network: only the network calls on the prepared windows (``DenseModel.prepare`` + the
  session), the floor the pipeline cannot go below;
- toolkit: ``Labeler.labels`` with no cache, what ``make-labels`` and kitti-seg's ``--labeler``
  run per frame;
- plain: the same steps written channel-first with numpy and OpenCV as the toolkit did before
  (each window resized, summed and divided as (C, H, W), the class map reordered and resized
  back): the reference, whose labels the toolkit's must equal (checked).

Prints seconds a frame (median over frames, after one warm-up frame), the overhead beyond the
network (path minus network), peak memory and its excess over the network path's, the labels'
agreement, the load (/proc/loadavg) and the cores.

    python benchmarks/bench_slide.py [--frames 6] [--size 1241x376]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

SIDECAR = {"output": "logits", "mean": [0.0, 0.0, 0.0], "std": [1.0, 1.0, 1.0],
           "resize": "keep-ratio", "scale": [2048, 1024],
           "slide": {"crop": [1024, 1024], "stride": [768, 768]}}


def loadavg() -> str:
    try:
        return Path("/proc/loadavg").read_text().strip()
    except OSError:
        return "unknown"


def plain_labels(model, rgb: np.ndarray, order: np.ndarray) -> np.ndarray:
    """The reference: every step channel-first, as the toolkit did before."""
    import cv2

    def resize_chw(out, hw):
        H, W = hw
        if out.shape[1:] == (H, W):
            return out
        part = np.ascontiguousarray(out.transpose(1, 2, 0))
        r = cv2.resize(part, (W, H), interpolation=cv2.INTER_LINEAR)
        return r.reshape(H, W, -1).transpose(2, 0, 1)

    x, boxes, (H, W) = model.prepare(rgb)
    outs = [model._forward(x[k:k + 1])[0] for k in range(len(x))]
    total = np.zeros((outs[0].shape[0], H, W), np.float32)
    count = np.zeros((H, W), np.float32)
    for out, (y1, y2, x1, x2) in zip(outs, boxes):
        total[:, y1:y2, x1:x2] += resize_chw(out.astype(np.float32), (y2 - y1, x2 - x1))
        count[y1:y2, x1:x2] += 1
    total /= count[None]
    up = resize_chw(np.ascontiguousarray(total[order]), rgb.shape[:2])
    return np.argmax(up, axis=0).astype(np.uint8)


def worker(path: str, folder: Path, n: int) -> dict:
    import cv2

    from vlrc_eval.cityscapes import CLASSES
    from vlrc_eval.models.onnx_model import DenseModel
    from vlrc_eval.models.scoring import Labeler, class_order

    model = DenseModel.open(folder / "labeler.onnx", role="labeler")
    labeler = Labeler(model, CLASSES, cache=None)
    order = class_order(model.sidecar.classes, list(CLASSES), model.path)
    times, labels = [], []
    for i in range(n + 1):
        image = folder / f"{i % n:06d}.png"
        start = time.perf_counter()
        if path == "network":
            rgb = cv2.cvtColor(cv2.imread(str(image)), cv2.COLOR_BGR2RGB)
            x, _, _ = model.prepare(rgb)
            for k in range(len(x)):
                model._forward(x[k:k + 1])
        elif path == "toolkit":
            labels.append(labeler.labels(image))
        else:
            rgb = cv2.cvtColor(cv2.imread(str(image)), cv2.COLOR_BGR2RGB)
            labels.append(plain_labels(model, rgb, order))
        if i:  # the first frame warms up
            times.append(time.perf_counter() - start)
    from _memory import peak_rss_mib

    if labels:
        np.save(folder / f"labels_{path}.npy", np.stack(labels[1:]))
    return {"seconds": statistics.median(times), "peak_mib": peak_rss_mib()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--size", default="1241x376", help="frame size WxH (KITTI's)")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--folder", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        print(json.dumps(worker(args.worker, Path(args.folder), args.frames)))
        return
    import cv2

    from _seg_scenes import make_conv_model

    w, h = (int(v) for v in args.size.split("x"))
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        make_conv_model(folder / "labeler.onnx", pool=4, sidecar=SIDECAR)
        for i in range(args.frames):  # smooth noise, so that labels have regions and edges
            small = rng.integers(0, 255, (h // 16 + 1, w // 16 + 1, 3), dtype=np.uint8)
            big = cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)
            cv2.imwrite(str(folder / f"{i:06d}.png"), big)
        print(f"load before: {loadavg()}  cores: {os.cpu_count()}  "
              f"VLRC_EVAL_THREADS={os.environ.get('VLRC_EVAL_THREADS', 'unset')}")
        out = {}
        for path in ("network", "toolkit", "plain"):
            done = subprocess.run([sys.executable, __file__, "--worker", path, "--folder",
                                   str(folder), "--frames", str(args.frames)],
                                  capture_output=True, text=True, check=True)
            out[path] = json.loads(done.stdout.strip().splitlines()[-1])
        same = np.array_equal(np.load(folder / "labels_toolkit.npy"),
                              np.load(folder / "labels_plain.npy"))
    net = out["network"]
    print(f"{args.frames} frames of {w}x{h}, keep-ratio {SIDECAR['scale']} + slide "
          f"{SIDECAR['slide']['crop']}/{SIDECAR['slide']['stride']}, a near-zero-cost network")
    print(f"{'path':8s} {'s/frame':>8s} {'beyond net':>10s} {'peak MiB':>9s} {'beyond net':>10s}")
    for path in ("network", "toolkit", "plain"):
        r = out[path]
        print(f"{path:8s} {r['seconds']:8.3f} {r['seconds'] - net['seconds']:10.3f} "
              f"{r['peak_mib']:9.0f} {r['peak_mib'] - net['peak_mib']:10.0f}")
    ratio = (out["plain"]["seconds"] - net["seconds"]) / max(
        out["toolkit"]["seconds"] - net["seconds"], 1e-9)
    print(f"overhead ratio plain / toolkit: {ratio:.1f}x; labels equal: {same}")
    print(f"load after: {loadavg()}")


if __name__ == "__main__":
    main()
