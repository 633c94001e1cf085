"""``vlrc-eval convert --from vggt``: VGGT's predictions.npz -> dump (read back with the dump
reader). Files are made to the layout VGGT's demos save (demo_gradio.py: np.savez of the
predictions dict after pose_encoding_to_extri_intri and squeeze(0))."""
from __future__ import annotations

import json

import numpy as np
import pytest

from vlrc_eval.errors import ConventionError, FileFormatError, ShapeError
from vlrc_eval.io.converters.preprocess import preprocess_for
from vlrc_eval.io.dumps import PredictionDump
from vlrc_eval.protocols.convert import ConvertJob, run

from _convert_scene import scene, world_to_camera


def write_vggt(path, T, K, depth, batch=False, **extra):
    arrays = {"depth": depth[..., None], "extrinsic": world_to_camera(T)[:, :3],
              "intrinsic": K, "depth_conf": np.ones(depth.shape, np.float32),
              "pose_enc": np.zeros((len(T), 9), np.float32),
              "world_points": np.zeros(depth.shape + (3,), np.float32)}
    arrays.update(extra)
    if batch:
        arrays = {k: v[None] for k, v in arrays.items()}
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize("batch", [False, True])
def test_grid_roundtrip(tmp_path, batch):
    T, K, depth = scene()
    src = write_vggt(tmp_path / "predictions.npz", T, K, depth, batch=batch)
    result = run(ConvertJob(fmt="vggt", src=src, out=tmp_path / "dump"))
    dump = PredictionDump.open(tmp_path / "dump")
    assert np.allclose(dump.poses, T, atol=1e-12)
    assert np.allclose(dump.intrinsics, K)
    assert np.array_equal(dump.frames, np.arange(len(T)))
    for i in range(len(T)):
        assert np.array_equal(dump.depth(i), depth[i])
    assert dump.meta == {}
    assert result.metrics["n_frames"] == len(T) and result.config["resolution"] == "model"
    assert any("no meta.json" in n for n in result.stats["notes"])


def test_convention_camera_centres(tmp_path):
    """The dump holds camera-to-world: its translations are the camera centres."""
    T, K, depth = scene(seed=1)
    src = write_vggt(tmp_path / "p.npz", T, K, depth)
    run(ConvertJob(fmt="vggt", src=src, out=tmp_path / "d.npz"))
    dump = PredictionDump.open(tmp_path / "d.npz")
    ext = world_to_camera(T)
    centres = -np.einsum("nji,nj->ni", ext[:, :3, :3], ext[:, :3, 3])  # -R^T t
    assert np.allclose(dump.poses[:, :3, 3], centres, atol=1e-12)
    assert not np.allclose(dump.poses[:, :3, 3], ext[:, :3, 3])


def test_raw_pose_encoding(tmp_path):
    """Only pose_enc saved: decoded as pose_encoding_to_extri_intri does (t, quaternion
    scalar last, fov_h, fov_w), here encoded with scipy and the FoV definition."""
    from scipy.spatial.transform import Rotation

    T, K, depth = scene()
    H, W = depth.shape[1:]
    K[:, 0, 2], K[:, 1, 2] = W / 2, H / 2  # what the encoding can carry
    ext = world_to_camera(T)
    enc = np.hstack([ext[:, :3, 3], Rotation.from_matrix(ext[:, :3, :3]).as_quat(),
                     2 * np.arctan((H / 2) / K[:, 1, 1])[:, None],
                     2 * np.arctan((W / 2) / K[:, 0, 0])[:, None]])
    np.savez(tmp_path / "raw.npz", depth=depth[..., None], pose_enc=enc.astype(np.float32))
    result = run(ConvertJob(fmt="vggt", src=tmp_path / "raw.npz", out=tmp_path / "d"))
    dump = PredictionDump.open(tmp_path / "d")
    assert np.allclose(dump.poses, T, atol=1e-5) and np.allclose(dump.intrinsics, K, rtol=1e-5)
    assert any("decoded pose_enc" in n for n in result.stats["notes"])


def test_folder_source_and_frames(tmp_path):
    T, K, depth = scene()
    (tmp_path / "run").mkdir()
    write_vggt(tmp_path / "run" / "predictions.npz", T, K, depth)
    run(ConvertJob(fmt="vggt", src=tmp_path / "run", out=tmp_path / "d", frame_start=10,
                   frame_step=5))
    dump = PredictionDump.open(tmp_path / "d")
    assert list(dump.frames) == [10, 15, 20, 25]
    assert np.array_equal(dump.depth(dump.index_of(15)), depth[1])


