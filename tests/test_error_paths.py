"""Error paths of the shared readers and protocol plumbing that the command-level corpus
(tests/test_bad_inputs.py) does not reach: each raise with its message, by `match=`."""
from __future__ import annotations

import json

import numpy as np
import pytest

from vlrc_eval._checks import check_numeric, check_shape
from vlrc_eval.errors import (ConfigError, FileFormatError, IncompatibleStateError,
                              ShapeError)
from vlrc_eval.io.depth_files import read_depth
from vlrc_eval.io.depth_sources import open_depth_source
from vlrc_eval.io.dumps import PredictionDump
from vlrc_eval.datasets.evalset import read_manifest
from vlrc_eval.datasets.kitti import image_paths, read_sequence_calib
from vlrc_eval.io.kitti import read_calib
from vlrc_eval.io.npz_members import load_member, load_npy
from vlrc_eval.models.text import load_text_embeddings
from vlrc_eval.protocols.depth import DepthConfig, DepthJob, merge_results, run
from vlrc_eval.protocols.common.merging import check_mergeable
from vlrc_eval.protocols.common.registry import protocol_module
from vlrc_eval.schema import Result

from _depth_data import make_frames, write_npy


def test_check_shape_and_numeric():
    with pytest.raises(ShapeError, match=r"K of shape \(3, 3\).*found shape \(3,\)"):
        check_shape(np.zeros(3), (3, 3), "K")
    with pytest.raises(ShapeError, match=r"pts of shape \(N, N\).*found shape \(2, 3\)"):
        check_shape(np.zeros((2, 3)), ("N", "N"), "pts")
    assert check_shape(np.zeros((2, 3)), ("N", 3), "pts") == {"N": 2}
    with pytest.raises(ShapeError, match="x as a numeric array.*dtype <U1"):
        check_numeric(np.array(["a"]), "x")


def test_depth_file_errors(tmp_path):
    with pytest.raises(FileFormatError, match="expected a depth file, found no such file"):
        read_depth(tmp_path / "none.png")
    (tmp_path / "d.exr").write_bytes(b"x")
    with pytest.raises(FileFormatError, match=r"suffix '\.exr'.*convert it"):
        read_depth(tmp_path / "d.exr")
    np.savez(tmp_path / "two.npz", a=np.ones((2, 2)), b=np.ones((2, 2)))
    with pytest.raises(FileFormatError, match="an .npz with a 'depth' array"):
        read_depth(tmp_path / "two.npz")


def test_depth_source_errors(tmp_path):
    (tmp_path / "a").mkdir()
    np.save(tmp_path / "a" / "000001.npy", np.ones((2, 2), np.float32))
    np.save(tmp_path / "a" / "1.npy", np.ones((2, 2), np.float32))
    with pytest.raises(FileFormatError, match="one depth file per frame.*000001.npy and 1.npy"):
        open_depth_source(tmp_path / "a", 256.0)[0]["a"]
    np.save(tmp_path / "flat.npy", np.ones((4, 4), np.float32))
    with pytest.raises(FileFormatError, match=r"depth of shape \(N, H, W\)"):
        open_depth_source(tmp_path / "flat.npy", 256.0)
    np.savez(tmp_path / "s.npz", depth=np.ones((3, 2, 2), np.float32), frames=np.arange(2))
    with pytest.raises(FileFormatError, match="3 frame indices, found 2"):
        open_depth_source(tmp_path / "s.npz", 256.0)
    (tmp_path / "x.txt").write_text("1")
    with pytest.raises(FileFormatError, match="a folder of depth files or an .npz/.npy stack"):
        open_depth_source(tmp_path / "x.txt", 256.0)
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileFormatError, match="or folders of sequences, found none"):
        open_depth_source(tmp_path / "empty", 256.0)


def test_dump_errors(tmp_path):
    with pytest.raises(FileFormatError, match="a prediction dump, found no such path"):
        PredictionDump.open(tmp_path / "none.npz")
    (tmp_path / "e.npz").write_bytes(b"")
    with pytest.raises(FileFormatError, match="a NumPy .npz archive, found an unreadable file"):
        PredictionDump.open(tmp_path / "e.npz")
    np.savez(tmp_path / "f.npz", depth=np.ones((2, 2, 2)), poses=np.tile(np.eye(4), (2, 1, 1)),
             intrinsics=np.eye(3), frames=np.array([0.5, 1.0]))
    with pytest.raises(ShapeError, match=r"frames as \(N,\) integers"):
        PredictionDump.open(tmp_path / "f.npz").frames
    np.savez(tmp_path / "g.npz", depth=np.ones((2, 2, 2)), frames=np.array([3, 3]))
    with pytest.raises(ShapeError, match="distinct frame indices"):
        PredictionDump.open(tmp_path / "g.npz").frames
    np.savez(tmp_path / "h.npz", intrinsics=np.eye(3))
    with pytest.raises(FileFormatError, match="depth or poses to count the frames"):
        PredictionDump.open(tmp_path / "h.npz").frames
    np.savez(tmp_path / "i.npz", depth=np.ones((2, 2, 2)))
    with pytest.raises(FileFormatError, match="depth entry 5, found 2 entries"):
        PredictionDump.open(tmp_path / "i.npz").depth(5)
    folder = tmp_path / "seq"
    (folder / "depth").mkdir(parents=True)
    np.save(folder / "depth" / "000000.npy", np.ones((2, 2), np.float32))
    (folder / "frames.txt").write_text("0\n1\n")
    dump = PredictionDump.open(folder)
    with pytest.raises(FileFormatError, match="expected 000001.npy, found no such file"):
        dump.depth(1)
    with pytest.raises(FileFormatError, match="poses.txt or poses.npy, found neither"):
        dump.poses
    with pytest.raises(FileFormatError, match="intrinsics.txt or intrinsics.npy, found neither"):
        dump.intrinsics


