"""``vlrc-eval depth``."""
from __future__ import annotations

from pathlib import Path

import click

from ..protocols.common.pictures import VIS_FRAMES_HELP
from ._common import emit, note, sequence_options, output_options

PRESETS = ("kitti", "kitti-eigen", "nyu", "sintel", "bonn", "metric", "none")


@click.command("depth")
@click.option("--pred", "pred", required=True, type=click.Path(path_type=Path),
              help="Predicted depth: folder of per-frame files, .npz stack, dump, or folder "
                   "of sequences.")
@click.option("--gt", "gt", required=True, type=click.Path(path_type=Path),
              help="Ground-truth depth, laid out like --pred (KITTI PNG, .dpt, .pfm, npy, npz).")
@click.option("--preset", default="kitti", show_default=True,
              help=f"Published protocol: {', '.join(PRESETS)}.")
@click.option("--align", type=click.Choice(["median", "scale", "scale-shift", "none"]),
              help="Alignment of the prediction to the GT (default: the preset's).")
@click.option("--align-scope", type=click.Choice(["image", "sequence"]),
              help="Fit the alignment per image or once per sequence.")
@click.option("--min-depth", type=float, help="GT pixels must be deeper than this (m).")
@click.option("--max-depth", type=float, help="GT pixels must be nearer than this (m).")
@click.option("--crop", type=click.Choice(["garg", "eigen", "nyu", "none"]),
              help="Evaluation crop.")
@click.option("--pred-is", type=click.Choice(["depth", "disparity", "inverse-depth"]),
              help="What the prediction files hold (default depth).")
@click.option("--align-space", type=click.Choice(["depth", "disparity"]),
              help="Fit a least-squares scale/shift to depth or to disparity (default: the "
                   "prediction's own space, --pred-is).")
@click.option("--average", type=click.Choice(["image", "pixel"]),
              help="Mean of per-image metrics, or pixels pooled per sequence.")
@click.option("--gt-png-scale", type=float, help="GT PNG value per metre (KITTI 256).")
@click.option("--pred-png-scale", type=float, help="Prediction PNG value per metre.")
@click.option("--shard", help="Evaluate shard I of N (I/N); combine with 'vlrc-eval merge'.")
@click.option("--save-vis", type=click.Path(file_okay=False, path_type=Path),
              help="Write a PNG of each --vis-frames frame (prediction, GT, error map; "
                   "invalid in grey) into this folder.")
@click.option("--vis-frames", metavar="N|LIST|all", help=VIS_FRAMES_HELP)
@sequence_options
@output_options
def command(pred, gt, preset, align, align_scope, min_depth, max_depth, crop, pred_is,
            align_space, average, gt_png_scale, pred_png_scale, shard, save_vis, vis_frames,
            sequences, gt_for_all, fmt, output, quiet):
    """Depth metrics: abs_rel, sq_rel, rmse, rmse_log, log10, silog, delta1..3.

    Presets are the published protocols (docs/depth.md): kitti = monodepth2's Eigen-split
    evaluation (Garg crop, 1e-3..80 m, per-image median scaling).
    """
    from ..protocols.depth import job_from_options, run, summary_table

    result = run(job_from_options(gt=gt, pred=pred, preset=preset, align=align,
                                  align_scope=align_scope, min_depth=min_depth,
                                  max_depth=max_depth, crop=crop, pred_is=pred_is,
                                  align_space=align_space,
                                  average=average, gt_png_scale=gt_png_scale,
                                  pred_png_scale=pred_png_scale, shard=shard,
                                  save_vis=save_vis, vis_frames=vis_frames,
                                  sequences=sequences, gt_for_all=gt_for_all))
    for name, how in result.inputs.get("matched_by", {}).items():
        if how == "order":
            note(f"{name}: no frame name matches the ground truth's; frames paired in sorted "
                 "order (inputs.matched_by)", quiet)
    rows, columns, title = summary_table(result)
    emit(result, rows, columns, fmt, output, title, quiet)
