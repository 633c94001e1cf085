"""Every remaining bad input of the converters gets its one clear error."""
from __future__ import annotations

import numpy as np
import pytest

from vlrc_eval.errors import FileFormatError, ShapeError
from vlrc_eval.io.converters.common import ArrayStore, as_poses, depth_stack, load_npy_map
from vlrc_eval.io.converters.writer import write_dump
from vlrc_eval.protocols.convert import ConvertJob, run

from _convert_scene import scene, tum_rows


def test_unreadable_arrays(tmp_path):
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "depth.npy").write_bytes(b"not numpy")
    with pytest.raises(FileFormatError, match="depth.npy.*unreadable"):
        ArrayStore(tmp_path / "src", "arrays").load("depth")
    with pytest.raises(FileFormatError, match="unreadable"):
        load_npy_map(tmp_path / "src" / "depth.npy")
    np.save(tmp_path / "cube.npy", np.zeros((2, 3, 4, 5)))
    with pytest.raises(ShapeError, match=r"\(H, W\)"):
        load_npy_map(tmp_path / "cube.npy")


def test_bad_arrays():
    with pytest.raises(ShapeError, match="numeric depth"):
        depth_stack(np.array([[["a"]]]), "x")
    with pytest.raises(ShapeError, match=r"\(N, 4, 4\) or \(N, 3, 4\)"):
        as_poses(np.zeros((3, 2, 2)), "x")


def test_monst3r_without_depth(tmp_path):
    T, K, _ = scene()
    np.savetxt(tmp_path / "pred_traj.txt", tum_rows(T))
    with pytest.raises(FileFormatError, match="frame_0000.npy.*none"):
        run(ConvertJob(fmt="monst3r", src=tmp_path, out=tmp_path / "o"))


def test_npy_repeated_frame_numbers(tmp_path):
    T, K, depth = scene()
    (tmp_path / "depth").mkdir()
    np.save(tmp_path / "depth" / "left_1.npy", depth[0])
    np.save(tmp_path / "depth" / "right_1.npy", depth[1])
    with pytest.raises(FileFormatError, match="one file per frame number"):
        run(ConvertJob(fmt="npy", src=tmp_path, out=tmp_path / "o"))


def test_output_of_the_other_kind(tmp_path):
    T, K, depth = scene()
    (tmp_path / "d.npz").mkdir()
    with pytest.raises(FileFormatError, match="the other kind"):
        write_dump(tmp_path / "d.npz", 4, lambda i: depth[i], T, K, np.arange(4),
                   overwrite=True)
