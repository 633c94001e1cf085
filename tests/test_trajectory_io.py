"""Trajectory readers, format detection, association and every bad input's one-line error."""
from __future__ import annotations

import numpy as np
import pytest

from vlrc_eval.errors import ConfigError, ConventionError, FileFormatError, ShapeError
from vlrc_eval.geometry.transforms import matrix_to_quat_xyzw
from vlrc_eval.datasets.kitti import calib_for_poses as find_kitti_calib, poses_folder_of_root
from vlrc_eval.io.trajectories import (associate_stamps, detect_trajectory_format,
                                       list_trajectories, read_trajectory)
from test_alignment import random_trajectory


def write_tum(path, stamps, T):
    q = matrix_to_quat_xyzw(T[:, :3, :3])
    rows = np.column_stack([stamps, T[:, :3, 3], q])
    path.write_text("# t tx ty tz qx qy qz qw\n" + "\n".join(
        " ".join(f"{v:.9f}" for v in r) for r in rows) + "\n")
    return path


def write_kitti(path, T, frames=None):
    rows = T[:, :3, :4].reshape(len(T), 12)
    if frames is not None:
        rows = np.column_stack([frames, rows])
    path.write_text("\n".join(" ".join(f"{v:.12g}" for v in r) for r in rows) + "\n")
    return path


@pytest.fixture
def traj():
    return random_trajectory(np.random.default_rng(0), 20)


def test_formats_detected_from_content(tmp_path, traj):
    tum = write_tum(tmp_path / "a.txt", np.arange(20) * 0.1, traj)
    kit = write_kitti(tmp_path / "b.txt", traj)
    idx = write_kitti(tmp_path / "c.txt", traj[:5], frames=[0, 2, 3, 7, 9])
    np.save(tmp_path / "d.npy", traj)
    assert [detect_trajectory_format(p) for p in (tum, kit, idx, tmp_path / "d.npy")] == \
        ["tum", "kitti", "kitti-indexed", "npy"]
    t = read_trajectory(tum)
    assert t.fmt == "tum" and t.frames is None and t.poses.shape == (20, 4, 4)
    np.testing.assert_allclose(t.poses, traj, atol=1e-8)
    np.testing.assert_allclose(read_trajectory(kit).poses, traj, atol=1e-11)
    i = read_trajectory(idx)
    assert i.frames.tolist() == [0, 2, 3, 7, 9] and i.stamps is None
    n = read_trajectory(tmp_path / "d.npy")
    assert n.fmt == "npy" and n.frames.tolist() == list(range(20))
    np.save(tmp_path / "e.npy", traj[:, :3])
    np.testing.assert_array_equal(read_trajectory(tmp_path / "e.npy").poses, traj)
    # --format override: a 12-column file read as TUM is refused
    with pytest.raises(FileFormatError, match=r"8 values a row \(tum\)"):
        read_trajectory(kit, "tum")
    with pytest.raises(ConfigError, match="one of tum"):
        read_trajectory(kit, "csv")


def test_dump_poses_and_frames(tmp_path, traj):
    np.savez(tmp_path / "seq.npz", poses=traj, frames=np.arange(20) * 2)
    t = read_trajectory(tmp_path / "seq.npz")
    assert t.fmt == "dump" and t.frames[-1] == 38
    (tmp_path / "s2").mkdir()
    write_kitti(tmp_path / "s2" / "poses.txt", traj)
    assert read_trajectory(tmp_path / "s2").fmt == "dump"


def test_wrong_width(tmp_path):
    p = tmp_path / "w.txt"
    p.write_text("1 2 3 4 5 6 7\n")
    with pytest.raises(FileFormatError, match=r"w.txt:1: expected 8 values a row \(TUM"):
        read_trajectory(p)
    p.write_text(" ".join(["1"] * 12) + "\n" + " ".join(["1"] * 11) + "\n")
    with pytest.raises(FileFormatError, match=r"w.txt:2: expected 12 values a row"):
        read_trajectory(p)
    p.write_text("1 2 x 4 5 6 7 8\n")
    with pytest.raises(FileFormatError, match="expected numbers"):
        read_trajectory(p)
    p.write_text("# nothing\n")
    with pytest.raises(FileFormatError, match="empty file"):
        read_trajectory(p)
    p.write_bytes(b"\x00\xff\xfe binary")
    with pytest.raises(FileFormatError, match="binary data"):
        read_trajectory(p)
    with pytest.raises(FileFormatError, match="no such file"):
        read_trajectory(tmp_path / "missing.txt")
    np.save(tmp_path / "bad.npy", np.zeros((3, 4)))
    with pytest.raises(ShapeError, match=r"poses of shape \(N, 4, 4\)"):
        read_trajectory(tmp_path / "bad.npy")
    (tmp_path / "junk.npy").write_bytes(b"not numpy")
    with pytest.raises(FileFormatError, match="unreadable"):
        read_trajectory(tmp_path / "junk.npy")


