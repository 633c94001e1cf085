"""Dense-model throughput: a CLIPSeg-architecture ONNX model (random weights, the exporter's
graph) over KITTI-sized frames, today's serial path against batches with look-ahead decoding.

The model: ``CLIPSegForImageSegmentation`` with random weights, exported by
``vlrc_eval.export.clipseg`` (vision tower once per image, decoder over the 19 Cityscapes
prompts as one batch). ``--config rd64`` is CIDAS/clipseg-rd64-refined's architecture
(ViT-B/16 at 352 px, 12 layers of which 10 run, width 768, reduce_dim 64); ``small`` (the
default) keeps its token grid (processor 352 px, patch 16: 22 x 22 tokens, the vision config's
224 px positional embeddings resized), decoder (19 prompts,
reduce_dim 64, extract layers 3, 6, 9) and depth, at width 384 and 6 heads.

Frames: ``--frames`` PNGs of 1241 x 376 (KITTI's size), seeded smooth noise. Each path runs
``ClassScorer.scores`` on every frame with an empty cache folder (decode, resize to 352 x 352,
normalise, network, float16 cache write):
- serial: ``batch=1`` without look-ahead (one frame at a time, as before);
- look-ahead: ``batch=1``, the next frame decoded and prepared in a thread while the network
  runs (``ClassScorer.expect``, what kitti-seg does by default);
- batched: ``--batch`` frames per network call, with look-ahead.
Both give the same scores (checked). Prints frames/s (median over ``--repeats``, the two paths
alternated in one process), the ratio, the machine load before and after
(``/proc/loadavg``), the cores and ``VLRC_EVAL_THREADS``.

    pip install 'vlrc-eval[export]'
    python benchmarks/bench_models.py [--config small|rd64] [--frames 12] [--batch 4]
                                      [--repeats 3] [--device cpu|cuda]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

H, W = 376, 1241


def loadavg() -> str:
    try:
        return Path("/proc/loadavg").read_text().strip()
    except OSError:
        return "unknown"


def checkpoint(folder: Path, config: str) -> Path:
    import torch
    import transformers
    from transformers import CLIPSegConfig, CLIPSegForImageSegmentation

    from _export_models import IMAGENET, vocab_size, write_preprocessor, write_tokenizer

    transformers.utils.logging.disable_progress_bar()
    torch.manual_seed(0)
    write_tokenizer(folder)
    width, heads, inter = (768, 12, 3072) if config == "rd64" else (384, 6, 1536)
    cfg = CLIPSegConfig(
        text_config=dict(vocab_size=vocab_size(folder), hidden_size=512, intermediate_size=2048,
                         num_hidden_layers=2, num_attention_heads=8, max_position_embeddings=77,
                         bos_token_id=1, eos_token_id=2, pad_token_id=2),
        vision_config=dict(hidden_size=width, intermediate_size=inter, num_hidden_layers=12,
                           num_attention_heads=heads, image_size=224, patch_size=16),
        projection_dim=512, extract_layers=[3, 6, 9], reduce_dim=64,
        decoder_num_attention_heads=4, decoder_intermediate_size=2048, conditional_layer=0,
        use_complex_transposed_convolution=True)
    model = CLIPSegForImageSegmentation(cfg).eval()  # transformers' random init
    model.save_pretrained(folder)
    write_preprocessor(folder, IMAGENET, {"height": 352, "width": 352})  # rd64's processor
    return folder


def frames(folder: Path, n: int) -> list[Path]:
    import cv2

    rng = np.random.default_rng(0)
    paths = []
    for i in range(n):
        small = rng.integers(0, 256, (H // 8, W // 8, 3)).astype(np.uint8)
        img = cv2.GaussianBlur(cv2.resize(small, (W, H), interpolation=cv2.INTER_CUBIC),
                               (5, 5), 0)
        p = folder / f"{i:06d}.png"
        cv2.imwrite(str(p), img)
        paths.append(p)
    return paths


def run_path(model_path: Path, paths, cache_dir: Path, batch: int, device: str,
             lookahead: bool):
    from vlrc_eval.cityscapes import CLASSES
    from vlrc_eval.models.cache import OutputCache
    from vlrc_eval.models.onnx_model import DenseModel
    from vlrc_eval.models.scoring import ClassScorer

    scorer = ClassScorer(DenseModel.open(model_path, device), CLASSES, OutputCache(cache_dir),
                         batch=batch)
    if lookahead:
        scorer.expect(paths)
    t0 = time.perf_counter()
    out = [scorer.scores(p) for p in paths]
    seconds = time.perf_counter() - t0
    scorer.close()
    return len(paths) / seconds, out, scorer.seconds_network


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", choices=["small", "rd64"], default="small")
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    args = ap.parse_args()
    from vlrc_eval.export import clipseg

    load_before = loadavg()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        ckpt = checkpoint(tmp / "ckpt", args.config)
        summary = clipseg.export(str(ckpt), tmp / "clipseg.onnx")
        export_s = time.perf_counter() - t0
        (tmp / "frames").mkdir()
        paths = frames(tmp / "frames", args.frames)
        paths_ = (("serial", 1, False), ("look-ahead", 1, True), ("batched", args.batch, True))
        rates = {name: [] for name, _, _ in paths_}
        net = {name: [] for name, _, _ in paths_}
        ref = None
        for r in range(args.repeats):
            for name, batch, ahead in paths_:
                fps, out, seconds_net = run_path(tmp / "clipseg.onnx", paths,
                                                 tmp / f"cache-{name}-{r}", batch, args.device,
                                                 ahead)
                rates[name].append(fps)
                net[name].append(seconds_net)
                if ref is None:
                    ref = out
                assert all(np.array_equal(a, b) for a, b in zip(out, ref)), \
                    f"{name} scores differ from the serial path's"
        size_mb = Path(tmp / "clipseg.onnx").stat().st_size / 1e6
    s, b = statistics.median(rates["serial"]), statistics.median(rates["batched"])
    a = statistics.median(rates["look-ahead"])
    print(f"CLIPSeg-architecture model ({args.config}, random weights, the exporter's graph): "
          f"{size_mb:.0f} MB, parity max |diff| {summary['parity']['max_abs_diff']:.2g}, "
          f"checkpoint + export {export_s:.0f} s")
    print(f"{args.frames} frames {W}x{H} -> 352x352, 19 prompts, device {args.device}, "
          f"cores {os.cpu_count()}, VLRC_EVAL_THREADS {os.environ.get('VLRC_EVAL_THREADS')}")
    print(f"{'path':<34}{'frames/s':>10}{'network s/frame':>17}")
    print(f"{'serial (batch 1, no look-ahead)':<34}{s:>10.3f}"
          f"{statistics.median(net['serial']) / args.frames:>17.3f}")
    print(f"{'look-ahead (batch 1)':<34}{a:>10.3f}"
          f"{statistics.median(net['look-ahead']) / args.frames:>17.3f}")
    print(f"{f'batched (batch {args.batch}, look-ahead)':<34}{b:>10.3f}"
          f"{statistics.median(net['batched']) / args.frames:>17.3f}")
    print(f"ratios to serial: look-ahead {a / s:.2f}, batched {b / s:.2f} (medians of "
          f"{args.repeats} repeats)")
    print(f"load before: {load_before}; after: {loadavg()}")


if __name__ == "__main__":
    main()
