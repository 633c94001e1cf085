"""``vlrc-eval convert --from monst3r|cut3r``: folders made to the layouts MonST3R and CUT3R
write (MonST3R save_tum_poses / save_intrinsics / save_depth_maps; CUT3R demo.py's depth/ and
camera/). Quaternions are written by scipy (what MonST3R's c2w_to_tumpose uses), scalar first.
"""
from __future__ import annotations

import numpy as np
import pytest

from vlrc_eval.errors import ConfigError, FileFormatError, ShapeError
from vlrc_eval.io.dumps import PredictionDump
from vlrc_eval.protocols.convert import ConvertJob, run

from _convert_scene import scene, tum_rows


def write_monst3r(folder, T, K, depth, scalar_first=True, extras=True):
    folder.mkdir(parents=True, exist_ok=True)
    np.savetxt(folder / "pred_traj.txt", tum_rows(T, scalar_first))
    np.savetxt(folder / "pred_intrinsics.txt", K.reshape(-1, 9), fmt="%.6f")
    for i, d in enumerate(depth):
        np.save(folder / f"frame_{i:04d}.npy", d)
        if extras:  # what else MonST3R writes beside them
            np.save(folder / f"conf_{i}.npy", np.ones_like(d))
            np.save(folder / f"init_conf_{i}.npy", np.ones_like(d))
    return folder


@pytest.mark.parametrize("fmt", ["monst3r", "cut3r"])
def test_pred_layout(tmp_path, fmt):
    T, K, depth = scene()
    K = np.round(K, 6)  # what %.6f keeps
    src = write_monst3r(tmp_path / "seq", T, K, depth)
    result = run(ConvertJob(fmt=fmt, src=src, out=tmp_path / "dump"))
    dump = PredictionDump.open(tmp_path / "dump")
    assert np.allclose(dump.poses, T, atol=1e-9)
    assert np.allclose(dump.intrinsics, K)
    for i in range(len(T)):
        assert np.array_equal(dump.depth(i), depth[i])
    assert result.config["preprocess"] == "dust3r-512"
    assert any("wxyz" in n for n in result.stats["notes"])


def test_quaternion_order_matters(tmp_path):
    """A scalar-last (TUM) file read as MonST3R's scalar-first gives other rotations; the
    option reads it right."""
    T, K, depth = scene(seed=2)
    src = write_monst3r(tmp_path / "tum", T, K, depth, scalar_first=False)
    run(ConvertJob(fmt="monst3r", src=src, out=tmp_path / "wrong"))
    assert not np.allclose(PredictionDump.open(tmp_path / "wrong").poses[:, :3, :3],
                           T[:, :3, :3], atol=1e-3)
    run(ConvertJob(fmt="monst3r", src=src, out=tmp_path / "right", quat_order="xyzw"))
    assert np.allclose(PredictionDump.open(tmp_path / "right").poses, T, atol=1e-9)


def test_fx_fy_cx_cy_intrinsics_and_one_line(tmp_path):
    T, K, depth = scene()
    src = write_monst3r(tmp_path / "s", T, K, depth, extras=False)
    np.savetxt(src / "pred_intrinsics.txt", [[60.0, 61.0, 32.0, 24.0]])
    run(ConvertJob(fmt="monst3r", src=src, out=tmp_path / "d"))
    K_out = PredictionDump.open(tmp_path / "d").intrinsics
    assert K_out.shape == (4, 3, 3) and np.allclose(K_out[:, 0, 0], 60.0)
    assert np.allclose(K_out[:, 1, 2], 24.0)


def test_back_to_kitti_images(tmp_path):
    """KITTI 1242x375 through load_images(size=512): a 512x144 grid."""
    T, K, _ = scene(n=2)
    depth = np.full((2, 144, 512), 12.0, np.float32)
    src = write_monst3r(tmp_path / "s", T, K, depth)
    run(ConvertJob(fmt="monst3r", src=src, out=tmp_path / "d", image_size=(1242, 375)))
    dump = PredictionDump.open(tmp_path / "d")
    assert dump.depth_shape == (375, 1242)
    d0 = dump.depth(0)
    assert np.all((d0 == 12.0) | (d0 == 0.0)) and (d0 == 12.0).mean() > 0.9
    assert d0[187, 621] == 12.0


