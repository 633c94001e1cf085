"""``vlrc-eval make-labels``: pseudo-label folders ``LABELS/SS/%06d.png`` from a labeller.

The labeller is a SegFormer-style ONNX model (logits (1, 19, H/4, W/4)); its logits are
upsampled bilinearly to the image (half-pixel centres) and the argmax is written as trainIds
(docs/design.md section 3). Existing, readable PNGs are kept, so an interrupted run resumes and a
second run costs nothing.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from ..cityscapes import CLASSES
from ..io.kitti import image_paths, list_kitti_sequences
from ..io.images import image_hw
from ..io.labels import ensure_label
from .frame_range import parse_frames
from .progress import progress


@dataclass(frozen=True)
class MakeLabelsJob:
    kitti: Path
    labeler: Path
    out: Path
    sequences: tuple[str, ...] | None = None
    frames: str | None = None
    device: str = "cpu"


def run(job: MakeLabelsJob) -> dict:
    """Write the missing label PNGs. Returns {"written": n, "kept": n, "seconds": s,
    "sequences": {...}}."""
    from ..models.onnx_model import DenseModel
    from ..models.scoring import Labeller

    t0 = time.perf_counter()
    labeller = Labeller(DenseModel.open(job.labeler, job.device, role="labeller"), CLASSES)
    seqs = list(job.sequences) if job.sequences else list_kitti_sequences(job.kitti)
    start, stop = parse_frames(job.frames)
    counts = {}
    for seq in seqs:
        images = image_paths(job.kitti, seq)
        frames = [f for f in sorted(images) if (start is None or f >= start)
                  and (stop is None or f < stop)]
        before = labeller.model_runs
        for f in progress(frames, f"labels {seq}", length=len(frames)):
            ensure_label(labeller, Path(job.out), seq, f, images[f], image_hw(images[f]))
        counts[seq] = {"frames": len(frames), "written": labeller.model_runs - before}
    return {"sequences": counts, "written": labeller.model_runs,
            "kept": sum(c["frames"] for c in counts.values()) - labeller.model_runs,
            "labeler_sha256": labeller.model.sha256,
            "seconds": round(time.perf_counter() - t0, 3)}
