"""``vlrc-eval make-gt``: benchmark ground truth from raw datasets."""
from __future__ import annotations

from pathlib import Path

import click

from ._common import emit, output_options


@click.group("make-gt")
def command():
    """Write a benchmark's ground-truth files from the raw dataset (docs/benchmarks.md)."""


@command.command("scannet")
@click.option("--scans", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="ScanNet's scans/ folder (scene folders; the label tsv here or one up).")
@click.option("--benchmark", "bench", default="scannet20", show_default=True,
              type=click.Choice(("scannet20", "scannet200")), help="Which label ids to write.")
@click.option("--out-dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Writes semantic/<scene>.txt and instance/<scene>.txt here.")
@output_options
def scannet(scans, bench, out_dir, fmt, output, quiet):
    """Per-vertex semantic and instance ground truth of ScanNet scenes, as ScanNet's
    export_train_mesh_for_evaluation.py builds them."""
    from ..protocols.make_gt import job_from_options, run, summary_table

    result = run(job_from_options(scans=scans, out_dir=out_dir, benchmark=bench))
    rows, columns, title = summary_table(result)
    emit(result, rows, columns, fmt, output, title, quiet)
