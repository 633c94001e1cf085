"""``vlrc-eval query``."""
from __future__ import annotations

from pathlib import Path

import click

from ..datasets import kitti_names as kn

from ..protocols.common.options import parse_sequences
from ._common import emit, model_runtime_options, note, output_options, renamed_option


@click.command("query")
@click.option("--kitti", "kitti", required=True, type=click.Path(path_type=Path),
              help=f"KITTI odometry root ({kn.IMAGES_HINT}, {kn.CALIB_FILE}, {kn.TIMES_FILE}).")
@click.option("--sequences", required=True,
              help="The sequence to query, e.g. 00 (one: its frames make one cloud).")
@renamed_option("--sequence", "--sequences", "the sequence to query, as in every command that "
                "reads KITTI")
@click.option("--pred", required=True, type=click.Path(path_type=Path),
              help="Prediction dumps: a folder of <seq>.npz / <seq>/ (or one sequence's dump).")
@click.option("--model", required=True, type=click.Path(path_type=Path),
              help="Dense embedding model NAME.onnx (sidecar NAME.json, output embeddings).")
@click.option("--text", "texts", multiple=True,
              help='A query, e.g. --text "car" (repeatable). With --text-embeddings: a row of '
                   "the npz (its prompt, or the text in 'a photo of a TEXT.').")
@click.option("--text-embeddings", type=click.Path(path_type=Path),
              help="npz with prompts (R,) and embeddings (R, D); without --text every row is "
                   "a query.")
@click.option("--text-encoder", type=click.Path(path_type=Path),
              help="ONNX text encoder (input_ids -> (1, D)); needs --tokenizer.")
@click.option("--tokenizer", type=click.Path(path_type=Path),
              help="HuggingFace tokenizer.json (pip install -e '.[text]' in a clone, or tokenizers).")
@click.option("--frames", help="START:STOP dataset frames to lift (STOP exclusive; default all).")
@click.option("--tau", type=float, default=0.5, show_default=True,
              help="Points with score > tau form the 3D mask.")
@click.option("--score", type=click.Choice(["cosine", "relevancy"]), default="cosine",
              show_default=True, help="cos(f3D, t_q), or LERF's relevancy against the "
                                      "negatives object/things/stuff/texture.")
@click.option("--voxel", type=float, default=0.1, show_default=True,
              help="Voxel size of the merged cloud (metres, the dump's unit).")
@click.option("--window", type=int, default=10, show_default=True,
              help="Frames fused per lifted frame (docs/design.md section 5).")
@click.option("--visibility", type=click.Choice(["bounds", "depth"]), default="depth",
              show_default=True, help="Which window views see a point: depth (the view's own "
              "depth agrees, so no view sees through a car) or bounds (inside its image).")
@click.option("--depth-ratio", type=float, default=0.25, show_default=True,
              help="Depth test tolerance for --visibility depth.")
@click.option("--pixel-stride", type=int, default=1, show_default=True,
              help="Lift every k-th row and column of the depth grid.")
@renamed_option("--stride", "--pixel-stride", "lift every k-th row and column of the depth "
                "grid")
@click.option("--labels", type=click.Path(path_type=Path),
              help="LABELS/SS/%06d.png trainIds: report how much of each class a query selects.")
@click.option("--out-dir", "out", type=click.Path(file_okay=False, path_type=Path),
              default=Path("vlrc-query"), show_default=True,
              help="Folder for the clouds and pictures (PLY, PNG, cloud.npz, query.json).")
@renamed_option("--out", "--out-dir", "the folder of clouds and pictures; -o/--output is the "
                "result JSON")
@click.option("--no-pictures", is_flag=True, help="Write the PLY and npz files only.")
@output_options
@model_runtime_options
def command(kitti, sequences, pred, model, texts, text_embeddings, text_encoder, tokenizer,
            frames, tau, score, voxel, window, visibility, depth_ratio, pixel_stride, labels,
            cache, device, out, no_pictures, fmt, output, quiet):
    """Free-form text queries in 3D: a heat map and a mask over the predicted cloud.

    Lifts every valid pixel of the chosen frames, fuses its embedding over the frame's window
    (as kitti-seg fuses logits), merges the frames into one voxel cloud and scores each point
    against each query (docs/query.md).
    """
    from ..protocols.query import job_from_options, run, summary_table

    result = run(job_from_options(kitti=kitti, sequence=_one_sequence(sequences), pred=pred,
                                  model=model, texts=texts, text_embeddings=text_embeddings,
                                  text_encoder=text_encoder, tokenizer=tokenizer, frames=frames,
                                  tau=tau, score=score, voxel=voxel, window=window,
                                  visibility=visibility, depth_ratio=depth_ratio,
                                  pixel_stride=pixel_stride, labels=labels, cache=cache,
                                  device=device, out=out, no_pictures=no_pictures))
    rows, columns, title = summary_table(result)
    emit(result, rows, columns, fmt, output, title, quiet)
    note(f"wrote {out} (per query: heat.ply, mask.ply"
         f"{'' if no_pictures else ', cloud.png, panel.png, frames/*.png'}; cloud.npz, "
         "query.json)", quiet or fmt != "table")


def _one_sequence(value: str) -> str:
    """--sequences of query: exactly one name (one cloud lives in one sequence's world)."""
    seqs = parse_sequences(value)
    if not seqs or len(seqs) != 1:
        raise click.BadParameter(f"expected one sequence such as 00, got {value!r}; run query "
                                 "once per sequence (each has its own world frame)",
                                 param_hint="'--sequences'")
    return seqs[0]
