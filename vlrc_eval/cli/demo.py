"""``vlrc-eval demo``: the toolkit end to end on a street it generates itself."""
from __future__ import annotations

from pathlib import Path

import click

from ..datasets import kitti_names as kn

from ._common import FORMATS, renamed_option


@click.command("demo")
@click.option("--out-dir", "out", type=click.Path(file_okay=False, path_type=Path),
              default=Path("vlrc-eval-demo"), show_default=True,
              help="Folder for the generated data and results (the sequence is reused when "
                   "present).")
@renamed_option("--out", "--out-dir", "the folder for the generated data and results")
@click.option("--n-frames", default=40, show_default=True, help="Frames to generate.")
@renamed_option("--frames", "--n-frames", "the number of frames to generate; --frames is a "
                "START:STOP range")
@click.option("--width", default=620, show_default=True,
              help=f"{kn.IMAGE_DIR} width (half KITTI's 1241, to keep the demo short).")
@click.option("--height", default=188, show_default=True, help=f"{kn.IMAGE_DIR} height.")
@click.option("--seed", default=0, show_default=True, help="Street layout and noise.")
@click.option("--format", "fmt", type=click.Choice(FORMATS), default="table", show_default=True)
@click.option("--quiet", "-q", is_flag=True, help="No notes on stderr.")
def command(out, n_frames, width, height, seed, fmt, quiet):
    """Generate a ray-cast street (vlrc-eval synth), derive prediction dumps from its ground
    truth (exact, pose noise, depth noise, scale drift, focal error, world-to-camera poses) and
    run kitti-seg, depth, pose and intrinsics on each: one table row per dump.
    """
    from ..io.tables import render_table
    from ..protocols.demo import DemoConfig, DemoJob, run, summary_table
    from ..kernels.threaded import tune_allocator
    from ..protocols.common.progress import set_enabled

    set_enabled(not quiet)
    tune_allocator()  # the demo runs kitti-seg: the same process setting as that command
    outcome = run(DemoJob(out, DemoConfig(frames=n_frames, width=width, height=height,
                                          seed=seed)))
    rows, columns, title = summary_table(outcome.rows)
    if fmt == "json":
        click.echo(outcome.summary.to_json(), nl=False)
    else:
        click.echo(render_table(rows, columns, fmt, title=title if fmt == "table" else None),
                   nl=False)
    if quiet:
        return
    p = outcome.paths
    stats = outcome.summary.stats
    lines = [
        "",
        f"demo: {stats['seconds']:.1f} s ("
        f"{'sequence generated' if stats['generated'] else 'sequence reused'}, every command "
        "and picture included)",
        "What the rows are: " + "; ".join(f"{r['dump']} = {r['what']}" for r in outcome.rows)
        + ".",
        "Better geometry fuses the views better: exact scores the highest mIoU, the "
        "world-to-camera dump the lowest.",
        f"Catch that mistake before evaluating: vlrc-eval check {p['dumps']}/world-to-camera "
        f"--kitti {p['kitti']}",
        "",
        "Open:",
        f"  {p['report']}   the table, charts and pictures in one page "
        f"({p['report_bytes'] / 1e6:.1f} MB, offline)",
        f"  {p['pictures']}/         frame, labels and the fused cloud of every dump (PNG)",
        f"  {p['pose_plots']}/    trajectories (xz plane, coloured by APE), APE over time, "
        "RPE per pair",
        f"  {p['seg_pictures']}/     exact dump: input | labels | fused 3D prediction | depth, "
        "and the confusion matrix",
        f"  {p['query']}/car/panel.png   \"car\" queried in 3D: frame, cloud, heat map, depth",
        f"  {p['cloud']}   labelled PLY (MeshLab, CloudCompare, Open3D)",
        f"  {p['results']}/          every result JSON ({p['summary'].name}: this table)",
        "",
        "Your own data (KITTI Odometry and your model's dumps, docs/design.md section 2):",
        "  vlrc-eval kitti-seg --kitti KITTI_ROOT --sequences 00 --pred YOUR_DUMPS "
        "--model CLIP.onnx --text-embeddings E.npz --labeler SEGFORMER.onnx -o seg.json",
        "  vlrc-eval depth --gt GT_DEPTH --pred YOUR_DUMPS/00 --preset kitti -o depth.json",
        f"  vlrc-eval pose --gt KITTI_{kn.POSES_HINT.replace('SS', '00')} --pred YOUR_DUMPS/00 "
        "-o pose.json",
        f"  vlrc-eval intrinsics --gt KITTI_{kn.CALIB_HINT.replace('SS', '00')} "
        "--pred YOUR_DUMPS/00 "
        "-o intrinsics.json",
        f"  (the same commands on this demo: --kitti {p['kitti']} --pred {p['dumps']}/exact "
        f"--model {p['models']}/synth_clip.onnx --text-embeddings "
        f"{p['models']}/synth_clip_text.npz --labels {p['kitti']}/labels)",
    ]
    click.echo("\n".join(lines), err=True)
