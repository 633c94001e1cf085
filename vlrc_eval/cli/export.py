"""``vlrc-eval export clipseg|segformer|maskclip|clip-text``: real checkpoints as ONNX files
the toolkit reads (docs/models.md). Needs the ``export`` extra (torch, transformers)."""
from __future__ import annotations

import json
from pathlib import Path

import click

OUT = click.Path(dir_okay=False, path_type=Path)


def _weights(func):
    return click.option("--weights", required=True, metavar="DIR|HUB_ID",
                        help="Checkpoint folder (config.json + weights), or a HuggingFace hub "
                             "id (resolved by transformers; HF_HUB_OFFLINE=1 keeps to the "
                             "local cache).")(func)


def _out(func):
    return click.option("-o", "--output", required=True, type=OUT,
                        help="The NAME.onnx to write (sidecar NAME.json beside it).")(func)


def _classes(func):
    func = click.option("--prompt", default="a photo of a [CLASS].", show_default=True,
                        help="Prompt template; [CLASS] is replaced by each class name.")(func)
    return click.option("--classes", default="cityscapes", show_default=True,
                        help="'cityscapes' or a file of 19 lines (trainId order); a line may "
                             "list comma-separated synonyms, one output channel each.")(func)


def _print(summary: dict) -> None:
    click.echo(json.dumps(summary, indent=2, sort_keys=True))


@click.group("export")
def command():
    """Export the paper's models (CLIPSeg, SegFormer, MaskCLIP-style CLIP, CLIP text) to
    ONNX + sidecar, checked against torch and opened with the toolkit's loader."""


@command.command("clipseg")
@_weights
@_classes
@click.option("--tiling", type=click.Choice(["stretch", "slide"]), default="stretch",
              show_default=True, help="stretch: the image to 352x352 (the transformers "
              "processor); slide: keep-ratio to height 352, 352x352 windows, stride 234.")
@_out
def clipseg_command(weights, classes, prompt, tiling, output):
    """CLIPSeg (CIDAS/clipseg-rd64-refined): one logit channel per prompt."""
    from ..export import clipseg
    from ..protocols.kitti_seg import classes_option

    _print(clipseg.export(weights, output, classes_option(classes), prompt, tiling))


@command.command("segformer")
@_weights
@click.option("--classes", default=None, help="'cityscapes' or a file of names, when the "
              "checkpoint's id2label does not name the 19 Cityscapes classes.")
@click.option("--tiling", type=click.Choice(["slide", "stretch"]), default="slide",
              show_default=True, help="slide: mmseg's Cityscapes test pipeline (keep-ratio "
              "to 2048x1024, 1024x1024 windows, stride 768); stretch: the native image.")
@_out
def segformer_command(weights, classes, tiling, output):
    """SegFormer labeler (nvidia/segformer-b5-finetuned-cityscapes-1024-1024)."""
    from ..export import segformer
    from ..protocols.kitti_seg import classes_option

    names = None if classes is None else classes_option(classes)
    _print(segformer.export(weights, output, names, tiling))


@command.command("maskclip")
@_weights
@_classes
@click.option("--short-side", default=448, show_default=True, type=click.IntRange(min=16),
              help="Keep-ratio resize of the image's short side (sidecar scale).")
@_out
def maskclip_command(weights, classes, prompt, short_side, output):
    """MaskCLIP-style dense CLIP embeddings + NAME_text.npz of the class prompts."""
    from ..export import maskclip
    from ..protocols.kitti_seg import classes_option

    _print(maskclip.export(weights, output, classes_option(classes), prompt, short_side))


@command.command("clip-text")
@_weights
@_out
def clip_text_command(weights, output):
    """CLIP text encoder + NAME_tokenizer.json (for query and --text-encoder)."""
    from ..export import clip_text

    _print(clip_text.export(weights, output))
