"""``vlrc-eval check PRED``."""
from __future__ import annotations

import sys
from pathlib import Path

import click

from ._common import emit, output_options, model_runtime_options


@click.command("check")
@click.argument("pred", type=click.Path(path_type=Path))
@click.option("--kitti", "kitti", type=click.Path(path_type=Path),
              help="KITTI odometry root: check frames and resolution against it and test the "
                   "conventions on its images (else by depth agreement only).")
@click.option("--sequences", multiple=True, help="Sequences to check, e.g. 00,02 (default: "
                                                  "every dumped sequence).")
@click.option("--model", type=click.Path(dir_okay=False, path_type=Path),
              help="Dense ONNX feature model: add the feature score to the convention tests.")
@click.option("--test-pairs", default=6, show_default=True,
              help="Frame pairs per sequence for the convention tests.")
@click.option("--gap", default=1, show_default=True, help="Frame distance of those pairs.")
@click.option("--margin", default=0.15, show_default=True,
              help="Relative score drop that makes a fix a finding.")
@click.option("--max-frames", default=200, show_default=True,
              help="Depth maps inspected per sequence, evenly spread (0 = all).")
@click.option("--no-conventions", is_flag=True, help="Only the structural checks.")
@output_options
@model_runtime_options
def command(pred, kitti, sequences, model, cache, device, test_pairs, gap, margin, max_frames,
            no_conventions, fmt, output, quiet):
    """Validate a prediction dump and detect convention mistakes (exit 1 when unusable).

    Shapes, dtypes, finite values, rotations, frame counts, resolution and plausible
    intrinsics; then scores the classic mistakes (world-to-camera poses, disparity as depth,
    intrinsics for another resolution or normalised, OpenGL axes): with --kitti by the
    photometric (and, with --model, feature) consistency on the images, without it by the
    depth agreement between views. See docs/check.md.
    """
    from ..protocols.check import job_from_options, run, summary_table

    result = run(job_from_options(pred, kitti=kitti, sequences=sequences, model=model,
                                  cache=cache, device=device, test_pairs=test_pairs, gap=gap,
                                  margin=margin, max_frames=max_frames,
                                  no_conventions=no_conventions))
    rows, columns, title = summary_table(result)
    emit(result, rows, columns, fmt, output, title, quiet)
    if not result.metrics["usable"]:
        _echo_verdict(pred, result)
        # SystemExit, not ctx.exit: with standalone_mode=False (our entry point, the Python
        # API, tests) click returns ctx.exit's code instead of raising it; SystemExit ends
        # the command with status 1 however it was called.
        sys.exit(1)


def _echo_verdict(pred, result) -> None:
    """The one ``error:`` line of an unusable dump: its first error finding and fix."""
    from ..protocols.check import findings_of

    errors = [f for f in findings_of(result) if f.severity == "error"]
    first = errors[0] if errors else None
    # the dump is named once, in front; another file a finding is about is named with it
    what = "not usable" if first is None else (
        first.message if first.where in (None, str(pred)) else first.text())
    seq = f" (sequence {first.sequence})" if first and first.sequence else ""
    more = f" and {len(errors) - 1} more error(s) in the table" if len(errors) > 1 else ""
    fix = (first.fix if first and first.fix else "see the table").rstrip(".")
    click.echo(" ".join(f"error: {pred}: not usable{seq}: {what}{more}. Fix: {fix}".split()),
               err=True)
