"""Conformance matrix, kitti-seg rows (docs/conformance.md): the exact dump in every layout
``convert`` writes scores the mIoU of ``--geometry gt-poses`` on the exact dump; a ``--classes``
file with two names swapped scores the same; options that cannot apply are refused; a partial
dump's error names the target frames that work. Targets 4..7 of the street keep it fast.
"""
from __future__ import annotations

import numpy as np
import pytest

from _conformance import CONVERT_FORMATS, gt_arrays, model_files, ok, refused, street
from vlrc_eval.cityscapes import CLASSES

FRAMES = "4:8"


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return street(tmp_path_factory)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("seg_cache")


def seg(root, pred, cache, capsys, *extra, model="synth_segformer.onnx", frames=FRAMES):
    args = ["kitti-seg", "--kitti", root, "--pred", pred, "--model", root / "models" / model,
            "--labels", root / "labels", "--cache", cache, *extra]
    if frames:
        args += ["--frames", frames]
    return ok(args, capsys)


@pytest.fixture(scope="module")
def reference(root, cache):
    """mIoU of --geometry gt-poses on the exact dump (the dataset's poses, the dump's depth)."""
    from vlrc_eval.protocols.kitti_seg import job_from_options, run

    job = job_from_options(kitti=root, pred=root / "gt", model=root / "models" /
                           "synth_segformer.onnx", labels=root / "labels", cache=cache,
                           frames=FRAMES, geometry="gt-poses")
    return run(job).metrics["miou"]


@pytest.fixture(scope="module")
def converted(root, tmp_path_factory):
    """layout name -> PRED folder holding sequence 00 as convert wrote it."""
    from vlrc_eval.cli.main import main

    out = tmp_path_factory.mktemp("seg_forms")
    depth, T, K = gt_arrays(root)
    forms = {"gt-dump-folder": root / "gt"}
    for fmt in CONVERT_FORMATS:
        src = model_files(fmt, out / "raw" / fmt, depth, T, K)
        for layout, name in (("folder", "00"), ("npz", "00.npz")):
            pred = out / f"{fmt}-{layout}"
            with pytest.raises(SystemExit) as exc:
                main(["convert", "--from", fmt, str(src), str(pred / name), "-q"])
            assert exc.value.code == 0
            forms[f"convert-{fmt}-{layout}"] = pred
    return forms


@pytest.mark.parametrize("form", ["gt-dump-folder", *[f"convert-{f}-{lay}" for f in
                                                      CONVERT_FORMATS
                                                      for lay in ("folder", "npz")]])
def test_exact_dump_scores_the_gt_poses_rung(root, converted, cache, reference, form, capsys):
    m = seg(root, converted[form], cache, capsys)["metrics"]
    assert m["n_frames"] == 4 and m["n_points"] > 0
    assert m["miou"] == pytest.approx(reference, abs=1e-4), form


def test_defect7_classes_file_with_two_names_swapped_scores_the_same(root, cache, tmp_path,
                                                                    reference, capsys):
    """car and truck swapped in a file of the Cityscapes names: matched by name (37.8 vs 49.6
    mIoU before, with the row printed 'truck' holding the car points)."""
    names = list(CLASSES)
    names[13], names[14] = names[14], names[13]
    (tmp_path / "classes.txt").write_text("\n".join(names) + "\n")
    r = seg(root, root / "gt", cache, capsys, "--classes", tmp_path / "classes.txt")
    assert r["metrics"]["miou"] == pytest.approx(reference, abs=1e-4)
    assert r["config"]["classes"] == list(CLASSES)
    base = seg(root, root / "gt", cache, capsys)
    by_name = {row["name"]: row for row in r["per_class"]}
    for row in base["per_class"]:
        assert by_name[row["name"]]["iou"] == row["iou"], row["name"]


def test_defect7_known_names_out_of_place_are_refused(tmp_path):
    from vlrc_eval.errors import ConfigError
    from vlrc_eval.protocols.kitti_seg import classes_option

    names = list(CLASSES)
    names[13], names[14] = "truck", "my lorry"  # one known name at another class's line
    (tmp_path / "c.txt").write_text("\n".join(names) + "\n")
    with pytest.raises(ConfigError, match="line 14 names 'truck'"):
        classes_option(str(tmp_path / "c.txt"))
    free = [f"thing {i}" for i in range(19)]  # no Cityscapes name: trainId order
    (tmp_path / "free.txt").write_text("\n".join(free) + "\n")
    assert classes_option(str(tmp_path / "free.txt")) == tuple(free)
    names = list(CLASSES)
    names[1] = "road"
    (tmp_path / "twice.txt").write_text("\n".join(names) + "\n")
    with pytest.raises(ConfigError, match="'road' in classes 0 and 1"):
        classes_option(str(tmp_path / "twice.txt"))
    names = list(CLASSES)
    names[13], names[14] = "car,truck", "lorry"
    (tmp_path / "two.txt").write_text("\n".join(names) + "\n")
    with pytest.raises(ConfigError, match="names car and truck"):
        classes_option(str(tmp_path / "two.txt"))


def test_defect10_options_a_logits_model_cannot_apply_are_refused(root, cache, capsys):
    base = [root, root / "gt", cache, capsys]
    refused(["kitti-seg", "--kitti", root, "--pred", root / "gt", "--model",
             root / "models" / "synth_segformer.onnx", "--labels", root / "labels",
             "--cache", cache, "--frames", FRAMES, "--prompt", "a picture of [CLASS]"],
            capsys, "--prompt", "logits model")
    refused(["kitti-seg", "--kitti", root, "--pred", root / "gt", "--model",
             root / "models" / "synth_segformer.onnx", "--labels", root / "labels",
             "--cache", cache, "--frames", FRAMES, "--text-embeddings",
             root / "models" / "synth_clip_text.npz"], capsys, "--text-embeddings")
    r = seg(*base)
    assert r["config"]["prompt"] is None
    assert r["inputs"]["model_classes"] == list(CLASSES)
    r = seg(*base, "--text-embeddings", root / "models" / "synth_clip_text.npz",
            model="synth_clip.onnx")
    assert r["config"]["prompt"] == "a photo of a [CLASS]."


def test_defect9_partial_dump_names_the_targets_that_work(root, tmp_path, cache, capsys):
    """A dump of frames 0..11 of 16: the error says --frames 0:8 (target 8's window is
    3..12; target 7's, 2..11, is the last in the dump) with or without --frames 0:12 (which
    looped before: its advice was to restrict --frames), and that range then runs."""
    depth, T, K = gt_arrays(root)
    np.savez(tmp_path / "00.npz", depth=depth[:12], poses=T[:12], intrinsics=K)
    for frames in (None, "0:12"):
        refused(["kitti-seg", "--kitti", root, "--pred", tmp_path, "--model",
                 root / "models" / "synth_segformer.onnx", "--labels", root / "labels",
                 "--cache", cache] + (["--frames", frames] if frames else []), capsys,
                "--frames 0:8", "target 8 needs frame 12", "reads frames 2..11")
    r = seg(root, tmp_path, cache, capsys, frames="6:8")
    assert r["metrics"]["n_frames"] == 2
    from vlrc_eval.protocols.kitti_seg import workable_targets

    assert workable_targets(set(range(12)), 16, 10) == [(0, 8)]
    assert workable_targets(set(range(4, 16)), 16, 10) == [(9, 16)]
    assert workable_targets(set(range(16)), 16, 10) == [(0, 16)]
    assert workable_targets(set(range(5)), 16, 10) == []
