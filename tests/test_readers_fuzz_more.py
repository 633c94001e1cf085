"""Property tests for the readers test_readers_fuzz.py does not cover: fed arbitrary or
damaged bytes, each returns a valid result or raises an InputError (FileFormatError,
ShapeError, ...) -- never another exception.

Seeds are real files of each format (written here); ``damaged`` truncates them, flips one
byte, or replaces them with noise. A reader that returns must return what it promises (the
``valid_*`` checks), so "no exception" cannot hide a garbage result.
"""
from __future__ import annotations

import io
import json
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import given, strategies as st

from test_readers_fuzz import damaged, fuzz_settings
from vlrc_eval.errors import InputError

SETTINGS = fuzz_settings(40)


def _npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def _npz(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _png(array: np.ndarray) -> bytes:
    import cv2

    ok, data = cv2.imencode(".png", array)
    assert ok
    return data.tobytes()


def run_on(files: dict[str, bytes], reader) -> object:
    """Write ``files`` (relative name -> bytes) into a fresh folder and call reader(folder);
    an InputError counts as a clean refusal (returns None)."""
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for name, data in files.items():
            (root / name).parent.mkdir(parents=True, exist_ok=True)
            (root / name).write_bytes(data)
        try:
            return reader(root)
        except InputError:
            return None


def valid_poses(poses, n=None) -> None:
    poses = np.asarray(poses)
    assert poses.ndim == 3 and poses.shape[1:] == (4, 4) and np.isfinite(poses).all()
    assert n is None or poses.shape[0] == n


def valid_K(K) -> None:
    K = np.asarray(K)
    assert K.shape[-2:] == (3, 3) and np.isfinite(K).all()


# ---- trajectories ---------------------------------------------------------------------------

POSE = np.eye(4)
KITTI_ROWS = b"1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 1 0 1 0 0 0 0 1 0\n"
KITTI13_ROWS = b"0 1 0 0 0 0 1 0 0 0 0 1 0\n3 1 0 0 1 0 1 0 0 0 0 1 0\n"
TUM_ROWS = b"# t tx ty tz qx qy qz qw\n0.0 0 0 0 0 0 0 1\n0.1 1 0 0 0 0 0.7071068 0.7071068\n"
NPY_POSES = _npy(np.stack([POSE, POSE]))


def _trajectory(name: str, fmt: str | None):
    from vlrc_eval.io.trajectories import read_trajectory

    def reader(root):
        traj = read_trajectory(root / name, fmt)
        valid_poses(traj.poses)
        return traj
    return reader


@SETTINGS
@given(damaged(TUM_ROWS))
def test_tum(data):
    run_on({"t.txt": data}, _trajectory("t.txt", "tum"))


@SETTINGS
@given(damaged(KITTI13_ROWS))
def test_kitti_indexed(data):
    run_on({"t.txt": data}, _trajectory("t.txt", "kitti-indexed"))


@SETTINGS
@given(damaged(NPY_POSES))
def test_npy_trajectory(data):
    run_on({"t.npy": data}, _trajectory("t.npy", "npy"))


@SETTINGS
@given(st.one_of(damaged(TUM_ROWS), damaged(KITTI_ROWS), damaged(KITTI13_ROWS)))
def test_format_detection_then_read(data):
    from vlrc_eval.io.trajectories import detect_trajectory_format

    def reader(root):
        fmt = detect_trajectory_format(root / "t.txt")
        assert fmt in ("tum", "kitti", "kitti-indexed", "npy", "dump")
        return _trajectory("t.txt", None)(root)
    run_on({"t.txt": data}, reader)


# ---- intrinsics -----------------------------------------------------------------------------

SINTEL_CAM = (np.array([202021.25], "<f4").tobytes()
              + np.array([[500, 0, 511.5], [0, 500, 217.5], [0, 0, 1]], "<f8").tobytes()
              + np.eye(4)[:3].astype("<f8").tobytes())


@SETTINGS
@given(damaged(SINTEL_CAM))
def test_sintel_cam(data):
    from vlrc_eval.io.intrinsics_files import read_sintel_cam

    def reader(root):
        K, extrinsic = read_sintel_cam(root / "frame_0001.cam")
        assert np.asarray(K).shape == (3, 3)
        return K
    run_on({"frame_0001.cam": data}, reader)


@SETTINGS
@given(st.sampled_from(["text", None]), damaged(b"500 500 320 240\n501 499 320 240\n"))
def test_intrinsics_text(fmt, data):
    from vlrc_eval.io.intrinsics_files import read_intrinsics

    def reader(root):
        out = read_intrinsics(root / "K.txt", fmt)
        valid_K(out.K)
        return out
    run_on({"K.txt": data}, reader)


@SETTINGS
@given(damaged(_npy(np.array([[500.0, 0, 80], [0, 500, 24], [0, 0, 1]]))))
def test_intrinsics_npy(data):
    from vlrc_eval.io.intrinsics_files import detect_intrinsics_format, read_intrinsics

    def reader(root):
        detect_intrinsics_format(root / "K.npy")
        valid_K(read_intrinsics(root / "K.npy").K)
    run_on({"K.npy": data}, reader)


# ---- KITTI velodyne, labels, masks, region ids, images ------------------------------------

@SETTINGS
@given(damaged(np.arange(32, dtype="<f4").tobytes()))
def test_velodyne(data):
    from vlrc_eval.io.kitti import read_velodyne

    def reader(root):
        scan = read_velodyne(root / "000000.bin")
        assert scan.ndim == 2 and scan.shape[1] >= 3
    run_on({"000000.bin": data}, reader)


LABEL_PNG = _png(np.array([[0, 1, 255], [18, 2, 3]], np.uint8))


@SETTINGS
@given(damaged(LABEL_PNG))
def test_label_png(data):
    from vlrc_eval.io.labels import read_label_png

    def reader(root):
        labels = read_label_png(root / "000000.png", (2, 3))
        assert labels.shape == (2, 3) and labels.dtype == np.uint8
        assert (((labels <= 18) | (labels == 255))).all()
    run_on({"000000.png": data}, reader)


@SETTINGS
@given(damaged(_png(np.array([[0, 255, 255], [255, 0, 7]], np.uint8))))
def test_consistency_mask(data):
    from vlrc_eval.protocols.consistency import read_mask

    def reader(root):
        mask = read_mask(root, 0, (2, 3))
        assert mask.shape == (2, 3) and mask.dtype == bool
    run_on({"000000.png": data}, reader)


@SETTINGS
@given(damaged(_png(np.array([[0, 1, 2], [3, 4, 5]], np.uint16))))
def test_region_ids(data):
    from vlrc_eval.protocols.kitti_seg import _region_ids

    def reader(root):
        ids = _region_ids(str(root), "00", 0, root / "none.png", (2, 3), None)
        assert ids.shape == (2, 3)
    run_on({"00/000000.png": data}, reader)


@SETTINGS
@given(damaged(_png(np.zeros((2, 3, 3), np.uint8))))
def test_rgb_image(data):
    from vlrc_eval.io.images import image_hw, read_rgb

    def reader(root):
        rgb = read_rgb(root / "000000.png")
        assert rgb.ndim == 3 and rgb.shape[2] == 3 and rgb.dtype == np.uint8
        assert len(image_hw(root / "000000.png")) == 2
    run_on({"000000.png": data}, reader)


# ---- models: sidecar, text embeddings, ONNX files, classes, cache ---------------------------

SIDECAR = json.dumps({"output": "logits", "classes": ["road", "car"], "mean": [0.5] * 3,
                      "std": [0.25] * 3, "input_size": [32, 64], "logit_scale": 100.0,
                      "note": "x"}).encode()


@st.composite
def json_values(draw):
    leaf = st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(allow_nan=True),
                     st.text(max_size=8))
    value = st.recursive(leaf, lambda c: st.one_of(st.lists(c, max_size=4),
                                                   st.dictionaries(st.text(max_size=6), c,
                                                                   max_size=4)), max_leaves=8)
    keys = st.sampled_from(["output", "classes", "mean", "std", "input_size", "logit_scale",
                            "note", "other"])
    return json.dumps(draw(st.dictionaries(keys, value, max_size=7))).encode()


