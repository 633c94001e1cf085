"""``vlrc-eval make-evalset``."""
from __future__ import annotations

from pathlib import Path

import click

from ..protocols.common.options import parse_sequences
from ._common import emit, model_runtime_options, output_options, renamed_option

P = click.Path(path_type=Path)


@click.command("make-evalset")
@click.option("--kitti", required=True, type=P, help="KITTI Odometry root.")
@click.option("--out-dir", "out", required=True,
              type=click.Path(file_okay=False, path_type=Path),
              help="Evaluation-set folder: OUT_DIR/SS/%06d.npz + OUT_DIR/manifest.json.")
@renamed_option("--out", "--out-dir", "the evaluation-set folder; -o/--output is the result "
                "JSON")
@click.option("--labels", type=P, help="Pseudo labels to read: a folder LABELS/SS/%06d.png of "
              "trainIds (docs/index.md 'Labels: four names').")
@click.option("--labeler", type=P, help="Pseudo labeler ONNX (SegFormer style): labels each "
              "image once, kept in the cache (--cache), keyed by content (instead of --labels).")
@click.option("--sequences", help="Comma-separated sequences (default: all).")
@click.option("--frames", help="Frames START:STOP (STOP exclusive).")
@output_options
@model_runtime_options
def command(kitti, out, labels, labeler, sequences, frames, cache, device, fmt, output, quiet):
    """Write, per frame, the LiDAR pixels and pseudo labels that kitti-seg scores (uv, labels,
    z), so the evaluation set can be built once, shared and versioned."""
    from ..protocols.make_evalset import MakeEvalsetJob, run, summary_table

    result = run(MakeEvalsetJob(kitti=kitti, out=out, labels=labels, labeler=labeler,
                                sequences=parse_sequences(sequences), frames=frames,
                                cache=cache, device=device))
    rows, columns, title = summary_table(result)
    emit(result, rows, columns, fmt, output, title, quiet)
