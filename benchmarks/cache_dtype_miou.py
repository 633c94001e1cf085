"""What storing the dense model's logits as float16 (``kitti-seg --cache-dtype float16``, the
default) does to mIoU against float32, on the synthetic street.

Two dense models, each run twice (fresh caches), once per cache dtype:
- ``synth``: the street's own embedding model (``synth_clip.onnx`` + its text npz; class
  scores 100 * cos, the CLIP logit scale);
- ``random-clipseg``: a random-weights model shaped like CLIPSeg's image path (fixed 352x352
  input, a 16x16 stride-16 patch embedding to 64 channels, ReLU, a 1x1 head to 19 logits,
  bilinear x16 back to 352x352 like CLIPSeg's decoder output), its weights scaled so that the
  logits span CLIPSeg's range (mean about -5, standard deviation about 4).
Labels: the street's pseudo labels. Prints mIoU (float32, float16), their difference and the
number of confusion-matrix entries that moved (sum |cm16 - cm32| / 2 >= points whose label
changed).

    PYTHONPATH=. python benchmarks/cache_dtype_miou.py [--frames 12 --width 320 --height 96]
"""
from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np


def random_clipseg(path: Path, seed: int = 0) -> Path:
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    from vlrc_eval.cityscapes import CLASSES

    rng = np.random.default_rng(seed)
    w1 = rng.normal(0, 1 / np.sqrt(3 * 16 * 16), (64, 3, 16, 16)).astype(np.float32)
    w2 = rng.normal(0, 1.0, (19, 64, 1, 1)).astype(np.float32)
    b1 = np.zeros(64, np.float32)
    b2 = np.full(19, -5.0, np.float32)
    nodes = [helper.make_node("Conv", ["image", "w1", "b1"], ["patch"], strides=[16, 16]),
             helper.make_node("Relu", ["patch"], ["act"]),
             helper.make_node("Conv", ["act", "w2", "b2"], ["low"]),
             helper.make_node("Resize", ["low", "", "scales"], ["out"], mode="linear",
                              coordinate_transformation_mode="half_pixel")]
    inits = [numpy_helper.from_array(a, n) for a, n in ((w1, "w1"), (b1, "b1"), (w2, "w2"),
                                                        (b2, "b2"))]
    inits.append(numpy_helper.from_array(np.array([1, 1, 16, 16], np.float32), "scales"))
    graph = helper.make_graph(
        nodes, "random_clipseg",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, 352, 352])],
        [helper.make_tensor_value_info("out", TensorProto.FLOAT, [1, 19, 352, 352])], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.save(model, str(path))
    # CLIPSeg's preprocessing (CLIP mean/std), resized to its fixed 352x352 input
    path.with_suffix(".json").write_text(json.dumps({
        "output": "logits", "classes": list(CLASSES), "mean": [0.48145466, 0.4578275, 0.40821073],
        "std": [0.26862954, 0.26130258, 0.27577711], "input_size": [352, 352]}))
    return path


def measure(street: Path, model: Path, text: Path | None, work: Path) -> dict:
    from vlrc_eval.protocols.kitti_seg import KittiSegConfig, KittiSegJob, run

    out = {}
    for dtype in ("float32", "float16"):
        job = KittiSegJob(kitti=street, pred=street / "gt", model=model, labels=street / "labels",
                          text_embeddings=text, cache=work / f"cache-{model.stem}-{dtype}",
                          config=KittiSegConfig(cache_dtype=dtype))
        out[dtype] = run(job)
    cm32 = np.asarray(out["float32"].state["confusion"])
    cm16 = np.asarray(out["float16"].state["confusion"])
    m32, m16 = out["float32"].metrics["miou"], out["float16"].metrics["miou"]
    return {"miou_float32": m32, "miou_float16": m16, "difference": m16 - m32,
            "moved": int(np.abs(cm16 - cm32).sum() // 2), "points": int(cm32.sum())}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=96)
    args = parser.parse_args()
    from vlrc_eval.protocols.synth import SynthConfig, SynthJob, run as synth

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        street = work / "street"
        synth(SynthJob(street, SynthConfig(frames=args.frames, width=args.width,
                                           height=args.height)))
        rows = {"synth": measure(street, street / "models" / "synth_clip.onnx",
                                 street / "models" / "synth_clip_text.npz", work),
                "random-clipseg": measure(street, random_clipseg(work / "clipseg.onnx"), None,
                                          work)}
    print(f"kitti-seg on the synthetic street ({args.width}x{args.height}, {args.frames} "
          "frames, seed 0), pseudo labels of the street")
    print(f"{'model':16} {'mIoU float32':>13} {'mIoU float16':>13} {'difference':>11} "
          f"{'cm moved':>9} {'points':>8}")
    for name, r in rows.items():
        print(f"{name:16} {r['miou_float32']:13.6f} {r['miou_float16']:13.6f} "
              f"{r['difference']:11.2e} {r['moved']:9d} {r['points']:8d}")


if __name__ == "__main__":
    main()
