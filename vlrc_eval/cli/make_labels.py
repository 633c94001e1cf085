"""``vlrc-eval make-labels``."""
from __future__ import annotations

from pathlib import Path

import click

from ..protocols.common.options import parse_sequences
from ._common import batch_option, device_option, emit, output_options, renamed_option

P = click.Path(path_type=Path)


@click.command("make-labels")
@click.option("--kitti", required=True, type=P, help="KITTI Odometry root.")
@click.option("--labeler", required=True, type=P, help="SegFormer-style ONNX labeler "
              "(logits (1, 19, h, w)) + optional sidecar; its labels live in the cache, this "
              "command exports them as a --labels folder (docs/index.md 'Labels: four names').")
@click.option("--out-dir", "out", required=True,
              type=click.Path(file_okay=False, path_type=Path),
              help="Label folder to write (an export, never read back): OUT_DIR/SS/%06d.png "
                   "(trainIds).")
@renamed_option("--out", "--out-dir", "the label folder to fill; -o/--output is the result JSON")
@click.option("--sequences", help="Comma-separated sequences (default: all).")
@click.option("--frames", help="Frames START:STOP (STOP exclusive).")
@click.option("--cache", type=click.Path(file_okay=False, path_type=Path),
              help="Model output cache folder (default $VLRC_EVAL_CACHE or ~/.cache/vlrc-eval);"
                   " labels are cached by the labeler's and the image's content.")
@output_options
@device_option
@batch_option
def command(kitti, labeler, out, sequences, frames, cache, device, batch, fmt, output, quiet):
    """Export pseudo-label PNGs (Cityscapes trainIds) of an ONNX labeler: every chosen frame's
    PNG is written; the labels come from the content-keyed model output cache. Prints how many
    frames each sequence has, computed now or taken from the cache."""
    from ..protocols.make_labels import MakeLabelsJob, run, summary_table

    result = run(MakeLabelsJob(kitti=kitti, labeler=labeler, out=out,
                               sequences=parse_sequences(sequences), frames=frames,
                               device=device, batch=batch, cache=cache))
    rows, columns, title = summary_table(result)
    emit(result, rows, columns, fmt, output, title, quiet)
