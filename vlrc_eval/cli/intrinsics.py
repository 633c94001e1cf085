"""``vlrc-eval intrinsics``."""
from __future__ import annotations

from pathlib import Path

import click

from ..datasets import kitti_names as kn

from ._common import emit, sequence_options, note, output_options

FORMATS = ("sintel", "kitti-calib", "npy", "text", "dump")


@click.command("intrinsics")
@click.option("--gt", "gt", required=True, type=click.Path(path_type=Path),
              help=f"Ground truth: Sintel .cam folder, KITTI {kn.CALIB_FILE} / ROOT, .npy or text "
                   "(fx fy cx cy a line), or a folder of them by sequence.")
@click.option("--pred", "pred", required=True, type=click.Path(path_type=Path),
              help="Prediction: a dump (K of its depth grid), .npy or text, or a folder.")
@click.option("--gt-format", type=click.Choice(FORMATS), help="Override the detected format.")
@click.option("--pred-format", type=click.Choice(FORMATS), help="Override the detected format.")
@click.option("--camera", default="P2", show_default=True,
              help=f"KITTI projection whose K a {kn.CALIB_FILE} gives.")
@click.option("--gt-size", help="GT image size WxH (default: from the files; Sintel 1024x436).")
@click.option("--pred-size", help="Size WxH the predicted K is for (default: a dump's depth "
                                  "grid; text/npy: required, never assumed).")
@click.option("--preprocess", type=click.Choice(["vggt-crop", "vggt-pad", "dust3r-512",
                                                 "dust3r-224", "none"]),
              help="How the model's loader cut the --pred-size grid from the image (as "
                   "convert --preprocess); required when the aspect ratios differ by > 3 %.")
@click.option("--shard", help="Evaluate shard I of N of the sequences (I/N).")
@sequence_options
@output_options
def command(gt, pred, gt_format, pred_format, camera, gt_size, pred_size, preprocess, shard,
            sequences,
            gt_for_all, fmt, output, quiet):
    """Focal-length error: AFE (px; fx, fy and their mean) and RFE = AFE / f_gt.

    A prediction at another resolution is compared after scaling its K to the GT image size;
    the output says which (docs/intrinsics.md).
    """
    from ..protocols.intrinsics import job_from_options, run, summary_table

    result = run(job_from_options(gt=gt, pred=pred, gt_format=gt_format,
                                  pred_format=pred_format, camera=camera, gt_size=gt_size,
                                  pred_size=pred_size, preprocess=preprocess, shard=shard,
                                  sequences=sequences, gt_for_all=gt_for_all))
    for name, info in result.inputs.get("sequences", {}).items():
        note(f"{name}: {info['scaling']}", quiet)
    rows, columns, title = summary_table(result)
    emit(result, rows, columns, fmt, output, title, quiet)
