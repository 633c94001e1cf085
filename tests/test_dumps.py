"""Prediction dumps (docs/design.md section 2): npz and folder forms read the same."""
import json

import numpy as np
import pytest

from vlrc_eval.errors import FileFormatError, ShapeError
from vlrc_eval.io.dumps import PredictionDump, list_sequences
from vlrc_eval.io.trajectories import write_kitti_poses


def _geometry(n=3, h=6, w=8):
    rng = np.random.default_rng(0)
    depth = rng.uniform(1, 10, (n, h, w)).astype(np.float32)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 0, 3] = np.arange(n)
    K = np.array([[5.0, 0, 4], [0, 5.0, 3], [0, 0, 1]])
    return depth, poses, K


def test_npz_and_folder_agree(tmp_path):
    depth, poses, K = _geometry()
    np.savez(tmp_path / "00.npz", depth=depth, poses=poses, intrinsics=K,
             frames=np.array([10, 11, 12]))
    folder = tmp_path / "01"
    (folder / "depth").mkdir(parents=True)
    for f, d in zip((10, 11, 12), depth):
        np.save(folder / "depth" / f"{f:06d}.npy", d)
    write_kitti_poses(folder / "poses.txt", poses)
    (folder / "intrinsics.txt").write_text("5 5 4 3\n")
    (folder / "meta.json").write_text(json.dumps({"resize": [16, 12]}))
    seqs = list_sequences(tmp_path)
    assert list(seqs) == ["00", "01"]
    a, b = PredictionDump.open(seqs["00"]), PredictionDump.open(seqs["01"])
    assert list(a.frames) == list(b.frames) == [10, 11, 12]
    assert np.allclose(a.poses, b.poses) and np.allclose(a.intrinsics, b.intrinsics)
    assert (a.depth(a.index_of(11)) == b.depth(b.index_of(11))).all()
    assert b.meta == {"resize": [16, 12]} and a.depth_shape == (6, 8)
    with pytest.raises(FileFormatError, match="a prediction for frame 5"):
        a.index_of(5)


def test_per_frame_intrinsics_text(tmp_path):
    depth, poses, K = _geometry()
    folder = tmp_path / "s"
    folder.mkdir()
    np.save(folder / "poses.npy", poses[:, :3])  # (N, 3, 4) is accepted
    (folder / "intrinsics.txt").write_text("5 5 4 3\n6 6 4 3\n7 7 4 3\n")
    dump = PredictionDump.open(folder)
    assert dump.intrinsics[2, 0, 0] == 7 and dump.poses.shape == (3, 4, 4)


def test_bad_dumps(tmp_path):
    depth, poses, K = _geometry()
    np.savez(tmp_path / "a.npz", depth=depth, poses=poses[:, :2], intrinsics=K)
    with pytest.raises(ShapeError, match=r"poses of shape \(N, 4, 4\)"):
        PredictionDump.open(tmp_path / "a.npz").poses
    bad = poses.copy()
    bad[1, 0, 0] = np.nan
    np.savez(tmp_path / "b.npz", depth=depth, poses=bad, intrinsics=K)
    with pytest.raises(ShapeError, match="finite values in poses"):
        PredictionDump.open(tmp_path / "b.npz").poses
    np.savez(tmp_path / "c.npz", depth=depth, poses=poses, intrinsics=np.tile(K, (2, 1, 1)))
    with pytest.raises(ShapeError, match="3 intrinsics"):
        PredictionDump.open(tmp_path / "c.npz").intrinsics
    np.savez(tmp_path / "d.npz", poses=poses, intrinsics=K)
    with pytest.raises(FileFormatError, match="'depth' array"):
        PredictionDump.open(tmp_path / "d.npz").depth(0)
    (tmp_path / "e").mkdir()
    (tmp_path / "e" / "poses.txt").write_text("1 2 3\n")
    with pytest.raises(FileFormatError, match="rows of 12 values"):
        PredictionDump.open(tmp_path / "e").poses
    (tmp_path / "e" / "meta.json").write_text('{"crop": [0, 0, 1, 1], "zoom": 2}')
    with pytest.raises(FileFormatError, match="remove the unknown keys"):
        PredictionDump.open(tmp_path / "e").meta
    with pytest.raises(FileFormatError, match="no such path"):
        list_sequences(tmp_path / "missing")
