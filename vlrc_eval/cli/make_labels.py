"""``vlrc-eval make-labels``."""
from __future__ import annotations

import json
from pathlib import Path

import click

P = click.Path(path_type=Path)


@click.command("make-labels")
@click.option("--kitti", required=True, type=P, help="KITTI Odometry root.")
@click.option("--labeler", required=True, type=P, help="SegFormer-style ONNX labeller "
              "(logits (1, 19, h, w)) + optional sidecar.")
@click.option("--out", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Label folder to fill: OUT/SS/%06d.png (trainIds).")
@click.option("--sequences", help="Comma-separated sequences (default: all).")
@click.option("--frames", help="Frames START:STOP (STOP exclusive).")
@click.option("--device", type=click.Choice(["cpu", "cuda"]), default="cpu", show_default=True)
@click.option("--quiet", "-q", is_flag=True, help="No progress bars or notes.")
def command(kitti, labeler, out, sequences, frames, device, quiet):
    """Write pseudo-label PNGs (Cityscapes trainIds) with an ONNX labeller; existing files
    are kept. Prints a JSON summary."""
    from ..protocols.make_labels import MakeLabelsJob, run
    from ..protocols.progress import set_enabled

    set_enabled(not quiet)
    seqs = tuple(s.strip() for s in sequences.split(",") if s.strip()) if sequences else None
    summary = run(MakeLabelsJob(kitti=kitti, labeler=labeler, out=out, sequences=seqs,
                                frames=frames, device=device))
    click.echo(json.dumps(summary, sort_keys=True, indent=2))
