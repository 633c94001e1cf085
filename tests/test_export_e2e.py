"""kitti-seg and make-labels end to end on the synthetic street with exported random-weight
CLIPSeg (``--tiling slide``) and SegFormer (``--tiling stretch``: its default keep-ratio to
2048 px is covered by the unit tests and would make this one slow) files (the numbers mean
nothing; the run is real). Skips without the
``export`` extra."""
import json
import os

import numpy as np
import pytest

if os.environ.get("VLRC_REQUIRE_EXPORT") == "1":  # CI with the extra: fail, never skip
    import tokenizers  # noqa: F401
    import torch  # noqa: F401
    import transformers  # noqa: F401

pytest.importorskip("torch", reason="the export extra (torch) is not installed")
pytest.importorskip("transformers", reason="the export extra (transformers) is not installed")

from _export_models import clipseg_checkpoint, segformer_checkpoint  # noqa: E402
from vlrc_eval.cli.main import main  # noqa: E402


def _run(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    out = capsys.readouterr()
    assert exc.value.code == 0, out.err
    return out.out


def test_kitti_seg_and_make_labels_with_exported_models(tmp_path, capsys):
    from vlrc_eval.io.labels import read_label_png
    from vlrc_eval.protocols.synth import SynthConfig, SynthJob, run

    street = tmp_path / "street"
    run(SynthJob(street, SynthConfig(frames=4, seed=2, width=160, height=48, lidar_azimuth=128)))
    _run(["export", "clipseg", "--weights", clipseg_checkpoint(tmp_path / "cs"),
          "--tiling", "slide",
          "-o", tmp_path / "models" / "clipseg.onnx"], capsys)
    _run(["export", "segformer", "--weights", segformer_checkpoint(tmp_path / "sf"),
          "--tiling", "stretch",
          "-o", tmp_path / "models" / "segformer.onnx"], capsys)
    labels = tmp_path / "labels"
    summary = json.loads(_run(["make-labels", "--kitti", street, "--labeler",
                               tmp_path / "models" / "segformer.onnx", "--out-dir", labels,
                               "--batch", "3", "--cache", tmp_path / "label-cache",
                               "--format", "json", "-q"], capsys))
    assert summary["stats"]["computed"] == 4 and summary["stats"]["cached"] == 0
    made = [read_label_png(labels / "00" / f"{i:06d}.png", (48, 160)) for i in range(4)]
    assert all(m.max() <= 18 for m in made)

    results = {}
    for batch in (1, 3):
        args = ["kitti-seg", "--kitti", street, "--pred", street / "gt", "--model",
                tmp_path / "models" / "clipseg.onnx", "--labeler",
                tmp_path / "models" / "segformer.onnx", "--cache", tmp_path / f"cache{batch}",
                "--window", "3", "--batch", batch, "--format", "json", "-q"]
        results[batch] = json.loads(_run(args, capsys))
    one, three = results[1], results[3]
    assert one["metrics"]["n_frames"] == 4 and one["stats"]["model_runs"] == 8
    assert one["state"] == three["state"] and one["metrics"] == three["metrics"]
    assert three["stats"]["model_runs"] == 8
    # kitti-seg's labeler cached the same labels as make-labels exported (one code path,
    # entries keyed by the labeler's and the image's content)
    from vlrc_eval.cityscapes import CLASSES
    from vlrc_eval.models.cache import OutputCache
    from vlrc_eval.models.onnx_model import DenseModel
    from vlrc_eval.models.scoring import Labeler

    labeler = Labeler(DenseModel.open(tmp_path / "models" / "segformer.onnx", role="labeler"),
                      CLASSES, OutputCache(tmp_path / "cache3" / "outputs"))
    for i in range(4):
        again = labeler.labels(street / "sequences" / "00" / "image_2" / f"{i:06d}.png")
        np.testing.assert_array_equal(again, made[i])
    assert labeler.model_runs == 0
