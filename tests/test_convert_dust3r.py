"""``vlrc-eval convert --from dust3r|mast3r``: the aligned scene's arrays under the names of
the aligners' getters / attributes (DUSt3R PointCloudOptimizer: get_im_poses, get_focals,
get_principal_points, get_depthmaps; MASt3R SparseGA: cam2w, intrinsics, flattened dense
depthmaps)."""
from __future__ import annotations

import numpy as np
import pytest

from vlrc_eval.errors import FileFormatError, ShapeError
from vlrc_eval.io.dumps import PredictionDump
from vlrc_eval.protocols.convert import ConvertJob, run

from _convert_scene import scene


def test_dust3r_focals_and_pp(tmp_path):
    T, K, depth = scene()
    K[:, 1, 1] = K[:, 0, 0]  # DUSt3R has one focal per image
    K[:, 0, 2] += 1.5
    np.savez(tmp_path / "scene.npz", cams2world=T.astype(np.float32), focals=K[:, 0, 0:1],
             pp=K[:, :2, 2], depthmaps=depth, imgs=np.zeros(depth.shape + (3,), np.float32))
    result = run(ConvertJob(fmt="dust3r", src=tmp_path / "scene.npz", out=tmp_path / "d"))
    dump = PredictionDump.open(tmp_path / "d")
    assert np.allclose(dump.poses, T, atol=1e-5)
    assert np.allclose(dump.intrinsics, K)
    assert np.array_equal(dump.depth(2), depth[2])
    assert result.config["preprocess"] == "dust3r-512"


def test_dust3r_default_principal_point(tmp_path):
    T, K, depth = scene(n=2)
    np.savez(tmp_path / "s.npz", cams2world=T, focals=np.array([55.0, 56.0]), depthmaps=depth)
    result = run(ConvertJob(fmt="dust3r", src=tmp_path / "s.npz", out=tmp_path / "d"))
    K_out = PredictionDump.open(tmp_path / "d").intrinsics
    assert np.allclose(K_out[:, 0, 2], 64 / 2) and np.allclose(K_out[:, 1, 2], 48 / 2)
    assert np.allclose(K_out[:, 0, 0], [55.0, 56.0]) and np.allclose(K_out[:, 1, 1], [55, 56])
    assert any("(W/2, H/2)" in n for n in result.stats["notes"])


def test_mast3r_sparse_ga_folder(tmp_path):
    """A folder of .npy: cam2w, intrinsics and flattened dense depth maps + true_shape."""
    T, K, depth = scene()
    folder = tmp_path / "mast3r"
    folder.mkdir()
    np.save(folder / "cam2w.npy", T)
    np.save(folder / "intrinsics.npy", K)
    np.save(folder / "depthmaps.npy", depth.reshape(len(T), -1))
    np.save(folder / "true_shape.npy", np.tile([48, 64], (len(T), 1)))
    run(ConvertJob(fmt="mast3r", src=folder, out=tmp_path / "d"))
    dump = PredictionDump.open(tmp_path / "d")
    assert np.allclose(dump.poses, T) and np.allclose(dump.intrinsics, K)
    assert np.array_equal(dump.depth(1), depth[1])


def test_errors(tmp_path):
    T, K, depth = scene()
    np.savez(tmp_path / "a.npz", cams2world=T, depthmaps=depth)
    with pytest.raises(FileFormatError, match="no focals or intrinsics.*np.savez"):
        run(ConvertJob(fmt="dust3r", src=tmp_path / "a.npz", out=tmp_path / "o"))
    np.savez(tmp_path / "b.npz", cams2world=T, focals=np.ones(3), depthmaps=depth)
    with pytest.raises(ShapeError, match="4 focal lengths"):
        run(ConvertJob(fmt="dust3r", src=tmp_path / "b.npz", out=tmp_path / "o"))
    np.savez(tmp_path / "c.npz", cams2world=T, intrinsics=K, depthmaps=depth.reshape(4, -1))
    with pytest.raises(ShapeError, match="no grid size"):
        run(ConvertJob(fmt="dust3r", src=tmp_path / "c.npz", out=tmp_path / "o"))
    np.savez(tmp_path / "e.npz", cams2world=T, intrinsics=K, depthmaps=depth.reshape(4, -1),
             true_shape=np.array([[48, 64], [48, 64], [32, 96], [48, 64]]))
    with pytest.raises(ShapeError, match="one image size"):
        run(ConvertJob(fmt="dust3r", src=tmp_path / "e.npz", out=tmp_path / "o"))
    np.savez(tmp_path / "f.npz", cams2world=T, focals=np.ones(4), pp=np.ones((3, 2)),
             depthmaps=depth)
    with pytest.raises(ShapeError, match=r"\(4, 2\) principal points"):
        run(ConvertJob(fmt="dust3r", src=tmp_path / "f.npz", out=tmp_path / "o"))
