"""``vlrc-eval make-labels``: pseudo-label folders ``LABELS/SS/%06d.png`` from a labeler.

The labeler is a SegFormer-style ONNX model (logits (1, 19, H/4, W/4)); its logits are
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
from ..io.tables import Column
from ..schema import Result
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
    batch: int = 1


def run(job: MakeLabelsJob) -> Result:
    """Write the missing label PNGs into ``job.out``.

    Returns the result envelope (docs/design.md section 7): ``metrics`` ``n_frames`` and
    ``n_sequences`` (the label files the folder now holds for the chosen frames),
    ``per_sequence`` ``{n_frames}``; how many were ``written`` now and ``kept`` from an
    earlier run depends on the folder, not on the inputs, so it lives in ``stats``.
    """
    from ..models.onnx_model import DenseModel
    from ..io.labels import label_path
    from ..models.scoring import Labeler

    t0 = time.perf_counter()
    labeler = Labeler(DenseModel.open(job.labeler, job.device, role="labeler"), CLASSES,
                      batch=job.batch)
    seqs = list(job.sequences) if job.sequences else list_kitti_sequences(job.kitti)
    start, stop = parse_frames(job.frames)
    counts = {}
    for seq in seqs:
        images = image_paths(job.kitti, seq)
        frames = [f for f in sorted(images) if (start is None or f >= start)
                  and (stop is None or f < stop)]
        before = labeler.model_runs
        labeler.expect([images[f] for f in frames
                        if not label_path(Path(job.out), seq, f).is_file()])
        for f in progress(frames, f"labels {seq}", length=len(frames)):
            ensure_label(labeler, Path(job.out), seq, f, images[f], image_hw(images[f]))
        counts[seq] = {"n_frames": len(frames), "written": labeler.model_runs - before}
    n_frames = sum(c["n_frames"] for c in counts.values())
    return Result(
        command="make-labels",
        config={"frames": job.frames},
        inputs={"kitti": str(job.kitti), "labeler": str(job.labeler),
                "labeler_sha256": labeler.model.sha256, "out_dir": str(job.out),
                "sequences": list(counts)},
        metrics={"n_frames": n_frames, "n_sequences": len(counts)},
        per_sequence={s: {"n_frames": c["n_frames"]} for s, c in counts.items()},
        stats={"written": labeler.model_runs, "kept": n_frames - labeler.model_runs,
               "per_sequence": {s: {"written": c["written"],
                                    "kept": c["n_frames"] - c["written"]}
                                for s, c in counts.items()},
               "seconds": round(time.perf_counter() - t0, 3)})


COLUMNS = [Column("sequence", "sequence", "str"), Column("n_frames", "frames", "int"),
           Column("written", "written", "int"), Column("kept", "kept", "int")]


def summary_table(result: Result) -> tuple[list[dict], list[Column], str]:
    """One row per sequence and a total row (written / kept from ``stats``)."""
    per = result.stats.get("per_sequence", {})
    rows = [{"sequence": s, "n_frames": m["n_frames"], **per.get(s, {})}
            for s, m in result.per_sequence.items()]
    rows.append({"sequence": "all", "n_frames": result.metrics["n_frames"],
                 "written": result.stats.get("written"), "kept": result.stats.get("kept")})
    return rows, COLUMNS, f"make-labels: {result.inputs['out_dir']}"
