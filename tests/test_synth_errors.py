"""Every bad input of ``vlrc-eval synth`` gets its one-line error."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vlrc_eval.errors import ConfigError, FileFormatError, ShapeError
from vlrc_eval.protocols.synth import SynthConfig, SynthJob, read_manifest, run
from vlrc_eval.synth.scene import load_mesh


@pytest.mark.parametrize("changes, match", [
    ({"frames": 1}, "--n-frames"),
    ({"width": 8}, "--width"),
    ({"height": 9000}, "--height"),
    ({"sequence": "../00"}, "--sequence"),
    ({"step": 0.0}, "--step"),
    ({"lidar_azimuth": 4}, "--lidar-azimuth"),
    ({"poses": "p.txt"}, "--mesh FILE with them"),
])
def test_config_errors(changes, match, tmp_path):
    with pytest.raises(ConfigError, match=match):
        run(SynthJob(tmp_path, SynthConfig(**changes)))


def write_ply(path: Path, colours: bool = True, faces: bool = True) -> Path:
    """A unit quad (2 triangles, 4 vertices) as ASCII PLY, painted road purple or not."""
    header = ["ply", "format ascii 1.0", "element vertex 4", "property float x",
              "property float y", "property float z"]
    if colours:
        header += ["property uchar red", "property uchar green", "property uchar blue"]
    header += [f"element face {2 if faces else 0}", "property list uchar int vertex_indices",
               "end_header"]
    colour = " 128 64 128" if colours else ""
    rows = [f"{x} {y} 0{colour}" for x, y in ((0, 0), (1, 0), (1, 1), (0, 1))]
    rows += ["3 0 1 2", "3 0 2 3"] if faces else []
    path.write_text("\n".join(header + rows) + "\n")
    return path


def test_mesh_missing(tmp_path):
    with pytest.raises(FileFormatError, match="no such file"):
        load_mesh(tmp_path / "none.ply")


def test_mesh_without_triangles(tmp_path):
    with pytest.raises(FileFormatError, match="no triangles"):
        load_mesh(write_ply(tmp_path / "m.ply", faces=False))


def test_mesh_without_class_ids(tmp_path):
    with pytest.raises(FileFormatError, match="--mesh-labels"):
        load_mesh(write_ply(tmp_path / "m.ply", colours=False))


def test_mesh_colours_outside_the_palette(tmp_path):
    path = write_ply(tmp_path / "m.ply")
    path.write_text(path.read_text().replace("128 64 128", "1 2 3"))
    with pytest.raises(FileFormatError, match="Cityscapes palette"):
        load_mesh(path)


def test_mesh_palette_colours_give_trainids(tmp_path):
    mesh = load_mesh(write_ply(tmp_path / "m.ply"))
    np.testing.assert_array_equal(mesh.labels, [0, 0])


def test_labels_of_the_wrong_count(tmp_path):
    ids = tmp_path / "ids.npy"
    np.save(ids, np.zeros(3, dtype=np.int64))
    with pytest.raises(ShapeError, match="one per triangle"):
        load_mesh(write_ply(tmp_path / "m.ply"), ids)


def test_labels_outside_the_trainids(tmp_path):
    ids = tmp_path / "ids.txt"
    ids.write_text("0\n19\n")
    with pytest.raises(ShapeError, match="trainIds 0..18 or 255"):
        load_mesh(write_ply(tmp_path / "m.ply"), ids)
    ids.write_text("0\n255\n")
    assert list(load_mesh(write_ply(tmp_path / "m.ply"), ids).labels) == [0, 255]


def test_labels_file_missing_or_unreadable(tmp_path):
    mesh = write_ply(tmp_path / "m.ply")
    with pytest.raises(FileFormatError, match="no such file"):
        load_mesh(mesh, tmp_path / "none.npy")
    (tmp_path / "bad.npy").write_bytes(b"not numpy")
    with pytest.raises(FileFormatError, match="unreadable"):
        load_mesh(mesh, tmp_path / "bad.npy")
    (tmp_path / "bad.txt").write_text("road\nsky\n")
    with pytest.raises(FileFormatError, match="one integer id per line"):
        load_mesh(mesh, tmp_path / "bad.txt")
    (tmp_path / "frac.txt").write_text("0.5\n1\n")
    with pytest.raises(ShapeError, match="integer trainIds"):
        load_mesh(mesh, tmp_path / "frac.txt")


def test_too_few_poses(tmp_path):
    mesh = write_ply(tmp_path / "m.ply")
    poses = tmp_path / "poses.txt"
    poses.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n" * 3)
    with pytest.raises(ShapeError, match="at least 5 poses"):
        run(SynthJob(tmp_path / "out", SynthConfig(frames=5, width=32, height=16, mesh=str(mesh),
                                                poses=str(poses))))


def test_poses_that_are_not_rotations(tmp_path):
    mesh = write_ply(tmp_path / "m.ply")
    poses = tmp_path / "poses.txt"
    poses.write_text("2 0 0 0 0 1 0 0 0 0 1 0\n" * 2)
    with pytest.raises(ShapeError, match="rotations"):
        run(SynthJob(tmp_path / "out", SynthConfig(frames=2, width=32, height=16, mesh=str(mesh),
                                                poses=str(poses))))


def test_a_user_mesh_with_poses_renders(tmp_path):
    """A camera 1 m above the quad looking straight down sees road at z-depth 1."""
    mesh = write_ply(tmp_path / "m.ply")
    poses = tmp_path / "poses.txt"
    # camera at (0.5, 0.5, 1) looking down -z: x right = +x, y down = -y, z forward = -z
    poses.write_text("1 0 0 0.5 0 -1 0 0.5 0 0 -1 1\n" * 2)
    run(SynthJob(tmp_path / "out", SynthConfig(frames=2, width=32, height=16, lidar_azimuth=64,
                                               mesh=str(mesh), poses=str(poses))))
    depth = np.load(tmp_path / "out" / "gt" / "00" / "depth" / "000000.npy")
    # camera 2 sits 6 cm beside camera 0 and 3.8 mm behind it (P2[2, 3] = 3.78e-3)
    seen = depth[depth > 0]
    assert seen.size > 50 and np.allclose(seen, 1.0 + 3.779761e-3, atol=1e-5)


def test_read_manifest_of_a_folder_without_one(tmp_path):
    assert read_manifest(tmp_path) is None
    (tmp_path / "synth.json").write_text("{")
    assert read_manifest(tmp_path) is None


TINY = dict(width=32, height=16, lidar_azimuth=32)


def test_never_writes_into_a_folder_of_other_data(tmp_path):
    kitti = tmp_path / "kitti"
    (kitti / "sequences" / "00").mkdir(parents=True)
    (kitti / "sequences" / "00" / "calib.txt").write_text("P0: ...\n")
    with pytest.raises(ConfigError, match="synth never writes over other data"):
        run(SynthJob(kitti, SynthConfig(frames=2, **TINY)))
    (tmp_path / "file").write_text("x")
    with pytest.raises(ConfigError, match="found a file"):
        run(SynthJob(tmp_path / "file", SynthConfig(frames=2, **TINY)))


def test_a_shorter_rerun_leaves_one_consistent_sequence(tmp_path):
    from vlrc_eval.io.dumps import PredictionDump

    run(SynthJob(tmp_path / "s", SynthConfig(frames=4, **TINY)))
    run(SynthJob(tmp_path / "s", SynthConfig(frames=2, **TINY)))
    dump = PredictionDump.open(tmp_path / "s" / "gt" / "00")
    assert len(dump) == 2 and dump.poses.shape == (2, 4, 4)
    assert sorted(p.name for p in (tmp_path / "s" / "labels" / "00").iterdir()) == [
        "000000.png", "000001.png"]
    assert len(list((tmp_path / "s" / "sequences" / "00" / "velodyne").iterdir())) == 2


def test_a_second_sequence_into_one_root_is_refused(tmp_path, capsys):
    from _bad_inputs import run_cli

    run(SynthJob(tmp_path / "s", SynthConfig(frames=2, **TINY)))
    manifest = (tmp_path / "s" / "synth.json").read_bytes()
    with pytest.raises(ConfigError, match="expected a root for sequence 01 alone.*found "
                       "sequence 00 generated there already.*--sequence 00 to regenerate"):
        run(SynthJob(tmp_path / "s", SynthConfig(frames=2, sequence="01", **TINY)))
    assert (tmp_path / "s" / "synth.json").read_bytes() == manifest  # untouched
    assert not (tmp_path / "s" / "sequences" / "01").exists()
    code, _, err = run_cli(["synth", tmp_path / "s", "--sequence", "01", "--n-frames", "2"],
                           capsys)
    assert code == 1 and err.count("\n") == 1 and "sequence 00 generated there" in err
    run(SynthJob(tmp_path / "s", SynthConfig(frames=2, **TINY)))  # regenerating 00 is fine


def test_an_unfinished_generation_is_not_reused(tmp_path, monkeypatch):
    import vlrc_eval.synth.lidar as lidar

    def broken(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(lidar, "scan", broken)
    with pytest.raises(KeyboardInterrupt):
        run(SynthJob(tmp_path / "s", SynthConfig(frames=2, **TINY)))
    assert (tmp_path / "s" / "synth.json").is_file() and read_manifest(tmp_path / "s") is None
    monkeypatch.undo()
    # the rerun is allowed and completes
    run(SynthJob(tmp_path / "s", SynthConfig(frames=2, **TINY)))
    assert read_manifest(tmp_path / "s").stats["complete"] is True


def test_a_png_opencv_cannot_write(tmp_path, monkeypatch):
    import cv2

    from vlrc_eval.synth.writer import write_png

    monkeypatch.setattr(cv2, "imwrite", lambda *a, **k: False)
    with pytest.raises(OSError, match="OpenCV could not write the PNG"):
        write_png(tmp_path / "a.png", np.zeros((4, 4, 3), np.uint8))
    assert not list(tmp_path.iterdir())  # no temporary file left behind


def test_a_user_mesh_without_poses_follows_the_street_path(tmp_path):
    """No --poses: camera 0 rides 1.65 m above z = 0 from the origin along +x (z up)."""
    mesh = write_ply(tmp_path / "m.ply")
    text = mesh.read_text()
    for a, b in (("0 0 0", "-100 -100 0"), ("1 0 0", "100 -100 0"), ("1 1 0", "100 100 0"),
                 ("0 1 0", "-100 100 0")):
        text = text.replace(f"\n{a} 128", f"\n{b} 128", 1)
    mesh.write_text(text)
    run(SynthJob(tmp_path / "out", SynthConfig(frames=2, width=64, height=32, lidar_azimuth=64,
                                               mesh=str(mesh))))
    depth = np.load(tmp_path / "out" / "gt" / "00" / "depth" / "000000.npy")
    assert (depth[:12] == 0).all() and (depth[-8:] > 0).all()  # sky above, road below
    # the bottom row looks down at the road 1.65 m below: z = 1.65 fy / (v - cy)
    fy, cy = 718.856 * 32 / 376, (185.2157 + 0.5) * 32 / 376 - 0.5
    assert np.median(depth[-1]) == pytest.approx(1.65 * fy / (31 - cy), rel=0.05)