@SETTINGS
@given(st.one_of(damaged(SIDECAR), json_values()))
def test_sidecar(data):
    from vlrc_eval.models.sidecar import read_sidecar

    def reader(root):
        (root / "m.onnx").write_bytes(b"")
        side = read_sidecar(root / "m.onnx")
        assert side.output in ("logits", "embeddings")
        assert len(side.mean) == 3 and all(s > 0 for s in side.std)
    run_on({"m.json": data}, reader)


TEXT_NPZ = _npz(prompts=np.array(["a photo of a road.", "a photo of a car."]),
                embeddings=np.eye(2, 4, dtype=np.float32))


@SETTINGS
@given(damaged(TEXT_NPZ))
def test_text_embeddings(data):
    from vlrc_eval.models.text import load_text_embeddings

    def reader(root):
        prompts, emb = load_text_embeddings(root / "t.npz", 2)
        assert emb.shape[0] == 2 and np.isfinite(emb).all()
    run_on({"t.npz": data}, reader)


def _tiny_onnx() -> bytes:
    import onnx
    from onnx import TensorProto, helper

    graph = helper.make_graph(
        [helper.make_node("Identity", ["image"], ["logits"])], "g",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, None, None])],
        [helper.make_tensor_value_info("logits", TensorProto.FLOAT, [1, 3, None, None])])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    return model.SerializeToString()


