"""``vlrc-eval pose``."""
from __future__ import annotations

from pathlib import Path

import click

from ..datasets import kitti_names as kn

from ._common import emit, note, output_options, renamed_option, sequence_options

PRESETS = ("none", "monst3r", "kitti-odometry", "vggt-co3d")
FORMATS = ("tum", "kitti", "kitti-indexed", "npy", "dump", "co3d")


@click.command("pose")
@click.option("--gt", "gt", required=True, type=click.Path(path_type=Path),
              help="Ground truth: TUM / KITTI text, .npy (N, 4, 4), a KITTI ROOT, or a folder "
                   "of <seq> trajectories.")
@click.option("--pred", "pred", required=True, type=click.Path(path_type=Path),
              help="Estimate: TUM / KITTI (12 or 13 values a row) text, .npy, a prediction "
                   "dump, or a folder of them named by sequence.")
@click.option("--preset", default="none", show_default=True,
              help=f"Published protocol: {', '.join(PRESETS)} (docs/pose.md).")
@click.option("--align", type=click.Choice(["sim3", "se3", "scale", "origin", "none"]),
              help="Alignment of the estimate (default: the preset's; none preset: sim3).")
@click.option("--delta", type=float, help="RPE pair distance (default 1).")
@click.option("--delta-unit", type=click.Choice(["frames", "m"]),
              help="Unit of --delta: frames or metres of path.")
@click.option("--all-pairs/--consecutive-pairs", "all_pairs", default=None,
              help="RPE over every start frame, or over consecutive non-overlapping pairs.")
@click.option("--max-time-diff", type=float, help="TUM association: max stamp difference (s).")
@click.option("--kitti-segments/--no-kitti-segments", default=None,
              help="Also KITTI t_err / r_err over 100..800 m segments.")
@click.option("--match", type=click.Choice(["time", "index-if-same-length"]),
              help="Pair equal-length trajectories row by row first (MonST3R) or by time.")
@click.option("--gt-format", type=click.Choice(FORMATS), help="Override the detected format.")
@click.option("--pred-format", type=click.Choice(FORMATS), help="Override the detected format.")
@click.option("--calib", type=click.Path(path_type=Path),
              help=f"KITTI {kn.CALIB_FILE} (or KITTI ROOT) to move camera-0 GT to camera 2 "
                   "for dumps.")
@click.option("--dump-camera", type=click.Choice(["P2", "P0"]),
              help="Camera a dump's poses describe on KITTI (default P2: GT is converted).")
@click.option("--auc/--no-auc", "auc", default=None,
              help="Also the relative pose accuracy: RRA / RTA @3/5/15/30 and AUC@30/15/5/3 "
                   "over frame pairs (VGGT's CO3D evaluation).")
@click.option("--auc-fold/--no-auc-fold", "auc_fold", default=None,
              help="Fold the translation direction ambiguity, min(theta, 180 - theta) "
                   "(VGGT; default), or not.")
@click.option("--max-gap", type=int, help="AUC pairs at most this many frames apart "
              "(default: every pair).")
@click.option("--frames", help="AUC frames: the range START:STOP of frame indices (STOP "
              "exclusive).")
@click.option("--sample-frames", type=int, help="AUC frames: draw N at random (VGGT: 10), "
              "with --seed.")
@click.option("--seed", type=int, help="Seed of --sample-frames (default 0).")
@click.option("--quat-order", type=click.Choice(["wxyz", "xyzw"]),
              help="Quaternion order of the prediction's 8-value rows (default: TUM's xyzw; "
                   "MonST3R/CUT3R's own pred_traj.txt: wxyz with --preset monst3r).")
@click.option("--shard", help="Evaluate shard I of N of the sequences (I/N).")
@click.option("--save-vis", type=click.Path(file_okay=False, path_type=Path),
              help="Write per sequence SEQ.png (the trajectory coloured by APE), SEQ_ape.png "
                   "(APE over time) and SEQ_rpe.png (RPE per pair) into this folder.")
@click.option("--plot-plane", type=click.Choice(["xy", "xz", "yz"]), default="xz",
              show_default=True, help="With --save-vis: the plane of the trajectory picture "
              "(first axis horizontal, as evo's plot modes; xz = KITTI's ground plane).")
@renamed_option("--plot", "--save-vis", "the folder for the pictures, as in depth and "
                "kitti-seg")
@sequence_options
@output_options
def command(gt, pred, preset, align, delta, delta_unit, all_pairs, max_time_diff,
            kitti_segments, match, gt_format, pred_format, calib, dump_camera, quat_order, auc,
            auc_fold, max_gap, frames, sample_frames, seed, shard, save_vis, plot_plane,
            sequences, gt_for_all, fmt, output, quiet):
    """Camera motion: ATE, RPE (evo's definitions) and KITTI t_err / r_err.

    Presets (docs/pose.md): monst3r = MonST3R / CUT3R's evo-based pose table (Sim(3), delta 1,
    all pairs, RMSE, mean over sequences); kitti-odometry = KITTI devkit segments; vggt-co3d =
    VGGT's relative pose accuracy (AUC@30) over every pair of 10 frames drawn per sequence.
    """
    from ..protocols.pose import job_from_options, run, summary_table

    result = run(job_from_options(gt=gt, pred=pred, preset=preset, align=align, delta=delta,
                                  delta_unit=delta_unit, all_pairs=all_pairs,
                                  max_time_diff=max_time_diff, kitti_segments=kitti_segments,
                                  match=match, gt_format=gt_format, pred_format=pred_format,
                                  calib=calib, dump_camera=dump_camera,
                                  quat_order=quat_order, shard=shard,
                                  plot=save_vis, plot_plane=plot_plane, sequences=sequences,
                                  gt_for_all=gt_for_all, auc=auc, auc_fold=auc_fold,
                                  max_gap=max_gap, frames=frames, sample_frames=sample_frames,
                                  seed=seed))
    for name, info in result.inputs.get("sequences", {}).items():
        if info.get("gt_camera"):
            note(f"{name}: ground truth moved to {info['gt_camera']}", quiet)
        if info.get("gt_duplicate_stamps"):
            note(f"{name}: the ground truth repeats {info['gt_duplicate_stamps']} timestamp(s); "
                 "associated like evo", quiet)
    rows, columns, title = summary_table(result)
    emit(result, rows, columns, fmt, output, title, quiet)
