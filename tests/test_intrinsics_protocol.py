"""``vlrc-eval intrinsics``: readers (Sintel .cam, KITTI calib, npy, text, dumps), scaling to
the GT resolution, metrics against a plain reference, exact merge, one-line errors."""
from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from vlrc_eval.cli.main import main
from vlrc_eval.errors import ConfigError, FileFormatError, ShapeError
from vlrc_eval.io.images import png_size
from vlrc_eval.io.intrinsics_files import read_intrinsics, read_sintel_cam
from vlrc_eval.metrics.intrinsics import focal_errors, rescale_intrinsics
from vlrc_eval.protocols.intrinsics.sources import list_intrinsics, read_sequence_intrinsics
from vlrc_eval.protocols.intrinsics import (IntrinsicsConfig, IntrinsicsJob, merge_results,
                                            run)


def K_of(fx, fy, cx, cy):
    return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])


def write_cam(path, K, T=None):
    T = np.eye(4)[:3] if T is None else T
    path.write_bytes(struct.pack("<f", 202021.25) + np.asarray(K, "<f8").tobytes()
                     + np.asarray(T, "<f8").tobytes())


def sintel_sequence(folder, focals):
    folder.mkdir(parents=True)
    for i, f in enumerate(focals):
        write_cam(folder / f"frame_{i + 1:04d}.cam", K_of(f, f, 511.5, 217.5))
    return folder


def cli(capsys, *args):
    with pytest.raises(SystemExit) as exc:
        main(list(map(str, args)))
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


def test_focal_errors_plain_reference():
    rng = np.random.default_rng(0)
    gt = np.stack([K_of(*v) for v in rng.uniform(300, 900, (10, 4))])
    pred = np.stack([K_of(*v) for v in rng.uniform(300, 900, (10, 4))])
    e = focal_errors(gt, pred)
    for i in range(10):
        ax, ay = abs(pred[i, 0, 0] - gt[i, 0, 0]), abs(pred[i, 1, 1] - gt[i, 1, 1])
        assert e["afe_fx_px"][i] == pytest.approx(ax)
        assert e["afe_px"][i] == pytest.approx((ax + ay) / 2)
        assert e["rfe"][i] == pytest.approx((ax / gt[i, 0, 0] + ay / gt[i, 1, 1]) / 2)
    with pytest.raises(ShapeError, match="predicted intrinsics of shape"):
        focal_errors(gt, pred[:3])


def test_rescale_follows_pixel_centre_convention():
    K = K_of(100.0, 50.0, 31.5, 15.5)  # principal point at the centre of a 64x32 grid
    out = rescale_intrinsics(K, (64, 32), (256, 128))
    np.testing.assert_allclose(out, K_of(400.0, 200.0, 127.5, 63.5))
    crop = rescale_intrinsics(K, (64, 32), (1000, 1000), crop=(10, 20, 128, 64))
    np.testing.assert_allclose(crop, K_of(200.0, 100.0, 10 + 63.5, 20 + 31.5))


def test_sintel_dump_at_half_resolution(tmp_path, capsys):
    gt = sintel_sequence(tmp_path / "camdata_left" / "alley_2", [1000.0, 1010.0, 1020.0])
    sintel_sequence(tmp_path / "camdata_left" / "market_5", [700.0, 700.0])
    K, T = read_sintel_cam(gt / "frame_0001.cam")
    assert K[0, 0] == 1000.0 and T.shape == (3, 4)
    (tmp_path / "pred").mkdir()
    # a dump whose depth grid is 512x218: K there is half the GT's (plus an error)
    np.savez(tmp_path / "pred" / "alley_2.npz", depth=np.ones((3, 218, 512), np.float32),
             intrinsics=np.stack([K_of(505.0, 505.0, 255.75, 108.75)] * 3))
    np.savez(tmp_path / "pred" / "market_5.npz", depth=np.ones((2, 218, 512), np.float32),
             intrinsics=K_of(350.0, 350.0, 255.75, 108.75))
    code, out, err = cli(capsys, "intrinsics", "--gt", tmp_path / "camdata_left", "--pred",
                         tmp_path / "pred", "--format", "json")
    data = json.loads(out)
    assert code == 0, err
    alley = data["per_sequence"]["alley_2"]
    fy_scale = 436 / 218
    ref_fx = np.mean([abs(1010 - f) for f in (1000.0, 1010.0, 1020.0)])
    ref_fy = np.mean([abs(505 * fy_scale - f) for f in (1000.0, 1010.0, 1020.0)])
    assert alley["afe_fx_px"] == pytest.approx(ref_fx)
    assert alley["afe_fy_px"] == pytest.approx(ref_fy)
    assert alley["rfe_fx"] == pytest.approx(np.mean([abs(1010 - f) / f for f in
                                                     (1000.0, 1010.0, 1020.0)]))
    assert data["per_sequence"]["market_5"]["afe_px"] == pytest.approx(0.0, abs=1e-9)
    assert data["metrics"]["afe_px"] == pytest.approx(
        (alley["afe_px"] + data["per_sequence"]["market_5"]["afe_px"]) / 2)
    assert "scaled from 512x218 to the GT's 1024x436" in \
        data["inputs"]["sequences"]["alley_2"]["scaling"]
    assert "scaled from 512x218" in err
    code, out, _ = cli(capsys, "intrinsics", "--gt", tmp_path / "camdata_left", "--pred",
                       tmp_path / "pred")
    assert code == 0 and "AFE px" in out and "mean" in out
    # shards merge exactly
    job = dict(gt=tmp_path / "camdata_left", pred=tmp_path / "pred")
    whole = run(IntrinsicsJob(**job))
    shards = [run(IntrinsicsJob(**job, shard=(i, 2))) for i in range(2)]
    merged = merge_results(shards[::-1])
    assert merged.metrics == whole.metrics and merged.per_sequence == whole.per_sequence


