"""``vlrc-eval consistency``."""
from __future__ import annotations

from pathlib import Path

import click

from ..datasets import kitti_names as kn

from ._common import emit, output_options, model_runtime_options


@click.command("consistency")
@click.option("--kitti", "kitti", required=True, type=click.Path(path_type=Path),
              help=f"KITTI odometry root ({kn.IMAGES_HINT.removeprefix('ROOT/')}).")
@click.option("--sequences", multiple=True,
              help="Sequences to score, e.g. 00,02 (default: every dumped sequence).")
@click.option("--pred", required=True, type=click.Path(path_type=Path),
              help="Prediction dump: folder of <seq>.npz / <seq>/ (docs/design.md section 2).")
@click.option("--model", type=click.Path(dir_okay=False, path_type=Path),
              help="Dense ONNX feature model (embeddings, e.g. CLIP- or DINO-style; sidecar "
                   "NAME.json).")
@click.option("--pairs", type=click.Choice(["window", "adjacent"]), default="window",
              show_default=True, help="Every other frame of the target's window, or (t, t+1).")
@click.option("--window", default=10, show_default=True, help="Frames per window.")
@click.option("--mask", "masks", type=click.Path(file_okay=False, path_type=Path),
              help="Validity masks DIR/<seq>/%06d.png at image size (0 = do not score).")
@click.option("--photometric", is_flag=True,
              help="Add monodepth2's SSIM + L1 photometric error on the same pixels.")
@click.option("--frames", help="Target frames START:STOP (dataset indices, STOP exclusive).")
@click.option("--frame-stride", default=1, show_default=True,
              help="Score every k-th target frame.")
@click.option("--pixel-stride", default=1, show_default=True,
              help="Score every k-th pixel of the depth grid (both axes).")
@click.option("--alpha", default=0.85, show_default=True,
              help="SSIM weight of the photometric error (monodepth2: 0.85).")
@click.option("--shard", help="Score shard I of N of the target frames (I/N); combine with "
                              "'vlrc-eval merge'.")
@output_options
@model_runtime_options
def command(kitti, sequences, pred, model, pairs, window, masks, photometric, frames,
            frame_stride, pixel_stride, alpha, cache, device, shard, fmt, output, quiet):
    """Label-free geometry score: features (and pixels) warped across views; lower is better.

    For pairs (t, s) the mean 1 - cos of the model's features at each pixel of t and at its
    warp into s with the predicted depth, pose and intrinsics (metrics.vlrc), and with
    --photometric monodepth2's SSIM + L1 error (metrics.photometric). See docs/consistency.md.
    """
    from ..protocols.consistency import job_from_options, run, summary_table

    job = job_from_options(kitti=kitti, pred=pred, sequences=sequences, model=model,
                           pairs=pairs, window=window, masks=masks, photometric=photometric,
                           frames=frames, frame_stride=frame_stride, pixel_stride=pixel_stride,
                           alpha=alpha, cache=cache, device=device, shard=shard)
    result = run(job)
    rows, columns, title = summary_table(result)
    emit(result, rows, columns, fmt, output, title, quiet)
