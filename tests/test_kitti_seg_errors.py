"""kitti-seg bad inputs: one-line errors (CLI exit 1) and the right InputError subclass."""
import json

import numpy as np
import pytest

from _seg_scenes import PERFECT_SIDECAR, calib_text, make_conv_model, write_kitti_scene, write_png
from vlrc_eval.cli.main import main
from vlrc_eval.errors import ConfigError, ConventionError, FileFormatError, ModelError, ShapeError
from vlrc_eval.protocols.kitti_seg import KittiSegConfig, KittiSegJob, run

N = 6


@pytest.fixture
def scene(tmp_path):
    return write_kitti_scene(tmp_path, n_frames=N)


def _job(scene, **kw):
    config = kw.pop("config", KittiSegConfig(window=4))
    base = dict(kitti=scene.kitti, pred=scene.pred, model=scene.model, labels=scene.labels,
                cache=scene.root / "cache")
    base.update(kw)
    return KittiSegJob(config=config, **base)


def _cli(scene, capsys, *extra):
    args = ["kitti-seg", "--kitti", str(scene.kitti), "--pred", str(scene.pred), "--model",
            str(scene.model), "--labels", str(scene.labels), "--cache", str(scene.root / "c"),
            "--window", "4", *extra]
    with pytest.raises(SystemExit) as exc:
        main(args)
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


def _assert_one_line(code, err, *needles):
    assert code == 1, err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err
    for needle in needles:
        assert needle in err, err


def _rewrite_dump(scene, **changes):
    path = scene.pred / "00.npz"
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays.update(changes)
    np.savez(path, **arrays)


def test_missing_frame_in_dump(scene, capsys):
    keep = [i for i in range(N) if i != 2]
    with np.load(scene.pred / "00.npz") as d:
        _rewrite_dump(scene, depth=d["depth"][keep], poses=d["poses"][keep],
                      frames=np.array(keep))
    with pytest.raises(FileFormatError, match="target 3 needs frame 2"):
        run(_job(scene, config=KittiSegConfig(window=4, frames="3:4")))
    code, _, err = _cli(scene, capsys, "--frames", "3:4")
    _assert_one_line(code, err, "00.npz", "frame 2", "Fix:")


def test_dump_with_fewer_frames_than_the_sequence(scene, capsys):
    with np.load(scene.pred / "00.npz") as d:
        _rewrite_dump(scene, depth=d["depth"][:4], poses=d["poses"][:4])
    with pytest.raises(FileFormatError, match=r"sequence 00 has 6 frames; the dump 4"):
        run(_job(scene))
    code, _, err = _cli(scene, capsys)
    _assert_one_line(code, err, "needs frame 4", "Fix:")


def test_velodyne_size_not_multiple_of_16(scene, capsys):
    path = scene.kitti / "sequences" / "00" / "velodyne" / "000001.bin"
    path.write_bytes(path.read_bytes()[:-4])
    with pytest.raises(FileFormatError, match="multiple of 16 bytes"):
        run(_job(scene))
    code, _, err = _cli(scene, capsys)
    _assert_one_line(code, err, "000001.bin", "multiple of 16")


@pytest.mark.parametrize("missing, needle", [("P2", "'P2:' line"), ("Tr", "'Tr:' line")])
def test_calib_without_p2_or_tr(scene, capsys, missing, needle):
    (scene.kitti / "sequences" / "00" / "calib.txt").write_text(
        calib_text(with_p2=missing != "P2", with_tr=missing != "Tr"))
    with pytest.raises(FileFormatError, match=needle):
        run(_job(scene))
    code, _, err = _cli(scene, capsys)
    _assert_one_line(code, err, "calib.txt", needle)


def test_model_output_rank_and_class_count(scene, capsys):
    flat = make_conv_model(scene.root / "flat.onnx", flatten=True, sidecar=PERFECT_SIDECAR)
    with pytest.raises(ModelError, match="output of rank 4"):
        run(_job(scene, model=flat))
    code, _, err = _cli(scene, capsys, "--model", str(flat))
    _assert_one_line(code, err, "flat.onnx", "rank 4")
    five = make_conv_model(scene.root / "five.onnx", out_channels=5, weights=np.ones((5, 3)),
                           sidecar={**PERFECT_SIDECAR, "classes": ["road", "car", "sky", "x",
                                                                    "y"]})
    code, _, err = _cli(scene, capsys, "--model", str(five))
    _assert_one_line(code, err, "missing sidewalk")  # the 19 evaluated classes are not there
    wrong = make_conv_model(scene.root / "wrong.onnx", out_channels=5, weights=np.ones((5, 3)),
                            sidecar=PERFECT_SIDECAR)
    with pytest.raises(ModelError, match="19 logit channels"):
        run(_job(scene, model=wrong))


def test_labels_outside_trainids(scene, capsys):
    lab = scene.label_maps[0].copy()
    lab[0, 0] = 33
    write_png(scene.labels / "00" / "000000.png", lab)
    with pytest.raises(FileFormatError, match=r"trainIds 0..18 and 255.*value\(s\) 33"):
        run(_job(scene))
    code, _, err = _cli(scene, capsys)
    _assert_one_line(code, err, "000000.png", "33", "make-labels")


