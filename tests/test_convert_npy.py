"""``vlrc-eval convert --from npy``: a plain folder of NumPy arrays."""
from __future__ import annotations

import numpy as np
import pytest

from vlrc_eval.errors import ConfigError, FileFormatError, ShapeError
from vlrc_eval.io.dumps import PredictionDump
from vlrc_eval.protocols.convert import ConvertJob, run

from _convert_scene import scene, world_to_camera


def test_stack_c2w(tmp_path):
    T, K, depth = scene()
    src = tmp_path / "arrays"
    src.mkdir()
    np.save(src / "depth.npy", depth)
    np.save(src / "poses.npy", T[:, :3])  # (N, 3, 4) rows of T_world_cam
    np.save(src / "intrinsics.npy", K[0])
    np.save(src / "frames.npy", np.array([3, 4, 7, 9]))
    run(ConvertJob(fmt="npy", src=src, out=tmp_path / "d"))
    dump = PredictionDump.open(tmp_path / "d")
    assert list(dump.frames) == [3, 4, 7, 9]
    assert np.allclose(dump.poses, T) and np.allclose(dump.intrinsics, K[0])
    assert np.array_equal(dump.depth(dump.index_of(7)), depth[2])


def test_per_frame_files_and_w2c(tmp_path):
    T, K, depth = scene()
    src = tmp_path / "arrays"
    (src / "depth").mkdir(parents=True)
    for i, frame in enumerate([10, 20, 30, 40]):
        np.save(src / "depth" / f"img_{frame}.npy", depth[i][None])  # (1, H, W)
    np.save(src / "extrinsics.npy", world_to_camera(T))
    np.save(src / "K.npy", K)
    result = run(ConvertJob(fmt="npy", src=src, out=tmp_path / "d"))
    dump = PredictionDump.open(tmp_path / "d")
    assert list(dump.frames) == [10, 20, 30, 40]
    assert np.allclose(dump.poses, T, atol=1e-12)
    assert any("world-to-camera" in n for n in result.stats["notes"])
    # the same file declared camera-to-world is taken as it is
    np.save(src / "poses.npy", world_to_camera(T))
    (src / "extrinsics.npy").unlink()
    run(ConvertJob(fmt="npy", src=src, out=tmp_path / "d2", poses_are="world-to-camera"))
    assert np.allclose(PredictionDump.open(tmp_path / "d2").poses, T, atol=1e-12)


def test_errors(tmp_path):
    T, K, depth = scene()
    src = tmp_path / "a"
    src.mkdir()
    with pytest.raises(FileFormatError, match="depth.npy.*or depth/"):
        run(ConvertJob(fmt="npy", src=src, out=tmp_path / "o"))
    np.save(src / "depth.npy", depth)
    with pytest.raises(FileFormatError, match="poses.npy"):
        run(ConvertJob(fmt="npy", src=src, out=tmp_path / "o"))
    np.save(src / "poses.npy", T)
    with pytest.raises(FileFormatError, match="intrinsics.npy"):
        run(ConvertJob(fmt="npy", src=src, out=tmp_path / "o"))
    np.save(src / "intrinsics.npy", K[:2])
    with pytest.raises(ShapeError, match=r"\(3, 3\) or \(4, 3, 3\)"):
        run(ConvertJob(fmt="npy", src=src, out=tmp_path / "o"))
    np.save(src / "intrinsics.npy", K)
    np.save(src / "frames.npy", np.array([0.5, 1, 2, 3]))
    with pytest.raises(ShapeError, match="integer frame indices"):
        run(ConvertJob(fmt="npy", src=src, out=tmp_path / "o"))
    (src / "frames.npy").unlink()
    with pytest.raises(ConfigError, match="camera-to-world, world-to-camera"):
        run(ConvertJob(fmt="npy", src=src, out=tmp_path / "o", poses_are="c2w"))
    nan = T.copy()
    nan[1, 0, 3] = np.nan
    np.save(src / "poses.npy", nan)
    with pytest.raises(ShapeError, match="finite values in poses"):
        run(ConvertJob(fmt="npy", src=src, out=tmp_path / "o"))
    other = tmp_path / "b"
    (other / "depth").mkdir(parents=True)
    np.save(other / "depth" / "final.npy", depth[0])
    with pytest.raises(FileFormatError, match="frame number in the file name"):
        run(ConvertJob(fmt="npy", src=other, out=tmp_path / "o"))
    with pytest.raises(FileFormatError, match="a folder of .npy arrays"):
        run(ConvertJob(fmt="npy", src=tmp_path / "none", out=tmp_path / "o"))
