"""``vlrc-eval make-labels``: pseudo-label folders ``LABELS/SS/%06d.png`` from a labeler.

The labeler is a SegFormer-style ONNX model (logits (1, 19, H/4, W/4)); its logits are
upsampled bilinearly to the image (half-pixel centres) and the argmax is written as trainIds
(docs/design.md section 3). The folder is an export: every chosen frame's PNG is written on
every run and never read back. The labels themselves come from the model output cache, keyed by
the labeler's and the image's content, so an interrupted run resumes and a second run runs no
network.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from ..cityscapes import CLASSES
from ..datasets.kitti import KittiDataset
from ..datasets.pseudo_labels import frame_labels, label_path
from ..io.images import image_hw
from ..io.labels import write_label_png
from ..io.tables import Column
from ..schema import Result
from .common.cache_dir import default_cache_dir
from .common.frame_range import parse_frames
from .common.progress import progress


@dataclass(frozen=True)
class MakeLabelsJob:
    kitti: Path
    labeler: Path
    out: Path
    sequences: tuple[str, ...] | None = None
    frames: str | None = None
    device: str = "cpu"
    batch: int = 1
    cache: Path | None = None


def run(job: MakeLabelsJob) -> Result:
    """Export every chosen frame's label PNG into ``job.out`` (an export: written every time,
    never read back as a cache; the labeler's outputs come from the content-keyed model output
    cache, docs/reproducibility.md).

    Returns the result envelope (docs/design.md section 7): ``metrics`` ``n_frames`` and
    ``n_sequences`` (the label files written), ``per_sequence`` ``{n_frames}``; how many were
    computed now (``computed``) and how many came from the cache (``cached``) depends on the
    cache, not on the inputs, so it lives in ``stats``.
    """
    from ..models.cache import OutputCache
    from ..models.onnx_model import DenseModel
    from ..models.scoring import Labeler

    t0 = time.perf_counter()
    cache = OutputCache((Path(job.cache) if job.cache else default_cache_dir()) / "outputs")
    labeler = Labeler(DenseModel.open(job.labeler, job.device, role="labeler"), CLASSES, cache,
                      batch=job.batch)
    dataset = KittiDataset(job.kitti)
    seqs = list(job.sequences) if job.sequences else dataset.sequences()
    start, stop = parse_frames(job.frames)
    counts = {}
    for seq in seqs:
        images = dataset.sequence(seq).images
        frames = [f for f in sorted(images) if (start is None or f >= start)
                  and (stop is None or f < stop)]
        before = labeler.model_runs
        labeler.expect([images[f] for f in frames])  # look-ahead batches of cache misses
        for f in progress(frames, f"labels {seq}", length=len(frames)):
            write_label_png(label_path(job.out, seq, f),
                            frame_labels(labeler, None, seq, f, images[f], image_hw(images[f])))
        counts[seq] = {"n_frames": len(frames), "computed": labeler.model_runs - before}
    n_frames = sum(c["n_frames"] for c in counts.values())
    return Result(
        command="make-labels",
        config={"frames": job.frames},
        inputs={"kitti": str(job.kitti), "labeler": str(job.labeler),
                "labeler_sha256": labeler.model.sha256, "out_dir": str(job.out),
                "sequences": list(counts)},
        metrics={"n_frames": n_frames, "n_sequences": len(counts)},
        per_sequence={s: {"n_frames": c["n_frames"]} for s, c in counts.items()},
        stats={"computed": labeler.model_runs, "cached": n_frames - labeler.model_runs,
               "per_sequence": {s: {"computed": c["computed"],
                                    "cached": c["n_frames"] - c["computed"]}
                                for s, c in counts.items()},
               "seconds": round(time.perf_counter() - t0, 3)})


COLUMNS = [Column("sequence", "sequence", "str"), Column("n_frames", "frames", "int"),
           Column("computed", "computed", "int"), Column("cached", "from cache", "int")]


def summary_table(result: Result) -> tuple[list[dict], list[Column], str]:
    """One row per sequence and a total row (computed / from the cache, from ``stats``)."""
    per = result.stats.get("per_sequence", {})
    rows = [{"sequence": s, "n_frames": m["n_frames"], **per.get(s, {})}
            for s, m in result.per_sequence.items()]
    rows.append({"sequence": "all", "n_frames": result.metrics["n_frames"],
                 "computed": result.stats.get("computed"), "cached": result.stats.get("cached")})
    return rows, COLUMNS, f"make-labels: {result.inputs['out_dir']}"
