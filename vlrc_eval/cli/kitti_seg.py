"""``vlrc-eval kitti-seg``."""
from __future__ import annotations

from pathlib import Path

import click

from ..datasets import kitti_names as kn

from ..protocols.common.pictures import VIS_FRAMES_HELP
from ._common import (batch_option, emit, model_runtime_options, note, output_options,
                      pseudo_label_options, renamed_option)

P = click.Path(path_type=Path)


@click.command("kitti-seg")
@click.option("--kitti", required=True, type=P, help="KITTI Odometry root (sequences/SS/...).")
@click.option("--sequences", help="Comma-separated sequences, e.g. 00,08 (default: every "
              "KITTI sequence that has a dump).")
@click.option("--pred", required=True, type=P, help="Prediction dumps: PRED/<seq>.npz or "
              "PRED/<seq>/ (docs/design.md section 2).")
@click.option("--model", required=True, type=P, help="Dense vision-language model NAME.onnx "
              "(+ NAME.json sidecar), or 'labels': the label oracle (each other view's "
              "pseudo labels as one-hot logits; no network).")
@click.option("--text-embeddings", type=P, help="Class text embeddings .npz (prompts, "
              "embeddings) for an embeddings model.")
@click.option("--text-encoder", type=P, help="ONNX text encoder (with --tokenizer).")
@click.option("--tokenizer", type=P, help="tokenizer.json of the text encoder.")
@pseudo_label_options
@click.option("--evalset", type=P, help="Evaluation set from 'vlrc-eval make-evalset' "
              f"(instead of {kn.VELODYNE_DIR} + labels).")
@click.option("--classes", default="cityscapes", show_default=True,
              help="'cityscapes' or a file of 19 lines for the prompts, matched to trainIds "
                   "by their Cityscapes names (else in trainId order); a line may list "
                   "comma-separated synonyms (class logit = their maximum).")
@click.option("--prompt", default=None,
              help="Prompt template for an embeddings model's text side (default 'a photo of "
                   "a [CLASS].'); refused for a logits model (its prompts are baked in).")
@click.option("--window", default=10, show_default=True, type=int, help="Window size W.")
@click.option("--visibility", type=click.Choice(["bounds", "depth"]), default="bounds",
              show_default=True)
@click.option("--depth-ratio", default=0.25, show_default=True, type=float,
              help="r of the depth visibility test |D_s(q) - z_s| <= r D_s(q).")
@click.option("--fusion", type=click.Choice(["mean-logits", "mean-probs", "confidence", "vote"]),
              default="mean-logits", show_default=True)
@click.option("--regions", default="none", show_default=True,
              help="Pool logits inside regions before lifting: none, slic, or a folder "
                   "DIR/SS/%06d.png of integer mask ids.")
@click.option("--frames", help="Target frames START:STOP (STOP exclusive).")
@click.option("--frame-stride", default=1, show_default=True, type=int,
              help="Evaluate every k-th target frame.")
@renamed_option("--stride", "--frame-stride", "evaluate every k-th target frame")
@click.option("--shard", help="Evaluate shard I of N (I/N); combine with 'vlrc-eval merge'.")
@click.option("--cache-dtype", type=click.Choice(["float16", "float32"]), default="float16",
              show_default=True, help="How the dense model's logits are cached (part of the "
              "cache key and of the config; docs/kitti-seg.md gives the measured difference).")
@click.option("--save-clouds", type=click.Path(file_okay=False, path_type=Path),
              help="Write each target frame's lifted, labelled cloud as PLY here.")
@click.option("--save-vis", type=click.Path(file_okay=False, path_type=Path),
              help="Write pictures here: a panel of each --vis-frames frame (image, the "
                   "reference that was scored, fused prediction at the LiDAR points, depth), "
                   "confusion.png, coverage.png, class_iou.png and (with --ladder) ladder.png.")
@click.option("--vis-frames", metavar="N|LIST|all", help=VIS_FRAMES_HELP)
@click.option("--lidar-labels", type=P, help="SemanticKITTI root (ROOT/sequences/SS/labels/"
              "%06d.label): score each LiDAR point on its own real label instead of the "
              "pseudo labels (the reference scored; the pseudo labels still feed --model "
              "labels).")
@click.option("--geometry", type=click.Choice(["pred", "gt-poses", "lidar"]), default="pred",
              show_default=True, help="pred: the dump (the protocol); gt-poses: dump depth "
              "and K with the dataset's poses; lidar: the LiDAR points with the dataset's "
              "poses and P2.")
@click.option("--ladder", is_flag=True, help="Score every --geometry rung from the same model "
              "outputs and report the geometry loss mIoU(lidar) - mIoU(pred).")
@click.option("--exclude-target", is_flag=True, help="Leave the target view out of the fusion "
              "(what the other views alone say).")
@click.option("--unseen", type=click.Choice(["wrong", "ignore"]), default=None,
              help="A point no remaining view sees counts as wrong (default; OpenScene's rule) "
                   "or is left out (the label oracle's rule).")
@output_options
@model_runtime_options
@batch_option
def command(kitti, sequences, pred, model, text_embeddings, text_encoder, tokenizer, labels,
            labeler, evalset, classes, prompt, window, visibility, depth_ratio, fusion, regions,
            frames, frame_stride, cache, shard, cache_dtype, device, batch, save_clouds,
            save_vis, vis_frames, lidar_labels, geometry, ladder, exclude_target, unseen, fmt,
            output, quiet):
    """KITTI zero-shot open-vocabulary 3D segmentation (docs/design.md section 5): mIoU, mAcc.

    Lifts the LiDAR pixels of each target frame with the dump's depth and poses, fuses the
    dense model's class logits over a W-frame window and scores the argmax against the pseudo
    labels. Model outputs are cached: a second reconstruction model re-runs no network.
    """
    from ..kernels.threaded import tune_allocator
    from ..protocols.kitti_seg import job_from_options, run, summary_table

    job = job_from_options(kitti=kitti, pred=pred, model=model, sequences=sequences,
                           text_embeddings=text_embeddings, text_encoder=text_encoder,
                           tokenizer=tokenizer, labels=labels, labeler=labeler, evalset=evalset,
                           classes=classes, prompt=prompt, window=window,
                           visibility=visibility, depth_ratio=depth_ratio, fusion=fusion,
                           regions=regions, frames=frames, frame_stride=frame_stride, cache=cache,
                           shard=shard, device=device, batch=batch, save_clouds=save_clouds,
                           save_vis=save_vis, vis_frames=vis_frames, lidar_labels=lidar_labels,
                           geometry=geometry,
                           ladder=ladder, exclude_target=exclude_target, unseen=unseen,
                           cache_dtype=cache_dtype)
    tune_allocator()  # a process setting: the command's, never the library's
    result = run(job)
    for line in result.stats.get("notes", []):  # rungs a sequence could not score
        note(line, quiet)
    rows, columns, title = summary_table(result)
    emit(result, rows, columns, fmt, output, title, quiet)