@fuzz_settings(25)
@given(damaged(_tiny_onnx()))
def test_onnx_model_file(data):
    from vlrc_eval.models.onnx_model import DenseModel

    def reader(root):
        (root / "m.json").write_text(json.dumps({"output": "logits", "classes": ["a", "b", "c"],
                                                 "mean": [0, 0, 0], "std": [1, 1, 1]}))
        return DenseModel.open(root / "m.onnx")
    run_on({"m.onnx": data}, reader)


@SETTINGS
@given(st.binary(max_size=200))
def test_classes_file(data):
    from vlrc_eval.protocols.kitti_seg import classes_option

    def reader(root):
        names = classes_option(str(root / "classes.txt"))
        assert len(names) == 19
    run_on({"classes.txt": data}, reader)


@SETTINGS
@given(st.binary(max_size=400))
def test_cache_entry(data):
    """A cache entry of any bytes is a miss (None) or an array, never an exception."""
    from vlrc_eval.models.cache import OutputCache

    with tempfile.TemporaryDirectory() as tmp:
        cache = OutputCache(tmp)
        key = "ab" + "0" * 62
        cache.path(key).parent.mkdir(parents=True)
        cache.path(key).write_bytes(data)
        value = cache.get(key)
        assert value is None or isinstance(value, np.ndarray)


@SETTINGS
@given(st.integers(0, 10_000), st.integers(0, 255))
def test_cache_entry_damaged(pos, byte):
    from vlrc_eval.models.cache import OutputCache

    with tempfile.TemporaryDirectory() as tmp:
        cache = OutputCache(tmp)
        key = "cd" + "1" * 62
        good = np.arange(12, dtype=np.float16).reshape(3, 4)
        path = cache.put(key, good)
        data = bytearray(path.read_bytes())
        data[pos % len(data)] = byte
        path.write_bytes(bytes(data))
        value = cache.get(key)
        assert value is None or np.array_equal(value, good) or value.shape == good.shape


# ---- evalset, meta.json -----------------------------------------------------------------------

