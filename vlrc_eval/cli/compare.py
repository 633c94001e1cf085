"""``vlrc-eval compare``."""
from __future__ import annotations

from pathlib import Path

import click

from ._common import FORMATS


@click.command("compare")
@click.argument("base", type=click.Path(path_type=Path))
@click.argument("new", type=click.Path(path_type=Path))
@click.option("--tol", "tols", multiple=True, metavar="KEY=VALUE",
              help="Tolerance of metric KEY (a name or a pattern such as 'ate_*' or '*'): "
                   "a number is absolute, a percentage relative to BASE (abs_rel=0.002, "
                   "ate_rmse=1%). Repeatable; the last match wins.")
@click.option("--higher-is-better", "higher", multiple=True, metavar="KEY",
              help="Metric KEY (or pattern) improves when it grows. Repeatable.")
@click.option("--lower-is-better", "lower", multiple=True, metavar="KEY",
              help="Metric KEY (or pattern) improves when it shrinks. Repeatable.")
@click.option("--force", is_flag=True,
              help="Compare results of different commands or configurations anyway "
                   "(their shared metrics).")
@click.option("--allow-subset", is_flag=True,
              help="NEW may cover less than BASE (fewer sequences, frames, poses, points or "
                   "pixels); then only what both cover is compared. Without it, that fails.")
@click.option("--levels", default="overall,sequence,class", show_default=True,
              help="Which metrics to compare: overall, sequence, class (comma-separated).")
@click.option("--only-changes", is_flag=True, help="Print only the rows that are not ok.")
@click.option("--format", "fmt", type=click.Choice(FORMATS), default="table", show_default=True,
              help="What to print on stdout.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path),
              help="Write the comparison JSON here (atomically).")
@click.option("--quiet", "-q", is_flag=True, help="No notes on stderr.")
def command(base, new, tols, higher, lower, force, allow_subset, levels, only_changes, fmt,
            output, quiet):
    """Compare result NEW with baseline BASE; exit 1 when a metric regressed.

    BASE and NEW are two result JSON files, or two folders: then every result under BASE is
    compared with the file of the same relative path under NEW. Every metric both share is
    compared (overall, per sequence, per class) by its direction and tolerance
    (docs/compare.md); a change within tolerance is ok.
    """
    from ..io.results import write_result
    from ..io.tables import render_table
    from ..protocols.compare import (CompareConfig, compare_paths, parse_tolerance_options,
                                     regressed, summary_table)
    from ._common import note

    directions = tuple((k, "higher") for k in higher) + tuple((k, "lower") for k in lower)
    config = CompareConfig(tolerances=parse_tolerance_options(tols), directions=directions,
                           force=force, allow_subset=allow_subset,
                           levels=tuple(x.strip() for x in levels.split(",") if x.strip()))
    result = compare_paths(base, new, config)
    if output is not None:
        write_result(result, output)
    if fmt == "json":
        click.echo(result.to_json(), nl=False)
    else:
        rows, columns, title = summary_table(result, only_changes, raw=fmt == "csv")
        click.echo(render_table(rows, columns, fmt, title=title if fmt == "table" else None),
                   nl=False)
    for warning in result.stats.get("warnings", []):
        note(warning, quiet)
    for label, key in (("only in BASE", "only_base"), ("only in NEW", "only_new")):
        items = result.state.get(key, [])
        if items:
            note(f"{len(items)} metric(s) {label}, not compared: {', '.join(items[:6])}"
                 f"{' ...' if len(items) > 6 else ''}", quiet)
    unknown = sorted({r["metric"] for r in result.state["rows"] if r["status"] == "unknown"})
    if unknown:
        note(f"direction unknown for {', '.join(unknown[:6])}: shown, not judged; name it with "
             "--higher-is-better KEY or --lower-is-better KEY", quiet)
    lost = result.state.get("coverage_lost", [])
    if lost and allow_subset:
        note(f"NEW covers less than BASE ({'; '.join(lost[:4])}"
             f"{' ...' if len(lost) > 4 else ''}): only what both cover was compared", quiet)
    if regressed(result):
        n = result.metrics["n_regressed"]
        if result.metrics.get("covers_less"):
            click.echo(f"regressed: NEW covers less than BASE ({'; '.join(lost[:4])}"
                       f"{' ...' if len(lost) > 4 else ''}); pass --allow-subset to compare "
                       "only what both cover", err=True)
        if n:
            click.echo(f"regressed: {n} metric(s) got worse beyond tolerance", err=True)
        # SystemExit, not ctx.exit: with standalone_mode=False (our entry point, the Python
        # API, tests) click returns ctx.exit's code instead of raising it; SystemExit ends
        # the command with status 1 however it was called.
        raise SystemExit(1)