def test_back_to_original_images(tmp_path):
    """A 1036x756 image: VGGT's crop mode gives a 518x378 grid; depth and K come back."""
    T, K, _ = scene(n=2)
    K[:, 0, 2], K[:, 1, 2] = 259.0, 189.0
    depth = np.full((2, 378, 518), 7.5, np.float32)
    depth[1, :, :259] = 3.0
    src = write_vggt(tmp_path / "p.npz", T, K, depth)
    run(ConvertJob(fmt="vggt", src=src, out=tmp_path / "d", image_size=(1036, 756)))
    dump = PredictionDump.open(tmp_path / "d")
    pre = preprocess_for("vggt-crop", (1036, 756), (518, 378))
    assert dump.depth_shape == (756, 1036)
    assert np.allclose(dump.intrinsics, pre.intrinsics_to_original(K))
    assert np.allclose(dump.intrinsics[0, 0, 0], K[0, 0, 0] * 2)  # 2x the grid
    assert np.all(dump.depth(0) == 7.5)
    left, right = dump.depth(1)[:, :515], dump.depth(1)[:, 520:]
    assert np.all(left == 3.0) and np.all(right == 7.5)
    assert np.allclose(dump.poses, T)


def test_model_resolution_with_meta(tmp_path):
    T, K, _ = scene(n=1)
    depth = np.ones((1, 518, 518), np.float32)  # a 480x640 portrait, cropped to 518 rows
    src = write_vggt(tmp_path / "p.npz", T, K, depth)
    result = run(ConvertJob(fmt="vggt", src=src, out=tmp_path / "d", image_size=(480, 640),
                            resolution="model"))
    meta = json.loads((tmp_path / "d" / "meta.json").read_text())
    assert meta == preprocess_for("vggt-crop", (480, 640)).meta() == result.stats["meta"]
    assert meta["resize"] == [518, 518] and meta["crop"][1] > 0
    assert PredictionDump.open(tmp_path / "d").meta == meta


def test_errors(tmp_path):
    T, K, depth = scene()
    np.savez(tmp_path / "enc.npz", depth=depth[..., None], pose_enc=np.zeros((4, 9)))
    with pytest.raises(ConventionError, match="unit quaternions and fields of view"):
        run(ConvertJob(fmt="vggt", src=tmp_path / "enc.npz", out=tmp_path / "o"))
    np.savez(tmp_path / "enc7.npz", depth=depth[..., None], pose_enc=np.ones((4, 7)))
    with pytest.raises(ShapeError, match=r"pose_enc of shape \(4, 9\)"):
        run(ConvertJob(fmt="vggt", src=tmp_path / "enc7.npz", out=tmp_path / "o"))
    np.savez(tmp_path / "none.npz", depth=depth[..., None])
    with pytest.raises(FileFormatError, match="no extrinsic, intrinsic.*np.savez"):
        run(ConvertJob(fmt="vggt", src=tmp_path / "none.npz", out=tmp_path / "o"))
    bad = world_to_camera(T)[:, :3].copy()
    bad[2, :3, :3] *= 2.0
    np.savez(tmp_path / "bad.npz", depth=depth, extrinsic=bad, intrinsic=K)
    with pytest.raises(ConventionError, match="entry 2.*rigid camera poses"):
        run(ConvertJob(fmt="vggt", src=tmp_path / "bad.npz", out=tmp_path / "o"))
    np.savez(tmp_path / "few.npz", depth=depth, extrinsic=world_to_camera(T)[:3, :3],
             intrinsic=K)
    with pytest.raises(ShapeError, match="4 poses"):
        run(ConvertJob(fmt="vggt", src=tmp_path / "few.npz", out=tmp_path / "o"))
    np.savez(tmp_path / "flat.npz", depth=depth.reshape(4, -1), extrinsic=world_to_camera(T),
             intrinsic=K)
    with pytest.raises(ShapeError, match=r"\(N, H, W\)"):
        run(ConvertJob(fmt="vggt", src=tmp_path / "flat.npz", out=tmp_path / "o"))
    negK = K.copy()
    negK[:, 0, 0] = -1
    np.savez(tmp_path / "negk.npz", depth=depth, extrinsic=world_to_camera(T), intrinsic=negK)
    with pytest.raises(ConventionError, match="positive focal"):
        run(ConvertJob(fmt="vggt", src=tmp_path / "negk.npz", out=tmp_path / "o"))
    with pytest.raises(FileFormatError, match="no such path"):
        run(ConvertJob(fmt="vggt", src=tmp_path / "missing.npz", out=tmp_path / "o"))
    src = write_vggt(tmp_path / "p.npz", T, K, depth)
    with pytest.raises(ConventionError, match="grid"):
        run(ConvertJob(fmt="vggt", src=src, out=tmp_path / "o", image_size=(1242, 375)))