EVAL_FRAME = _npz(uv=np.array([[1, 2], [3, 1]], np.int32), labels=np.array([0, 255], np.uint8),
                  z=np.array([4.0, 5.0], np.float32))
MANIFEST = json.dumps({"schema": "vlrc-eval/evalset", "schema_version": 1,
                       "sequences": {"00": {"frames": [0], "image_hw": [4, 5]}},
                       "source": {}}).encode()


@SETTINGS
@given(damaged(EVAL_FRAME))
def test_evalset_frame(data):
    from vlrc_eval.datasets.evalset import read_frame

    def reader(root):
        pts = read_frame(root, "00", 0)
        assert pts.uv.shape == (len(pts.labels), 2)
    run_on({"00/000000.npz": data}, reader)


@SETTINGS
@given(st.one_of(damaged(MANIFEST), json_values()))
def test_evalset_manifest(data):
    from vlrc_eval.datasets.evalset import read_manifest

    run_on({"manifest.json": data}, lambda root: read_manifest(root))


META = b'{"crop": [0, 1.5, 160, 45], "resize": [80, 24], "depth_scale": 256}'


@SETTINGS
@given(st.one_of(damaged(META), st.dictionaries(
    st.sampled_from(["crop", "resize", "depth_scale"]),
    st.one_of(st.lists(st.one_of(st.integers(-3, 200), st.floats(), st.booleans()),
                       max_size=5), st.floats(), st.text(max_size=3)),
    max_size=3).map(lambda d: json.dumps(d).encode())))
def test_meta_json(data):
    """meta.json read, then used the way kitti-seg uses it (GridMap.between)."""
    from vlrc_eval.geometry.pinhole import GridMap
    from vlrc_eval.io.dumps import PredictionDump

    def reader(root):
        np.save(root / "00" / "depth" / "000000.npy", np.ones((24, 80), np.float32))
        meta = PredictionDump.open(root / "00").meta
        grid = GridMap.between((48, 160), (24, 80), meta.get("crop"))
        assert np.isfinite([grid.x0, grid.y0, grid.sx, grid.sy]).all()
    run_on({"00/meta.json": data, "00/depth/.keep": b""}, reader)


# ---- converters' inputs ------------------------------------------------------------------------

N, H, W = 2, 4, 6
_T = np.stack([np.eye(4)] * N)
_K = np.repeat(np.array([[[5.0, 0, 3], [0, 5, 2], [0, 0, 1]]]), N, 0)
_D = np.ones((N, H, W), np.float32)
VGGT_NPZ = _npz(extrinsic=_T[:, :3], intrinsic=_K, depth=_D[..., None])
DUST3R_NPZ = _npz(cams2world=_T, focals=np.array([5.0, 5.0]), depthmaps=_D)
TRAJ = b"0 0 0 0 1 0 0 0\n1 0 0 1 1 0 0 0\n"
INTR = b"5 0 3 0 5 2 0 0 1\n5 0 3 0 5 2 0 0 1\n"


def _converted(fmt: str, src: str):
    from vlrc_eval.io.converters import converter

    def reader(root):
        out = converter(fmt).read(root / src)
        valid_poses(out.poses, out.n)
        valid_K(out.intrinsics)
        for i in range(out.n):
            d = out.depth(i)
            assert d.shape == (out.grid_size[1], out.grid_size[0])
        return out
    return reader


@SETTINGS
@given(damaged(VGGT_NPZ))
def test_vggt_npz(data):
    run_on({"predictions.npz": data}, _converted("vggt", "predictions.npz"))


@SETTINGS
@given(damaged(DUST3R_NPZ))
def test_dust3r_npz(data):
    run_on({"scene.npz": data}, _converted("dust3r", "scene.npz"))


@SETTINGS
@given(st.sampled_from(["pred_traj.txt", "pred_intrinsics.txt", "frame_0001.npy"]),
       st.data())
