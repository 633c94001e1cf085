"""``vlrc-eval merge``."""
from __future__ import annotations

from pathlib import Path

import click

from ._common import emit, output_options


@click.command("merge")
@click.argument("results", nargs=-1, required=True, type=click.Path(path_type=Path))
@output_options
def command(results, fmt, output, quiet):
    """Combine shard results exactly from their state sums and counts.

    Refuses results of different commands or configurations.
    """
    from ..protocols.merge import job_from_options, run, summary_table

    merged = run(job_from_options(*results))
    rows, columns, title = summary_table(merged)
    emit(merged, rows, columns, fmt, output, title, quiet)