def test_non_finite_poses(scene, capsys):
    with np.load(scene.pred / "00.npz") as d:
        poses = d["poses"].copy()
    poses[3, 0, 3] = np.nan
    _rewrite_dump(scene, poses=poses)
    with pytest.raises(ShapeError, match="finite values in poses"):
        run(_job(scene))
    code, _, err = _cli(scene, capsys)
    _assert_one_line(code, err, "00.npz", "NaN")


def test_non_rigid_pose(scene):
    with np.load(scene.pred / "00.npz") as d:
        poses = d["poses"].copy()
    poses[1, :3, :3] *= 2.0
    _rewrite_dump(scene, poses=poses)
    with pytest.raises(ConventionError, match="rigid camera-to-world pose for frame 1"):
        run(_job(scene))


def test_option_errors(scene, capsys):
    with pytest.raises(ConfigError, match="--labels LABELS, --labeler"):
        run(_job(scene, labels=None))
    for cfg, match in ((KittiSegConfig(window=0), "--window"),
                       (KittiSegConfig(frames="5:2"), "--frames"),
                       (KittiSegConfig(frames="a:b"), "START:STOP"),
                       (KittiSegConfig(frame_stride=0), "--frame-stride"),
                       (KittiSegConfig(depth_ratio=0), "--depth-ratio"),
                       (KittiSegConfig(classes=("a",)), "19 class names"),
                       (KittiSegConfig(fusion="max"), "--fusion"),
                       (KittiSegConfig(visibility="all"), "--visibility")):
        with pytest.raises(ConfigError, match=match):
            cfg.validate()
    code, _, err = _cli(scene, capsys, "--text-encoder", "t.onnx")
    _assert_one_line(code, err, "both or neither")
    code, _, err = _cli(scene, capsys, "--regions", str(scene.root / "nope"))
    _assert_one_line(code, err, "--regions")
    emb = make_conv_model(scene.root / "emb.onnx", sidecar={**PERFECT_SIDECAR,
                                                            "output": "embeddings"})
    code, _, err = _cli(scene, capsys, "--model", str(emb))
    _assert_one_line(code, err, "--text-embeddings")


def test_missing_sequence_dump_and_region_masks(scene, capsys):
    code, _, err = _cli(scene, capsys, "--sequences", "00,07")
    _assert_one_line(code, err, "--sequences: expected sequences of")
    (scene.pred / "07.npz").write_bytes((scene.pred / "00.npz").read_bytes())
    code, _, err = _cli(scene, capsys, "--sequences", "07")
    _assert_one_line(code, err, "found 07 (known: 00)")  # the GT (KITTI root) decides
    masks = scene.root / "masks"
    masks.mkdir()
    code, _, err = _cli(scene, capsys, "--regions", str(masks))
    _assert_one_line(code, err, "mask PNG")


def test_meta_resize_must_match_grid(scene):
    with np.load(scene.pred / "00.npz") as d:
        arrays = {k: d[k] for k in d.files}
    arrays["meta"] = np.array(json.dumps({"resize": [10, 10]}))
    np.savez(scene.pred / "00.npz", **arrays)
    with pytest.raises(FileFormatError, match="meta resize equal to the depth grid"):
        run(_job(scene))


def test_sequence_without_images(scene):
    for p in (scene.kitti / "sequences" / "00" / "image_2").iterdir():
        p.unlink()
    with pytest.raises(FileFormatError, match="image_2: expected %06d.png images"):
        run(_job(scene))


def test_allocator_is_tuned_by_the_command_not_the_library(scene, capsys, monkeypatch):
    """glibc's mallopt changes the whole process: kitti_seg.run (the library, the Python API)
    leaves it alone; the kitti-seg command sets it once before running."""
    import ctypes
    import sys

    from vlrc_eval.kernels.threaded import tune_allocator

    if not sys.platform.startswith("linux"):
        pytest.skip("the allocator is tuned on glibc only")
    calls = []
    real_cdll = ctypes.CDLL

    class FakeLibc:
        def mallopt(self, param, value):
            calls.append((param, value))
            return 1

    monkeypatch.setattr(ctypes, "CDLL", lambda name, *a, **k: FakeLibc()
                        if name == "libc.so.6" else real_cdll(name, *a, **k))
    monkeypatch.setenv("VLRC_EVAL_MALLOC_TUNING", "1")
    tune_allocator.cache_clear()
    try:
        library = run(_job(scene))
        assert calls == []
        with pytest.raises(SystemExit) as exc:
            main(["kitti-seg", "--kitti", str(scene.kitti), "--pred", str(scene.pred),
                  "--model", str(scene.model), "--labels", str(scene.labels), "--cache",
                  str(scene.root / "cache"), "--window", "4", "-q", "--format", "json"])
        assert exc.value.code == 0
        assert calls == [(-3, 32 << 20), (-1, 128 << 20)]
        assert json.loads(capsys.readouterr().out)["metrics"] == library.metrics
    finally:
        tune_allocator.cache_clear()