def test_monst3r_folder(which, data):
    files = {"pred_traj.txt": TRAJ, "pred_intrinsics.txt": INTR,
             "frame_0000.npy": _npy(_D[0]), "frame_0001.npy": _npy(_D[1])}
    files[which] = data.draw(damaged(files[which]))
    run_on({f"m/{k}": v for k, v in files.items()}, _converted("monst3r", "m"))


@SETTINGS
@given(st.sampled_from(["depth.npy", "poses.npy", "intrinsics.npy"]), st.data())
def test_npy_folder(which, data):
    files = {"depth.npy": _npy(_D), "poses.npy": _npy(_T), "intrinsics.npy": _npy(_K)}
    files[which] = data.draw(damaged(files[which]))
    run_on({f"n/{k}": v for k, v in files.items()}, _converted("npy", "n"))


@SETTINGS
@given(st.sampled_from(["depth/000000.npy", "camera/000001.npz"]), st.data())
def test_cut3r_demo_folder(which, data):
    files = {"depth/000000.npy": _npy(_D[0]), "depth/000001.npy": _npy(_D[1]),
             "camera/000000.npz": _npz(pose=_T[0], intrinsics=_K[0]),
             "camera/000001.npz": _npz(pose=_T[1], intrinsics=_K[1])}
    files[which] = data.draw(damaged(files[which]))
    run_on({f"c/{k}": v for k, v in files.items()}, _converted("cut3r", "c"))


def test_the_seeds_are_valid():
    """Each undamaged seed reads (so the properties above exercise real parsing)."""
    files = {"pred_traj.txt": TRAJ, "pred_intrinsics.txt": INTR,
             "frame_0000.npy": _npy(_D[0]), "frame_0001.npy": _npy(_D[1])}
    assert run_on({f"m/{k}": v for k, v in files.items()}, _converted("monst3r", "m"))
    assert run_on({"predictions.npz": VGGT_NPZ}, _converted("vggt", "predictions.npz"))
    assert run_on({"scene.npz": DUST3R_NPZ}, _converted("dust3r", "scene.npz"))
    assert run_on({"t.txt": TUM_ROWS}, _trajectory("t.txt", "tum")) is not None
    assert run_on({"t.txt": KITTI13_ROWS}, _trajectory("t.txt", "kitti-indexed")) is not None
    assert run_on({"t.npy": NPY_POSES}, _trajectory("t.npy", "npy")) is not None


# ---- synth: a user's mesh, its labels and poses -----------------------------------------------

