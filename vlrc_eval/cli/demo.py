"""``vlrc-eval demo``: the toolkit end to end on data it generates itself."""
from __future__ import annotations

from pathlib import Path

import click

from ._common import FORMATS


@click.command("demo")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path),
              default=Path("vlrc-eval-demo"), show_default=True,
              help="Folder for the generated data and results (reused when present).")
@click.option("--format", "fmt", type=click.Choice(FORMATS), default="table", show_default=True)
@click.option("--quiet", "-q", is_flag=True, help="No notes on stderr.")
def command(out, fmt, quiet):
    """Generate a small KITTI-like depth example and evaluate it with the kitti preset."""
    from ..io.results import write_result
    from ..io.tables import render_table
    from ..protocols.depth import DepthConfig, DepthJob, run, summary_table
    from ..protocols.depth_example import write_example

    gt_dir, pred_dir = out / "gt", out / "pred"
    if not (gt_dir.is_dir() and pred_dir.is_dir() and any(gt_dir.iterdir())):
        gt_dir, pred_dir = write_example(out)
    result = run(DepthJob(gt=gt_dir, pred=pred_dir, config=DepthConfig.from_preset("kitti"),
                          save_vis=out / "vis"))
    write_result(result, out / "depth.json")
    rows, columns, title = summary_table(result)
    if fmt == "json":
        click.echo(result.to_json(), nl=False)
    else:
        click.echo(render_table(rows, columns, fmt, title=title if fmt == "table" else None),
                   nl=False)
    if not quiet:
        click.echo(f"\nwrote {out / 'depth.json'} and pictures in {out / 'vis'}\n"
                   f"your own data: vlrc-eval depth --gt GT_DIR --pred PRED_DIR --preset kitti "
                   f"-o result.json", err=True)
