"""``vlrc-eval convert`` as a user runs it, and the dump writer (folder / npz, atomic)."""
from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from vlrc_eval.cli.main import main
from vlrc_eval.errors import ConfigError, FileFormatError, ShapeError
from vlrc_eval.io.converters import converter
from vlrc_eval.io.converters.writer import write_dump
from vlrc_eval.io.dumps import PredictionDump
from vlrc_eval.io.npz_members import load_member
from vlrc_eval.protocols.convert import ConvertJob, parse_size, run

from _convert_scene import scene, world_to_camera


def run_cli(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


@pytest.fixture
def vggt_file(tmp_path):
    T, K, depth = scene()
    np.savez(tmp_path / "predictions.npz", depth=depth[..., None],
             extrinsic=world_to_camera(T)[:, :3], intrinsic=K)
    return tmp_path / "predictions.npz", (T, K, depth)


def test_cli_roundtrip_and_json(vggt_file, tmp_path, capsys):
    src, (T, K, depth) = vggt_file
    code, out, err = run_cli(["convert", "--from", "vggt", src, tmp_path / "dump", "-o",
                              tmp_path / "convert.json"], capsys)
    assert code == 0 and "frames" in out and "note: VGGT extrinsic is world-to-camera" in err
    summary = json.loads((tmp_path / "convert.json").read_text())
    assert summary["schema"] == "vlrc-eval/convert" and summary["metrics"]["n_frames"] == 4
    assert np.allclose(PredictionDump.open(tmp_path / "dump").poses, T)


def test_cli_errors_are_one_line(vggt_file, tmp_path, capsys):
    src, _ = vggt_file
    for args in (["--image-size", "big"], ["--image-size", "1242x375"],
                 ["--resolution", "original"], ["--frame-step", "0"]):
        code, _, err = run_cli(["convert", "--from", "vggt", src, tmp_path / "x", *args], capsys)
        assert code == 1 and err.startswith("error: ") and len(err.strip().splitlines()) == 1
    run_cli(["convert", "--from", "vggt", src, tmp_path / "x"], capsys)
    code, _, err = run_cli(["convert", "--from", "vggt", src, tmp_path / "x"], capsys)
    assert code == 1 and "--overwrite" in err
    code, _, _ = run_cli(["convert", "--from", "vggt", src, tmp_path / "x", "--overwrite",
                          "-q"], capsys)
    assert code == 0


def test_npz_equals_folder_and_is_mappable(vggt_file, tmp_path):
    src, (T, K, depth) = vggt_file
    run(ConvertJob(fmt="vggt", src=src, out=tmp_path / "d"))
    run(ConvertJob(fmt="vggt", src=src, out=tmp_path / "d.npz"))
    a, b = PredictionDump.open(tmp_path / "d"), PredictionDump.open(tmp_path / "d.npz")
    assert np.array_equal(a.frames, b.frames) and np.array_equal(a.poses, b.poses)
    assert np.array_equal(a.intrinsics, b.intrinsics)
    for i in range(len(T)):
        assert np.array_equal(a.depth(i), b.depth(i))
    with zipfile.ZipFile(tmp_path / "d.npz") as zf:
        assert all(i.compress_type == zipfile.ZIP_STORED for i in zf.infolist())
    assert isinstance(load_member(tmp_path / "d.npz", "depth"), np.memmap)
    with np.load(tmp_path / "d.npz") as data:  # a plain numpy reader agrees
        assert np.array_equal(data["depth"], depth)


def test_interrupted_write_leaves_nothing(tmp_path):
    T, K, depth = scene()

    def failing(i):
        if i == 2:
            raise KeyboardInterrupt
        return depth[i]

    for out in (tmp_path / "d", tmp_path / "d.npz"):
        with pytest.raises(KeyboardInterrupt):
            write_dump(out, 4, failing, T, K, np.arange(4))
        assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_overwrite_replaces(tmp_path):
    T, K, depth = scene()
    write_dump(tmp_path / "d", 4, lambda i: depth[i], T, K, np.arange(4))
    write_dump(tmp_path / "d", 2, lambda i: depth[i] + 1, T[:2], K[:2], np.arange(2),
               overwrite=True)
    dump = PredictionDump.open(tmp_path / "d")
    assert len(dump) == 2 and np.array_equal(dump.depth(1), depth[1] + 1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]
    with pytest.raises(FileFormatError, match="it exists"):
        write_dump(tmp_path / "d", 1, lambda i: depth[i], T[:1], K[:1], np.arange(1))


def test_mixed_sizes_refused(tmp_path):
    T, K, depth = scene()
    maps = [depth[0], depth[1], depth[2][:10], depth[3]]
    for out in (tmp_path / "d", tmp_path / "d.npz"):
        with pytest.raises(ShapeError, match="like the first"):
            write_dump(out, 4, lambda i: maps[i], T, K, np.arange(4))
        assert not out.exists()


def test_job_validation(tmp_path):
    src = tmp_path / "x"
    for job, match in ((ConvertJob(fmt="colmap", src=src, out=src), "one of vggt"),
                       (ConvertJob(fmt="npy", src=src, out=src, preprocess="x"), "vggt-crop"),
                       (ConvertJob(fmt="npy", src=src, out=src, resolution="x"), "original or"),
                       (ConvertJob(fmt="npy", src=src, out=src, frame_start=-1), "start >= 0")):
        with pytest.raises(ConfigError, match=match):
            run(job)
    with pytest.raises(ConfigError, match="one of vggt"):
        converter("colmap")
    assert parse_size("1242x375") == (1242, 375) and parse_size(None) is None
    with pytest.raises(ConfigError, match="WIDTHxHEIGHT"):
        parse_size("0x5")


def test_converted_dump_evaluates(tmp_path, capsys):
    """Convert, then `vlrc-eval depth` on the dump: the toolkit reads what convert wrote."""
    T, K, depth = scene()
    np.savez(tmp_path / "p.npz", depth=depth[..., None], extrinsic=world_to_camera(T)[:, :3],
             intrinsic=K)
    run(ConvertJob(fmt="vggt", src=tmp_path / "p.npz", out=tmp_path / "pred" / "seq"))
    (tmp_path / "gt" / "seq").mkdir(parents=True)
    for i in range(len(depth)):
        np.save(tmp_path / "gt" / "seq" / f"{i:06d}.npy", depth[i] * 3.0)
    code, out, err = run_cli(["depth", "--gt", tmp_path / "gt", "--pred", tmp_path / "pred",
                              "--preset", "kitti", "--crop", "none", "--format", "json"], capsys)
    assert code == 0, err
    metrics = json.loads(out)["metrics"]
    assert metrics["abs_rel"] < 1e-6 and metrics["n_frames"] == 4
