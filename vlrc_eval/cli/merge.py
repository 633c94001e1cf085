"""``vlrc-eval merge``."""
from __future__ import annotations

from pathlib import Path

import click

from ._common import emit, output_options


@click.command("merge")
@click.argument("results", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--partial", is_flag=True,
              help='Accept shards that do not cover every listed frame; the result is marked '
                   '"partial": true.')
@output_options
def command(results, partial, fmt, output, quiet):
    """Combine shard results exactly from their state sums and counts.

    Refuses results of different commands, configurations, models, data or sequence lists,
    overlapping shards, and (without --partial) a merge that misses listed frames.
    """
    from ..protocols.merge import job_from_options, run, summary_table

    merged = run(job_from_options(*results, partial=partial))
    rows, columns, title = summary_table(merged)
    emit(merged, rows, columns, fmt, output, title, quiet)