def test_npz_member_errors(tmp_path):
    np.savez(tmp_path / "a.npz", depth=np.ones(3))
    with pytest.raises(FileFormatError, match="a member 'poses'.*members \\['depth'\\]"):
        load_member(tmp_path / "a.npz", "poses")
    raw = (tmp_path / "a.npz").read_bytes()
    (tmp_path / "b.npz").write_bytes(raw[:-40])  # central directory damaged
    with pytest.raises(FileFormatError, match="a readable .npz member 'depth', found a damaged"):
        load_member(tmp_path / "b.npz", "depth")
    (tmp_path / "c.npy").write_bytes(b"\x93NUMPY garbage")
    with pytest.raises(FileFormatError, match="expected a thing, found an unreadable file"):
        load_npy(tmp_path / "c.npy", "a thing")


def test_kitti_and_evalset_errors(tmp_path):
    with pytest.raises(FileFormatError, match="a KITTI calibration file, found no such file"):
        read_calib(tmp_path / "calib.txt")
    with pytest.raises(FileFormatError, match="calib.txt: expected a KITTI calib.txt, found no "
                       "such file. Fix: check --kitti ROOT"):
        read_sequence_calib(tmp_path, "00")
    (tmp_path / "sequences" / "00").mkdir(parents=True)
    with pytest.raises(FileFormatError, match="image_2 folder of %06d.png images"):
        image_paths(tmp_path, "00")
    with pytest.raises(FileFormatError, match="an evaluation-set manifest, found no such file"):
        read_manifest(tmp_path)


def test_text_embedding_prompt_count(tmp_path):
    emb = np.eye(3, 4, dtype=np.float32)
    np.savez(tmp_path / "t.npz", embeddings=emb, prompts=np.array(["a", "b"]))
    with pytest.raises(FileFormatError, match="expected 3 prompts \\(one per row\\), found 2"):
        load_text_embeddings(tmp_path / "t.npz", 3)


def test_depth_config_choice():
    with pytest.raises(ConfigError, match="--align: expected one of median"):
        DepthConfig.from_preset("kitti", align="mean")


def test_sequence_scope_merge_refuses_a_split_sequence(tmp_path):
    gts, preds = make_frames(n=4, seed=9, sparse=0.8)
    write_npy(tmp_path / "gt", gts)
    write_npy(tmp_path / "pred", preds)
    image = DepthConfig.from_preset("kitti", align_scope="sequence")
    a = run(DepthJob(tmp_path / "gt", tmp_path / "pred", image))
    b = Result.from_dict(json.loads(a.to_json()))
    b.state["sequences"]["gt"]["frames"] = {"99": b.state["sequences"]["gt"]["frames"]["0"]}
    with pytest.raises(IncompatibleStateError, match="each sequence in one shard"):
        merge_results([a, b])


def test_merge_plumbing_errors():
    with pytest.raises(IncompatibleStateError, match="at least one result"):
        check_mergeable([], "depth")
    with pytest.raises(IncompatibleStateError, match="a result of depth.*'demo'"):
        protocol_module("demo")


# --- ONNX models that load but do not fit docs/design.md section 4 --------------------------------
def _model(tmp_path, name, nodes, inputs=("x",), output_shape=None, initializers=()):
    import onnx
    from onnx import TensorProto, helper

    ins = [helper.make_tensor_value_info(n, TensorProto.FLOAT, [1, 3, "h", "w"]) for n in inputs]
    out = helper.make_tensor_value_info("y", TensorProto.FLOAT, output_shape)
    graph = helper.make_graph(nodes, name, ins, [out], initializer=list(initializers))
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    path = tmp_path / f"{name}.onnx"
    onnx.save(model, str(path))
    (tmp_path / f"{name}.json").write_text(json.dumps({"output": "embeddings"}))
    return path


def test_onnx_model_shape_errors(tmp_path):
    from onnx import TensorProto, helper

    from vlrc_eval.errors import ModelError
    from vlrc_eval.models.onnx_model import DenseModel

    rgb = np.full((8, 8, 3), 128, np.uint8)
    two = _model(tmp_path, "two", [helper.make_node("Add", ["x", "z"], ["y"])], inputs=("x", "z"))
    with pytest.raises(ModelError, match=r"one image input \(1, 3, H, W\), found 2 inputs"):
        DenseModel.open(two, "cpu")
    batch = _model(tmp_path, "batch", [helper.make_node("Concat", ["x", "x"], ["y"], axis=0)])
    with pytest.raises(ModelError, match="batch size 1 in the output, found batch 2"):
        DenseModel.open(batch, "cpu").run(rgb)
    inf = helper.make_tensor("inf", TensorProto.FLOAT, [1], [float("inf")])
    nan = _model(tmp_path, "nan", [helper.make_node("Mul", ["x", "inf"], ["y"])],
                 initializers=[inf])
    with pytest.raises(ModelError, match="finite outputs, found NaN or inf"):
        DenseModel.open(nan, "cpu").run(rgb)
    shape = helper.make_tensor("shape", TensorProto.INT64, [4], [1, 3, 4, 4])
    fixed = _model(tmp_path, "fixed", [helper.make_node("Reshape", ["x", "shape"], ["y"])],
                   initializers=[shape])
    with pytest.raises(ModelError, match=r"a model that runs on an \(1, 3, H, W\) float32 image"):
        DenseModel.open(fixed, "cpu").run(rgb)
