"""``vlrc-eval make-evalset``."""
from __future__ import annotations

import json
from pathlib import Path

import click

P = click.Path(path_type=Path)


@click.command("make-evalset")
@click.option("--kitti", required=True, type=P, help="KITTI Odometry root.")
@click.option("--out", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Evaluation-set folder: OUT/SS/%06d.npz + OUT/manifest.json.")
@click.option("--labels", type=P, help="Pseudo-label folder LABELS/SS/%06d.png.")
@click.option("--labeler", type=P, help="ONNX labeller (labels made once, cached).")
@click.option("--sequences", help="Comma-separated sequences (default: all).")
@click.option("--frames", help="Frames START:STOP (STOP exclusive).")
@click.option("--cache", type=P, help="Cache folder (labels made by --labeler).")
@click.option("--device", type=click.Choice(["cpu", "cuda"]), default="cpu", show_default=True)
@click.option("--quiet", "-q", is_flag=True, help="No progress bars or notes.")
def command(kitti, out, labels, labeler, sequences, frames, cache, device, quiet):
    """Write, per frame, the LiDAR pixels and pseudo labels that kitti-seg scores (uv, labels,
    z), so the evaluation set can be built once, shared and versioned."""
    from ..protocols.make_evalset import MakeEvalsetJob, run
    from ..protocols.progress import set_enabled

    set_enabled(not quiet)
    seqs = tuple(s.strip() for s in sequences.split(",") if s.strip()) if sequences else None
    summary = run(MakeEvalsetJob(kitti=kitti, out=out, labels=labels, labeler=labeler,
                                 sequences=seqs, frames=frames, cache=cache, device=device))
    click.echo(json.dumps(summary, sort_keys=True, indent=2))