def test_kitti_calib_text_and_npy(tmp_path, capsys):
    seq = tmp_path / "KITTI" / "sequences" / "00"
    (seq / "image_2").mkdir(parents=True)
    P2 = np.column_stack([K_of(718.856, 718.856, 607.1928, 185.2157), [45.38, -0.1130, 3.78e-3]])
    (seq / "calib.txt").write_text(f"P0: {' '.join(['1'] * 12)}\nP2: "
                                   f"{' '.join(map(str, P2.ravel()))}\n")
    png = b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + b"IHDR" + struct.pack(">II", 1241, 376)
    (seq / "image_2" / "000000.png").write_bytes(png + b"\x00" * 20)
    assert png_size(seq / "image_2" / "000000.png") == (1241, 376)
    g = read_sequence_intrinsics(tmp_path / "KITTI" / "sequences" / "00")
    assert g.fmt == "kitti-calib" and g.size == (1241, 376) and g.K[0, 0, 0] == 718.856
    seqs, single = list_intrinsics(tmp_path / "KITTI")
    assert list(seqs) == ["00"] and not single
    (tmp_path / "p").mkdir()
    (tmp_path / "p" / "00.txt").write_text("700 710 600 180\n" * 4)
    code, _, err = cli(capsys, "intrinsics", "--gt", tmp_path / "KITTI", "--pred",
                       tmp_path / "p", "--format", "json")
    assert code == 1 and "00.txt: expected the image size the predicted K is for" in err \
        and "--pred-size" in err  # a text K has no size: never taken to be the GT's
    code, out, _ = cli(capsys, "intrinsics", "--gt", tmp_path / "KITTI", "--pred",
                       tmp_path / "p", "--pred-size", "1241x376", "--format", "json")
    data = json.loads(out)
    assert code == 0 and data["per_sequence"]["00"]["n_frames"] == 4
    assert data["per_sequence"]["00"]["afe_fx_px"] == pytest.approx(18.856)
    assert "same resolution" in data["inputs"]["sequences"]["00"]["scaling"]
    np.save(tmp_path / "k.npy", K_of(700, 700, 600, 180))
    code, out, _ = cli(capsys, "intrinsics", "--gt", seq / "calib.txt", "--pred",
                       tmp_path / "k.npy", "--pred-size", "620x188", "--format", "json")
    data = json.loads(out)
    assert data["per_sequence"]["00"]["afe_fx_px"] == pytest.approx(abs(700 * 1241 / 620
                                                                      - 718.856))