def test_non_orthonormal_rotation(tmp_path, traj):
    bad = traj.copy()
    bad[3, :3, :3] *= 1.01
    with pytest.raises(ConventionError, match=r"k.txt:4: expected an orthonormal rotation"):
        read_trajectory(write_kitti(tmp_path / "k.txt", bad))
    bad = traj.copy()
    bad[2, :3, 0] *= -1  # a reflection
    with pytest.raises(ConventionError, match="reflection"):
        read_trajectory(write_kitti(tmp_path / "k.txt", bad))
    p = tmp_path / "q.txt"
    p.write_text("0 0 0 0 0 0 0 2\n")
    with pytest.raises(ConventionError, match=r"unit quaternion"):
        read_trajectory(p)
    np.save(tmp_path / "n.npy", bad)
    with pytest.raises(ConventionError, match=r"n.npy \(pose 2\)"):
        read_trajectory(tmp_path / "n.npy")


def test_nan(tmp_path, traj):
    bad = traj.copy()
    bad[5, 0, 3] = np.nan
    with pytest.raises(ShapeError, match=r"k.txt:6: expected finite values"):
        read_trajectory(write_kitti(tmp_path / "k.txt", bad))
    with pytest.raises(ShapeError, match=r"t.txt:7: expected finite values"):
        read_trajectory(write_tum(tmp_path / "t.txt", np.arange(20.0), bad))


def test_duplicated_and_unsorted_stamps(tmp_path, traj):
    stamps = np.arange(20) * 0.1
    stamps[4] = stamps[3]
    p = write_tum(tmp_path / "t.txt", stamps, traj)
    with pytest.raises(FileFormatError, match=r"t.txt:6: expected strictly increasing "
                       r"timestamps, found a duplicated timestamp"):
        read_trajectory(p)
    assert len(read_trajectory(p, allow_duplicate_stamps=True)) == 20
    stamps[4] = 0.0
    with pytest.raises(FileFormatError, match=r"found a decreasing timestamp"):
        read_trajectory(write_tum(tmp_path / "t.txt", stamps, traj), allow_duplicate_stamps=True)
    with pytest.raises(FileFormatError, match=r"strictly increasing frame indices"):
        read_trajectory(write_kitti(tmp_path / "i.txt", traj[:3], frames=[0, 5, 5]))
    with pytest.raises(FileFormatError, match=r"non-negative integer frame index"):
        read_trajectory(write_kitti(tmp_path / "i.txt", traj[:3], frames=[0, 1.5, 3]))


def test_association_matches_evo():
    sync = pytest.importorskip("evo.core.sync")
    rng = np.random.default_rng(1)
    a = np.cumsum(rng.uniform(0.005, 0.05, 300))
    b = np.cumsum(rng.uniform(0.005, 0.08, 200)) + 0.3
    for gt, pred in ((a, b), (b, a), (a, a + 0.004)):
        for max_diff in (0.01, 0.02):
            ig, ip = associate_stamps(gt, pred, max_diff)
            second_longer = len(pred) > len(gt)
            short, long_ = (gt, pred) if second_longer else (pred, gt)
            i_s, i_l = sync.matching_time_indices(short, long_, max_diff)
            ref = (i_s, i_l) if second_longer else (i_l, i_s)
            assert ig.tolist() == list(ref[0]) and ip.tolist() == list(ref[1])
    ig, _ = associate_stamps(a, a + 100.0)
    assert ig.size == 0


def test_folders_and_kitti_root(tmp_path, traj):
    root = tmp_path / "kitti"
    (root / "poses").mkdir(parents=True)
    (root / "sequences" / "09").mkdir(parents=True)
    write_kitti(root / "poses" / "09.txt", traj)
    write_kitti(root / "poses" / "10.txt", traj)
    (root / "sequences" / "09" / "calib.txt").write_text("P2: " + " ".join(["1"] * 12))
    seqs, single = list_trajectories(poses_folder_of_root(root))
    assert sorted(seqs) == ["09", "10"] and not single
    assert poses_folder_of_root(tmp_path) == tmp_path
    assert find_kitti_calib(root / "poses" / "09.txt", "09") == \
        root / "sequences" / "09" / "calib.txt"
    assert find_kitti_calib(root / "poses" / "10.txt", "10") is None
    seqs, single = list_trajectories(root / "poses" / "09.txt")
    assert single and list(seqs) == ["09"]
    (tmp_path / "dup").mkdir()
    write_kitti(tmp_path / "dup" / "a.txt", traj)
    np.save(tmp_path / "dup" / "a.npy", traj)
    with pytest.raises(FileFormatError, match="one trajectory per sequence name"):
        list_trajectories(tmp_path / "dup")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileFormatError, match="found none"):
        list_trajectories(tmp_path / "empty")
    with pytest.raises(FileFormatError, match="no such path"):
        list_trajectories(tmp_path / "nope")


def test_more_reader_exceptions(tmp_path, traj):
    p = tmp_path / "bin.txt"
    p.write_bytes(b"\xff\xfe\x00 binary")
    with pytest.raises(FileFormatError, match="binary data"):
        read_trajectory(p, "kitti")
    with pytest.raises(FileFormatError, match="no such file"):
        read_trajectory(tmp_path / "missing.txt", "kitti")
    np.savez(tmp_path / "d.npz", poses=traj[:5], frames=np.arange(3))
    with pytest.raises(FileFormatError, match="as many frames as poses"):
        read_trajectory(tmp_path / "d.npz")