def cut3r_demo(folder, T, K, depth):
    (folder / "depth").mkdir(parents=True)
    (folder / "camera").mkdir()
    (folder / "conf").mkdir()
    for i in range(len(T)):
        np.save(folder / "depth" / f"{i:06d}.npy", depth[i])
        np.save(folder / "conf" / f"{i:06d}.npy", np.ones_like(depth[i]))
        np.savez(folder / "camera" / f"{i:06d}.npz", pose=T[i].astype(np.float32),
                 intrinsics=K[i].astype(np.float32))
    return folder


def test_cut3r_demo_layout(tmp_path):
    T, K, depth = scene()
    src = cut3r_demo(tmp_path / "demo_tmp", T, K, depth)
    run(ConvertJob(fmt="cut3r", src=src, out=tmp_path / "d.npz"))
    dump = PredictionDump.open(tmp_path / "d.npz")
    assert np.allclose(dump.poses, T, atol=1e-5)  # CUT3R saves float32
    assert np.allclose(dump.intrinsics, K, atol=1e-4)
    assert np.array_equal(dump.depth(3), depth[3])


def test_errors(tmp_path):
    T, K, depth = scene()
    src = write_monst3r(tmp_path / "s", T[:3], K[:3], depth[:3], extras=False)
    np.save(src / "frame_0003.npy", depth[3])
    with pytest.raises(ShapeError, match="4 poses.*found 3"):
        run(ConvertJob(fmt="monst3r", src=src, out=tmp_path / "o"))
    (src / "frame_0003.npy").unlink()
    (src / "pred_intrinsics.txt").unlink()
    with pytest.raises(FileFormatError, match="pred_intrinsics.txt.*no such file"):
        run(ConvertJob(fmt="monst3r", src=src, out=tmp_path / "o"))
    (src / "pred_traj.txt").write_text("0 1 2 3 0 0 0 0\n1 1 2 3 1 0 0 0\n2 1 2 3 1 0 0 0\n")
    np.savetxt(src / "pred_intrinsics.txt", K[:3].reshape(-1, 9))
    with pytest.raises(ShapeError, match=r"pred_traj.txt:1.*zero quaternion"):
        run(ConvertJob(fmt="monst3r", src=src, out=tmp_path / "o"))
    (src / "pred_traj.txt").write_text("0 1 2 3 1 0 0\n")
    with pytest.raises(FileFormatError, match="rows of 8 values"):
        run(ConvertJob(fmt="monst3r", src=src, out=tmp_path / "o"))
    with pytest.raises(ConfigError, match="wxyz, xyzw"):
        run(ConvertJob(fmt="monst3r", src=write_monst3r(tmp_path / "q", T, K, depth),
                       out=tmp_path / "o", quat_order="zyxw"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileFormatError, match="neither layout"):
        run(ConvertJob(fmt="cut3r", src=tmp_path / "empty", out=tmp_path / "o"))
    (tmp_path / "gap").mkdir()
    write_monst3r(tmp_path / "gap", T[:2], K[:2], depth[:2], extras=False)
    (tmp_path / "gap" / "frame_0001.npy").rename(tmp_path / "gap" / "frame_0005.npy")
    with pytest.raises(FileFormatError, match="frame_0000.npy .. frame_0001.npy"):
        run(ConvertJob(fmt="monst3r", src=tmp_path / "gap", out=tmp_path / "o"))
    with pytest.raises(FileFormatError, match="MonST3R / CUT3R output folder"):
        run(ConvertJob(fmt="monst3r", src=tmp_path / "nope", out=tmp_path / "o"))
    demo = cut3r_demo(tmp_path / "demo", T, K, depth)
    (demo / "camera" / "000002.npz").unlink()
    with pytest.raises(FileFormatError, match="4 depth and 3 camera files"):
        run(ConvertJob(fmt="cut3r", src=demo, out=tmp_path / "o"))
