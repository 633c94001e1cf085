"""``vlrc-eval label-agreement``."""
from __future__ import annotations

from pathlib import Path

import click

from ._common import emit, model_runtime_options, output_options, pseudo_label_options

P = click.Path(path_type=Path)


@click.command("label-agreement")
@click.option("--kitti", required=True, type=P, help="KITTI Odometry root (sequences/SS/...).")
@click.option("--lidar-labels", required=True, type=P, help="SemanticKITTI root: "
              "ROOT/sequences/SS/labels/%06d.label (may be the KITTI root).")
@pseudo_label_options
@click.option("--sequences", help="Comma-separated sequences (default: every KITTI sequence "
              "with SemanticKITTI labels).")
@click.option("--frames", help="Frames START:STOP (STOP exclusive).")
@click.option("--frame-stride", default=1, show_default=True, type=int,
              help="Compare every k-th frame.")
@click.option("--shard", help="Compare shard I of N (I/N); combine with 'vlrc-eval merge'.")
@output_options
@model_runtime_options
def command(kitti, lidar_labels, labels, labeler, sequences, frames, frame_stride, shard, cache,
            device, fmt, output, quiet):
    """Pseudo labels against SemanticKITTI's real LiDAR labels: per-class IoU and accuracy at
    the projected LiDAR points (how good kitti-seg's reference is; docs/kitti-seg.md)."""
    from ..protocols.label_agreement import job_from_options, run, summary_table

    job = job_from_options(kitti=kitti, lidar_labels=lidar_labels, labels=labels,
                           labeler=labeler, sequences=sequences, frames=frames,
                           frame_stride=frame_stride, shard=shard, cache=cache, device=device)
    result = run(job)
    rows, columns, title = summary_table(result)
    emit(result, rows, columns, fmt, output, title, quiet)