def test_one_line_errors(tmp_path, capsys):
    bad = tmp_path / "bad.cam"
    bad.write_bytes(struct.pack("<f", 1.0) + b"\x00" * 168)
    with pytest.raises(FileFormatError, match="Sintel tag"):
        read_sintel_cam(bad)
    (tmp_path / "short.cam").write_bytes(b"\x00" * 10)
    with pytest.raises(FileFormatError, match="172 bytes"):
        read_sintel_cam(tmp_path / "short.cam")
    (tmp_path / "neg.txt").write_text("-5 700 600 180\n")
    with pytest.raises(ShapeError, match="positive focal lengths"):
        read_intrinsics(tmp_path / "neg.txt")
    (tmp_path / "three.txt").write_text("700 700 600\n")
    with pytest.raises(FileFormatError, match="4 or 9 values"):
        read_intrinsics(tmp_path / "three.txt")
    np.save(tmp_path / "nan.npy", np.full((3, 3), np.nan))
    with pytest.raises(ShapeError, match="finite values"):
        read_intrinsics(tmp_path / "nan.npy")
    np.save(tmp_path / "shape.npy", np.zeros((4, 4)))
    with pytest.raises(ShapeError, match=r"\(3, 3\) or \(N, 3, 3\)"):
        read_intrinsics(tmp_path / "shape.npy")
    gt = sintel_sequence(tmp_path / "s", [1000.0, 1000.0, 1000.0])
    (tmp_path / "two.txt").write_text("1000 1000 511 217\n" * 2)
    code, _, err = cli(capsys, "intrinsics", "--gt", gt, "--pred", tmp_path / "two.txt",
                       "--pred-size", "1024x436")
    assert code == 1 and err.count("\n") == 1 and "one K per ground-truth frame (3)" in err
    np.savez(tmp_path / "d.npz", depth=np.ones((1, 10, 20), np.float32),
             intrinsics=K_of(10, 10, 10, 5))
    (tmp_path / "g.txt").write_text("700 700 600 180\n")
    with pytest.raises(ConfigError, match="--gt-size"):
        run(IntrinsicsJob(gt=tmp_path / "g.txt", pred=tmp_path / "d.npz"))
    np.savez(tmp_path / "far.npz", depth=np.ones((1, 10, 20), np.float32),
             intrinsics=K_of(10, 10, 10, 5), frames=np.array([7]))
    with pytest.raises(FileFormatError, match="found frame 7"):
        run(IntrinsicsJob(gt=gt, pred=tmp_path / "far.npz"))
    with pytest.raises(ConfigError, match="WxH"):
        run(IntrinsicsJob(gt=gt, pred=tmp_path / "far.npz",
                          config=IntrinsicsConfig(gt_size=(0, 5))))
    with pytest.raises(FileFormatError, match=r"ground-truth sequence \(a\), found none for a"):
        (tmp_path / "gts").mkdir()
        (tmp_path / "preds").mkdir()
        (tmp_path / "gts" / "a.txt").write_text("1 1 1 1\n")
        (tmp_path / "preds" / "far.txt").write_text("1 1 1 1\n")
        run(IntrinsicsJob(gt=tmp_path / "gts", pred=tmp_path / "preds"))
    code, _, err = cli(capsys, "intrinsics", "--gt", gt, "--pred", tmp_path / "two.txt",
                       "--gt-size", "big")
    # the size is read where the Job is built (CLI and API alike): one error line, exit 1
    assert code == 1 and err.count("\n") == 1 and "--gt-size big: expected WIDTHxHEIGHT" in err


def test_more_exceptions(tmp_path):
    (tmp_path / "b.txt").write_bytes(b"\xff\xfe\x00\x01")
    with pytest.raises(FileFormatError, match="unreadable or binary"):
        read_intrinsics(tmp_path / "b.txt")
    with pytest.raises(FileFormatError, match="no such path"):
        read_intrinsics(tmp_path / "none.txt")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileFormatError, match="Sintel .cam files"):
        read_intrinsics(tmp_path / "empty", "sintel")
    (tmp_path / "j.npy").write_bytes(b"junk")
    with pytest.raises(FileFormatError, match="unreadable"):
        read_intrinsics(tmp_path / "j.npy")
    np.save(tmp_path / "s.npy", np.array(["a"] * 9).reshape(3, 3))
    with pytest.raises(ShapeError, match="numeric K"):
        read_intrinsics(tmp_path / "s.npy")
    (tmp_path / "k.txt").write_text("1 1 1 1\n")
    with pytest.raises(ConfigError, match="one of sintel"):
        read_intrinsics(tmp_path / "k.txt", "exr")
    with pytest.raises(FileFormatError, match="no such path"):
        list_intrinsics(tmp_path / "nope")
    (tmp_path / "dup").mkdir()
    (tmp_path / "dup" / "a.txt").write_text("1 1 1 1\n")
    np.save(tmp_path / "dup" / "a.npy", np.eye(3))
    with pytest.raises(FileFormatError, match="one intrinsics file per sequence"):
        list_intrinsics(tmp_path / "dup")
    (tmp_path / "none").mkdir()
    (tmp_path / "none" / "x.png").write_bytes(b"")
    with pytest.raises(FileFormatError, match="found none"):
        list_intrinsics(tmp_path / "none")
    with pytest.raises(ConfigError, match="one of P0, P1, P2, P3"):
        run(IntrinsicsJob(gt=tmp_path / "k.txt", pred=tmp_path / "k.txt",
                          config=IntrinsicsConfig(camera="P9")))
    (tmp_path / "cropdump").mkdir()
    (tmp_path / "cropdump" / "intrinsics.txt").write_text("10 10 5 5\n")
    (tmp_path / "cropdump" / "poses.txt").write_text(" ".join(map(str, np.eye(4)[:3].ravel()))
                                                    + "\n")
    (tmp_path / "cropdump" / "meta.json").write_text('{"crop": [0, 0, 100, 50]}')
    with pytest.raises(ConfigError, match="--pred-size"):
        run(IntrinsicsJob(gt=tmp_path / "k.txt", pred=tmp_path / "cropdump"))
