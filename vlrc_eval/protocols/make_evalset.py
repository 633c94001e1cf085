"""``vlrc-eval make-evalset``: the scored points of every frame, written once.

Per frame: the LiDAR points projected into image_2 (``p = P2 @ Tr @ [x y z 1]``, z > 0, rounded
pixel inside the image; docs/design.md section 3) with the pseudo label at their pixel, label 255
dropped (docs/design.md section 5 step 2). ``kitti-seg --evalset DIR`` then scores exactly these
points.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from ..cityscapes import CLASSES
from ..datasets.evalset import write_frame, write_manifest
from ..datasets.kitti import IMAGE_DIR, KittiDataset, dataset_fingerprint
from ..datasets.pseudo_labels import frame_labels
from ..io.evalset import EvalPoints
from ..io.images import image_hw
from ..io.tables import Column
from ..schema import Result
from .common.cache_dir import default_cache_dir
from .common.frame_range import parse_frames
from .common.progress import progress


@dataclass(frozen=True)
class MakeEvalsetJob:
    kitti: Path
    out: Path
    labels: Path | None = None
    labeler: Path | None = None
    sequences: tuple[str, ...] | None = None
    frames: str | None = None
    cache: Path | None = None
    device: str = "cpu"


def run(job: MakeEvalsetJob) -> Result:
    """Write ``OUT/SS/%06d.npz`` and ``OUT/manifest.json``.

    Returns the result envelope (docs/design.md section 7): ``metrics`` ``n_points``,
    ``n_frames``, ``n_sequences``; ``per_sequence`` ``{n_points, n_frames}``.
    """
    from ..errors import ConfigError

    if job.labels is None and job.labeler is None:
        raise ConfigError(where="make-evalset", expected="--labels LABELS or --labeler "
                          "SEG.onnx", found="neither", fix="pass the pseudo labels")
    t0 = time.perf_counter()
    labeler = None
    if job.labeler is not None:
        from ..models.onnx_model import DenseModel
        from ..models.scoring import Labeler

        from ..models.cache import OutputCache

        cache = OutputCache((Path(job.cache) if job.cache else default_cache_dir()) / "outputs")
        labeler = Labeler(DenseModel.open(job.labeler, job.device, role="labeler"), CLASSES,
                            cache)
    folder = None if labeler is not None else Path(job.labels)
    dataset = KittiDataset(job.kitti)
    seqs = list(job.sequences) if job.sequences else dataset.sequences()
    start, stop = parse_frames(job.frames)
    manifest, n_points, seq_points = {}, 0, {}
    for seq in seqs:
        sequence = dataset.sequence(seq)
        sequence.calib  # noqa: B018 - read in this order: calibration, images, length
        images = sequence.images
        n = sequence.n_frames
        frames = [f for f in range(n) if (start is None or f >= start)
                  and (stop is None or f < stop)]
        hw = None
        for f in progress(frames, f"evalset {seq}", length=len(frames)):
            if f not in images:
                from ..errors import FileFormatError

                raise FileFormatError(where=sequence.folder / IMAGE_DIR,
                                      expected=f"{f:06d}.png", found="no such file",
                                      fix="download the full sequence")
            hw = hw or image_hw(images[f])
            held = {}

            def at_pixels(uv, index):  # the labels are read after the scan
                held["labels"] = frame_labels(labeler, folder, seq, f, images[f], hw)
                return held["labels"][uv[:, 1], uv[:, 0]]

            uv, lab, z, _, _ = sequence.labelled_scan(f, at_pixels, hw)
            write_frame(job.out, seq, f, EvalPoints(uv, lab, z))
            n_points += len(lab)
            seq_points[seq] = seq_points.get(seq, 0) + len(lab)
        manifest[seq] = {"image_hw": list(hw) if hw else None, "frames": frames}
    source = {"kitti": str(job.kitti), "labels": None if folder is None else str(folder),
              "sequences_sha256": {seq: dataset_fingerprint(job.kitti, [seq]) for seq in seqs},
              "labeler_sha256": labeler.model.sha256 if labeler else None,
              "projection": f"p = P2 @ Tr @ [x y z 1], z > 0, round, inside {IMAGE_DIR}",
              "n_points": n_points}
    write_manifest(job.out, manifest, source)
    per_sequence = {s: {"n_frames": len(m["frames"]), "n_points": seq_points.get(s, 0)}
                    for s, m in manifest.items()}
    return Result(
        command="make-evalset",
        config={"frames": job.frames},
        inputs={"kitti": str(job.kitti), "labels": str(folder),
                "labeler_sha256": source["labeler_sha256"], "out_dir": str(job.out),
                "sequences": list(manifest)},
        metrics={"n_points": n_points,
                 "n_frames": sum(p["n_frames"] for p in per_sequence.values()),
                 "n_sequences": len(per_sequence)},
        per_sequence=per_sequence,
        stats={"model_runs": labeler.model_runs if labeler else 0,
               "seconds": round(time.perf_counter() - t0, 3)})


COLUMNS = [Column("sequence", "sequence", "str"), Column("n_frames", "frames", "int"),
           Column("n_points", "points", "int")]


def summary_table(result: Result) -> tuple[list[dict], list[Column], str]:
    """One row per sequence and a total row."""
    rows = [{"sequence": s, **m} for s, m in result.per_sequence.items()]
    rows.append({"sequence": "all", "n_frames": result.metrics["n_frames"],
                 "n_points": result.metrics["n_points"]})
    return rows, COLUMNS, f"make-evalset: {result.inputs['out_dir']}"