PLY = (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
       b"property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
       b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")


@SETTINGS
@given(st.one_of(damaged(b"13\n"), damaged(_npy(np.array([13], np.int64)))))
def test_user_mesh_labels(labels):
    """The label file of a valid mesh. (The mesh file itself is not fuzzed: Open3D's PLY
    reader can crash the process -- a segmentation fault -- on a damaged PLY.)"""
    from vlrc_eval.synth.scene import load_mesh

    name = "ids.npy" if labels.startswith(b"\x93NUMPY") else "ids.txt"

    def reader(root):
        scene = load_mesh(root / "m.ply", root / name)
        assert len(scene.triangles) == len(scene.labels) >= 1
    run_on({"m.ply": PLY, name: labels}, reader)


@SETTINGS
@given(st.one_of(damaged(b"13\n255\n0\n"), damaged(_npy(np.array([13, 255, 0], np.int64)))))
def test_mesh_label_ids(data):
    from vlrc_eval.synth.scene import _read_ids

    name = "ids.npy" if data.startswith(b"\x93NUMPY") else "ids.txt"

    def reader(root):
        ids = _read_ids(root / name)
        assert ids.dtype == np.int64 and ids.ndim == 1
    run_on({name: data}, reader)


@SETTINGS
@given(damaged(KITTI_ROWS * 2))
def test_synth_user_poses(data):
    from vlrc_eval.protocols.synth import SynthConfig, _user_poses

    def reader(root):
        valid_poses(_user_poses(SynthConfig(frames=2, poses=str(root / "p.txt"))), 2)
    run_on({"p.txt": data}, reader)


@SETTINGS
@given(damaged(b"0.0\n0.1\n0.2\n"))
def test_kitti_times(data):
    from vlrc_eval.io.kitti import read_times

    def reader(root):
        assert read_times(root / "times.txt").ndim == 1
    run_on({"times.txt": data}, reader)


def _header_damaged(array: np.ndarray) -> bytes:
    """An .npy whose header dict numpy's parser chokes on (TokenError, not ValueError)."""
    data = bytearray(_npy(array))
    data[10] = 0
    return bytes(data)


def test_damaged_npy_header_is_a_file_format_error(tmp_path):
    import pytest

    from vlrc_eval.errors import FileFormatError
    from vlrc_eval.io.converters.common import ArrayStore, load_npy_map
    from vlrc_eval.io.intrinsics_files import read_intrinsics
    from vlrc_eval.io.trajectories import read_trajectory
    from vlrc_eval.synth.scene import _read_ids

    for name, array in (("p.npy", _T), ("K.npy", _K[0]), ("d.npy", _D[0]),
                        ("ids.npy", np.arange(3)), ("s/depth.npy", _D)):
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_bytes(_header_damaged(array))
    with pytest.raises(FileFormatError, match="p.npy: expected an .npy of .N, 4, 4. poses"):
        read_trajectory(tmp_path / "p.npy", "npy")
    with pytest.raises(FileFormatError, match="K.npy: expected an .npy of .3, 3. or"):
        read_intrinsics(tmp_path / "K.npy", "npy")
    with pytest.raises(FileFormatError, match="d.npy: expected a NumPy .npy depth map"):
        load_npy_map(tmp_path / "d.npy")
    with pytest.raises(FileFormatError, match="depth.npy: expected a NumPy .npy array"):
        ArrayStore(tmp_path / "s", "arrays").load("depth")
    with pytest.raises(FileFormatError, match="ids.npy: expected a .npy array of ids"):
        _read_ids(tmp_path / "ids.npy")


def test_converters_refuse_non_numeric_arrays(tmp_path):
    import pytest

    from vlrc_eval.errors import ShapeError
    from vlrc_eval.io.converters import converter
    from vlrc_eval.io.converters.common import as_float

    with pytest.raises(ShapeError, match="a.npz: expected numeric poses, found dtype \\|S8"):
        as_float(np.array([b"\x00" * 8]), "poses", "a.npz")
    assert as_float(np.array([1, 2], np.int32), "poses", "a.npz").dtype == np.float64
    np.savez(tmp_path / "s.npz", cams2world=_T.astype("S8"), focals=np.array([5.0, 5.0]),
             depthmaps=_D)
    with pytest.raises(ShapeError, match="cams2world.*numeric poses"):
        converter("dust3r").read(tmp_path / "s.npz")
    np.savez(tmp_path / "f.npz", cams2world=_T, focals=np.array(["5", "5"]), depthmaps=_D)
    with pytest.raises(ShapeError, match="focals.*numeric focals"):
        converter("dust3r").read(tmp_path / "f.npz")
    np.savez(tmp_path / "p.npz", cams2world=_T, focals=np.array([5.0, 5.0]),
             pp=np.array([3.0, 2.0, 1.0]), depthmaps=_D)
    with pytest.raises(ShapeError, match="pp.*principal points, found 3 values"):
        converter("dust3r").read(tmp_path / "p.npz")


def test_pfm_scale_that_is_not_a_number(tmp_path):
    import pytest

    from vlrc_eval.errors import FileFormatError
    from vlrc_eval.io.depth_files import read_depth

    (tmp_path / "d.pfm").write_bytes(b"Pf\n2 2\n-.\n" + bytes(16))
    with pytest.raises(FileFormatError, match="d.pfm: expected a PFM scale .a number., found '-.'"):
        read_depth(tmp_path / "d.pfm")
