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
    from ..io.results import read_result
    from ..protocols.registry import protocol_module

    from ..protocols.merging import check_mergeable

    loaded = [read_result(p) for p in results]
    check_mergeable(loaded, loaded[0].command, names=results)  # errors name the file
    module = protocol_module(loaded[0].command)
    merged = module.merge_results(loaded)
    rows, columns, title = module.summary_table(merged)
    emit(merged, rows, columns, fmt, output, title, quiet)
