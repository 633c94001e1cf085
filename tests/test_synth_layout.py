"""The files of ``vlrc-eval synth``: KITTI layout read back with the toolkit's readers, KITTI's
calibration values, byte-identical output per seed, user meshes, the CLI."""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from vlrc_eval.cli.main import main
from vlrc_eval.io.depth_sources import open_depth_source
from vlrc_eval.io.dumps import PredictionDump, list_sequences
from vlrc_eval.datasets.kitti import image_paths, list_kitti_sequences, sequence_length
from vlrc_eval.datasets.pseudo_labels import label_path
from vlrc_eval.io.kitti import project_lidar, read_calib, read_velodyne
from vlrc_eval.io.labels import read_label_png
from vlrc_eval.io.trajectories import read_kitti_poses, read_numeric_rows
from vlrc_eval.protocols.synth import SynthConfig, SynthJob, read_manifest, run
from vlrc_eval.synth.writer import KITTI_HEIGHT, KITTI_WIDTH, kitti_calibration

CONFIG = SynthConfig(frames=5, seed=1, width=160, height=48, lidar_azimuth=256)


@pytest.fixture(scope="module")
def out(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("synth_layout")
    run(SynthJob(path, CONFIG))
    return path


def digests(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_layout_reads_back_through_the_toolkit_readers(out):
    seq = out / "sequences" / "00"
    n, H, W = CONFIG.frames, CONFIG.height, CONFIG.width
    calib = read_calib(seq / "calib.txt")
    assert sorted(calib.P) == ["P0", "P1", "P2", "P3"] and calib.Tr is not None
    poses = read_kitti_poses(out / "poses" / "00.txt")
    assert poses.shape == (n, 4, 4)
    np.testing.assert_array_equal(poses[0], np.eye(4))  # KITTI: world = camera 0 of frame 0
    times = read_numeric_rows(seq / "times.txt", "times", (1,))[:, 0]
    np.testing.assert_allclose(times, np.arange(n) * 0.1)
    assert list_kitti_sequences(out) == ["00"] and sequence_length(out, "00") == n
    images = image_paths(out, "00")
    assert sorted(images) == list(range(n))
    for i in range(n):
        rgb = cv2.imread(str(images[i]), cv2.IMREAD_UNCHANGED)
        assert rgb.shape == (H, W, 3) and rgb.dtype == np.uint8
        labels = read_label_png(label_path(out / "labels", "00", i), (H, W))
        assert labels.max() <= 18
        scan = read_velodyne(seq / "velodyne" / f"{i:06d}.bin")
        uv, z, _ = project_lidar(scan, calib.projection("P2"), calib.velo_to_cam0(), (H, W))
        assert len(uv) > 1000 and (z > 0).all()
    assert list_sequences(out / "gt") == {"00": out / "gt" / "00"}
    dump = PredictionDump.open(out / "gt" / "00")
    assert len(dump) == n and dump.depth_shape == (H, W)
    np.testing.assert_array_equal(dump.frames, np.arange(n))
    assert dump.depth(0).dtype == np.float32 and (dump.depth(0) > 0).mean() > 0.5
    np.testing.assert_allclose(dump.intrinsics, np.repeat(calib.K("P2")[None], n, 0), atol=1e-9)
    # the depth command reads the same folder as a depth source
    seqs, _ = open_depth_source(out / "gt" / "00", 256.0)
    assert list(seqs["00"].keys) == list(range(n))
    manifest = read_manifest(out)
    assert manifest.command == "synth" and manifest.metrics["n_frames"] == n


def test_sky_is_label_10_with_invalid_depth(out):
    depth = np.load(out / "gt" / "00" / "depth" / "000000.npy")
    labels = cv2.imread(str(out / "labels" / "00" / "000000.png"), cv2.IMREAD_UNCHANGED)
    assert ((labels == 10) == (depth == 0)).all() and (labels == 10).any()
    assert (labels[: CONFIG.height // 4] == 10).mean() > (labels[-CONFIG.height // 4:] == 10).mean()


def test_kitti_00_calibration_at_its_own_size(shared_fixtures):
    """Golden: the values written at 1241 x 376 are KITTI odometry 00's calib.txt (fixture from
    MonoScene's repository, ../shared/fixtures/monoscene/calib.txt)."""
    ours = read_calib_text(kitti_calibration())
    theirs = read_calib(shared_fixtures / "monoscene" / "calib.txt")
    for name in ("P0", "P1", "P2", "P3"):
        np.testing.assert_array_equal(ours.P[name], theirs.P[name])
    np.testing.assert_array_equal(ours.Tr, theirs.Tr)


def read_calib_text(calib, tmp=None):
    import tempfile

    from vlrc_eval.synth.writer import calib_text

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "calib.txt"
        path.write_text(calib_text(*calib))
        return read_calib(path)


def test_other_sizes_resample_the_projections():
    P, _ = kitti_calibration(620, 188)
    P_full, _ = kitti_calibration()
    K, K_full = P["P2"][:, :3], P_full["P2"][:, :3]
    sx, sy = 620 / KITTI_WIDTH, 188 / KITTI_HEIGHT
    assert K[0, 0] == pytest.approx(K_full[0, 0] * sx)
    assert K[1, 1] == pytest.approx(K_full[1, 1] * sy)
    assert K[0, 2] == pytest.approx((K_full[0, 2] + 0.5) * sx - 0.5)  # half-pixel rule
    assert K[1, 2] == pytest.approx((K_full[1, 2] + 0.5) * sy - 0.5)
    # the baseline (K^-1 P[:, 3]) does not depend on the image size
    np.testing.assert_allclose(np.linalg.solve(K, P["P2"][:, 3]),
                               np.linalg.solve(K_full, P_full["P2"][:, 3]), atol=1e-12)


def test_same_seed_gives_byte_identical_files(out, tmp_path):
    run(SynthJob(tmp_path / "again", CONFIG))
    assert digests(tmp_path / "again") == digests(out)
    run(SynthJob(tmp_path / "other", SynthConfig(**{**CONFIG.__dict__, "seed": 2})))
    other = digests(tmp_path / "other")
    assert other["poses/00.txt"] != digests(out)["poses/00.txt"]


def test_user_mesh_with_labels_reproduces_the_sequence(out, tmp_path):
    """--mesh with --mesh-labels and --poses: ray-casting the written mesh (KITTI world frame)
    from the written camera-0 poses gives the same depth and labels."""
    config = SynthConfig(frames=CONFIG.frames, width=CONFIG.width, height=CONFIG.height,
                         lidar_azimuth=256, mesh=str(out / "scene" / "mesh.ply"),
                         mesh_labels=str(out / "scene" / "mesh_labels.npy"),
                         poses=str(out / "poses" / "00.txt"))
    again = tmp_path / "again"
    result = run(SynthJob(again, config))
    assert result.inputs["mesh"]["sha256"] == hashlib.sha256(
        (out / "scene" / "mesh.ply").read_bytes()).hexdigest()
    np.testing.assert_allclose(read_kitti_poses(again / "poses" / "00.txt"),
                               read_kitti_poses(out / "poses" / "00.txt"), atol=1e-8)
    for i in range(CONFIG.frames):
        a = np.load(out / "gt" / "00" / "depth" / f"{i:06d}.npy")
        b = np.load(again / "gt" / "00" / "depth" / f"{i:06d}.npy")
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-4)
        la = cv2.imread(str(out / "labels" / "00" / f"{i:06d}.png"), cv2.IMREAD_UNCHANGED)
        lb = cv2.imread(str(again / "labels" / "00" / f"{i:06d}.png"), cv2.IMREAD_UNCHANGED)
        assert (la == lb).mean() > 0.999  # float32 round trip may move a ray across an edge


def test_user_mesh_labelled_by_palette_colours(out, tmp_path):
    """Without --mesh-labels the vertex colours (Cityscapes palette) give the classes."""
    from vlrc_eval.synth.scene import load_mesh

    mesh = load_mesh(out / "scene" / "mesh.ply")
    np.testing.assert_array_equal(mesh.labels, np.load(out / "scene" / "mesh_labels.npy"))
    per_vertex = tmp_path / "ids.txt"
    ids = np.zeros(len(mesh.vertices), dtype=int)
    ids[mesh.triangles[:, 0]] = mesh.labels
    np.savetxt(per_vertex, ids, fmt="%d")
    by_vertex = load_mesh(out / "scene" / "mesh.ply", per_vertex)
    np.testing.assert_array_equal(by_vertex.labels, mesh.labels)


def test_cli_synth(tmp_path, capsys):
    target = tmp_path / "cli"
    with pytest.raises(SystemExit) as exc:
        main(["synth", str(target), "--n-frames", "2", "--width", "64", "--height", "32",
              "--lidar-azimuth", "64", "--format", "json", "-o", str(tmp_path / "r.json")])
    captured = capsys.readouterr()
    assert exc.value.code == 0, captured.err
    data = json.loads(captured.out)
    assert data["schema"] == "vlrc-eval/synth" and data["config"]["frames"] == 2
    assert json.loads((tmp_path / "r.json").read_text())["metrics"] == data["metrics"]
    assert (target / "models" / "synth_clip.onnx").is_file()


def test_cli_synth_bad_option_is_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["synth", str(tmp_path / "x"), "--n-frames", "1"])
    err = capsys.readouterr().err
    assert exc.value.code == 1
    assert err.startswith("error: --n-frames") and err.count("\n") == 1
