"""Small result JSON sets for the table and report tests: the demo's four commands for a few
dumps, with metrics chosen by the test (no evaluation runs)."""
from __future__ import annotations

from pathlib import Path

from vlrc_eval.cityscapes import CLASSES
from vlrc_eval.io.results import write_result
from vlrc_eval.schema import Result

SEG_CONFIG = {"fusion": "mean-logits", "window": 10, "visibility": "bounds", "shard": "0/1",
              "classes": list(CLASSES)}
DEPTH_CONFIG = {"align": "median", "crop": "garg", "max_depth": 80.0, "min_depth": 0.001,
                "preset": "kitti", "shard": "0/1"}
POSE_CONFIG = {"align": "sim3", "delta": 1.0, "shard": "0/1"}
BENCH = {"dataset_sha256": "d" * 64, "sequences_sha256": "s" * 64, "frames_sha256": "f" * 64}


def seg_result(root: Path, dump: str, miou: float, macc: float, per_class=None,
               config=None, inputs=None) -> Result:
    per_class = per_class if per_class is not None else [
        {"class": c, "iou": (0.5 if i % 2 else None), "acc": 0.5, "n_gt": 10 * i}
        for i, c in enumerate(CLASSES)]
    return Result(command="kitti-seg", config={**SEG_CONFIG, **(config or {})},
                  inputs={**BENCH, "pred": str(root / "dumps" / dump), "sequences": ["00"],
                          **(inputs or {})},
                  metrics={"miou": miou, "macc": macc, "overall_acc": 0.9, "n_points": 100,
                           "coverage": COVERAGE,
                           "ladder": {"pred": {"miou": miou}, "lidar": {"miou": 0.7}}},
                  per_sequence={"00": {"miou": miou}}, per_class=per_class)


def depth_result(root: Path, dump: str, abs_rel: float, delta1: float, config=None,
                 inputs=None) -> Result:
    return Result(command="depth", config={**DEPTH_CONFIG, **(config or {})},
                  inputs={"gt_sha256": "g" * 64, "sequences_sha256": "s" * 64,
                          "pred": str(root / "dumps" / dump / "00"), **(inputs or {})},
                  metrics={"abs_rel": abs_rel, "delta1": delta1, "n_frames": 4},
                  per_sequence={"00": {"abs_rel": abs_rel, "delta1": delta1}})


def pose_result(root: Path, dump: str, ate: float, config=None) -> Result:
    return Result(command="pose", config={**POSE_CONFIG, **(config or {})},
                  inputs={"gt_sha256": "p" * 64, "pred": str(root / "dumps" / dump / "00"),
                          "sequences": {"00": {}}},
                  metrics={"ate_rmse": ate, "rpe_rot_rmse_deg": 0.1, "n_poses": 4},
                  per_sequence={"00": {"ate_rmse": ate}})


def _bin(miou, n):
    return {"miou": miou, "macc": miou, "overall_acc": 0.9, "n_points": n}


# views 1 and 2-4 have few points (under the 100-point minimum of the coverage picture)
COVERAGE = {"views_histogram": [0, 2, 3, 0, 0, 40, 30, 20, 10, 5, 90],
            "target_only": 2, "target_only_share": 0.01, "unseen": 0,
            "by_range": {"0-10 m": _bin(0.6, 120), "10-20 m": _bin(0.5, 50),
                         "20-40 m": _bin(0.4, 20), ">40 m": _bin(None, 0)},
            "by_views": {"1": _bin(1.0, 2), "10+": _bin(0.5, 90), "2-4": _bin(1.0, 3),
                         "5-9": _bin(0.55, 105)}}

# dump -> (miou, macc, abs_rel, delta1, ate_rmse)
VALUES = {"exact": (0.60, 0.70, 0.0, 1.0, 0.0),
          "noisy": (0.50, 0.65, 0.08, 0.97, 0.2),
          "w2c": (0.20, 0.30, 0.0, 1.0, 1.5)}


def write_set(root: Path, values=VALUES) -> Path:
    """results/<dump>/{kitti-seg,depth,pose}.json under ``root``; returns the results folder."""
    out = root / "results"
    for dump, (miou, macc, abs_rel, d1, ate) in values.items():
        write_result(seg_result(root, dump, miou, macc), out / dump / "kitti-seg.json")
        write_result(depth_result(root, dump, abs_rel, d1), out / dump / "depth.json")
        write_result(pose_result(root, dump, ate), out / dump / "pose.json")
    return out
