"""The colour model that ``vlrc-eval synth`` writes, run through the toolkit's model layer."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import onnx
import pytest

from vlrc_eval.cityscapes import CLASSES
from vlrc_eval.errors import ConfigError
from vlrc_eval.models.onnx_model import DenseModel
from vlrc_eval.models.scoring import ClassScorer, Labeler
from vlrc_eval.models.sidecar import read_sidecar
from vlrc_eval.models.text import load_text_embeddings
from vlrc_eval.protocols.synth import SynthConfig, SynthJob, run
from vlrc_eval.synth.model import EMBED_DIM, build_model, text_embeddings, write_models
from vlrc_eval.synth.palette import chromaticities, surface_colours


@pytest.fixture(scope="module")
def seq(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth_model")
    run(SynthJob(out, SynthConfig(frames=2, seed=4, width=320, height=96, lidar_azimuth=64)))
    return out


def image(seq, i=0):
    return seq / "sequences" / "00" / "image_2" / f"{i:06d}.png"


def gt_labels(seq, i=0):
    return cv2.imread(str(seq / "labels" / "00" / f"{i:06d}.png"), cv2.IMREAD_UNCHANGED)


def test_colours_are_far_apart_in_chromaticity():
    c = chromaticities()
    d = np.linalg.norm(c[:, None] - c[None], axis=-1) + np.eye(len(c)) * 9
    assert d.min() > 0.05
    np.testing.assert_allclose(c.sum(axis=1), 1.0)
    assert surface_colours().max() <= 1.0


def test_sidecars_and_text_embeddings_follow_design_section_4(seq):
    models = seq / "models"
    dense = read_sidecar(models / "synth_clip.onnx")
    assert dense.output == "embeddings" and dense.classes == CLASSES
    assert dense.input_size is None and dense.logit_scale == 100.0
    labeler = read_sidecar(models / "synth_segformer.onnx", role="labeler")
    assert labeler.output == "logits" and labeler.mean == (0.485, 0.456, 0.406)
    prompts, emb = load_text_embeddings(models / "synth_clip_text.npz", len(CLASSES))
    assert prompts[0] == "a photo of a road." and emb.shape == (19, EMBED_DIM)
    np.testing.assert_allclose(emb @ emb.T, np.eye(19), atol=1e-6)  # orthonormal rows
    note = onnx.load(str(models / "synth_clip.onnx")).doc_string
    assert "not language" in note
    assert "not language" in (models / "README.txt").read_text()
    import json

    assert "not language" in json.loads((models / "synth_clip.json").read_text())["note"]


@pytest.mark.parametrize("output", ["embeddings", "logits"])
def test_model_names_the_synthetic_classes(seq, output):
    stem = "synth_clip" if output == "embeddings" else "synth_segformer"
    model = DenseModel.open(seq / "models" / f"{stem}.onnx",
                            role="dense" if output == "embeddings" else "labeler")
    _, text = text_embeddings()
    scorer = ClassScorer(model, CLASSES, text=text if output == "embeddings" else None)
    scores = scorer.scores(image(seq))  # (h, w, C) at H/4, W/4
    assert scores.shape == (96 // 4, 320 // 4, 19)
    gt = gt_labels(seq)
    # every 4 x 4 cell of one class is named right; errors only where the average mixes colours
    blocks = gt.reshape(24, 4, 80, 4).transpose(0, 2, 1, 3).reshape(24, 80, 16)
    pure = (blocks == blocks[:, :, :1]).all(axis=2)
    assert pure.mean() > 0.6
    assert (scores.argmax(axis=2) == blocks[:, :, 0])[pure].mean() > 0.995
    up = cv2.resize(scores, (320, 96), interpolation=cv2.INTER_LINEAR)
    assert (up.argmax(axis=2) == gt).mean() > 0.85  # at 320 x 96 a cell is large


def test_labeler_writes_trainids_close_to_the_truth(seq):
    labeler = Labeler(DenseModel.open(seq / "models" / "synth_segformer.onnx",
                                        role="labeler"), CLASSES)
    labels = labeler.labels(image(seq, 1))
    assert labels.shape == (96, 320) and labels.dtype == np.uint8
    assert (labels == gt_labels(seq, 1)).mean() > 0.85


def test_wrong_normalisation_breaks_the_model(seq):
    """The model undoes (rgb / 255 - mean) / std itself: feeding raw 0..1 RGB is caught."""
    from vlrc_eval.models.sidecar import Sidecar

    right = DenseModel.open(seq / "models" / "synth_segformer.onnx", role="labeler")
    wrong = DenseModel.open(seq / "models" / "synth_segformer.onnx",
                            sidecar=Sidecar(output="logits", mean=(0, 0, 0), std=(1, 1, 1)))
    rgb = cv2.imread(str(image(seq)))[:, :, ::-1]
    gt = cv2.resize(gt_labels(seq), (80, 24), interpolation=cv2.INTER_NEAREST)
    acc_right = (right.run(rgb).argmax(0) == gt).mean()
    acc_wrong = (wrong.run(rgb).argmax(0) == gt).mean()
    assert acc_right > 0.85 and acc_wrong < acc_right - 0.2


def test_models_are_byte_identical(tmp_path):
    a, b = write_models(tmp_path / "a"), write_models(tmp_path / "b")
    for key in a:
        assert a[key].read_bytes() == b[key].read_bytes()


def test_build_model_rejects_an_unknown_output():
    with pytest.raises(ConfigError, match="embeddings or logits"):
        build_model("features")
