"""``check``'s structural and dataset findings, each on a dump broken in one way."""
from __future__ import annotations

import json

import numpy as np
import pytest

from _consistency_scenes import K, street, write_kitti
from vlrc_eval.cli.main import main
from vlrc_eval.errors import ConfigError
from vlrc_eval.protocols.check import CheckConfig, CheckJob, findings_of, run, summary_table

N, HD, WD = 4, 48, 96


def _good():
    rng = np.random.default_rng(0)
    rows = np.linspace(30.0, 4.0, HD)[:, None]  # far at the top, near at the bottom
    depth = [np.repeat(rows, WD, axis=1) * rng.uniform(0.9, 1.1, (HD, WD)) for _ in range(N)]
    poses = np.tile(np.eye(4), (N, 1, 1))
    poses[:, 2, 3] = np.arange(N) * 0.8
    return depth, poses, K.copy()


def _codes(tmp_path, name, depth, poses, Kp, kitti=None, **arrays):
    path = tmp_path / name / "00.npz"
    path.parent.mkdir(parents=True)
    np.savez(path, depth=np.asarray(depth), poses=poses, intrinsics=Kp, **arrays)
    result = run(CheckJob(pred=path.parent, kitti=kitti))
    return {f.severity + ":" + f.code for f in findings_of(result)}, result


def test_good_dump_passes_without_dataset(tmp_path):
    codes, result = _codes(tmp_path, "good", *_good())
    assert {"ok:depth", "ok:poses", "ok:intrinsics", "info:conventions-depth-only"} <= codes
    assert not any(c.startswith(("error", "warning")) for c in codes), codes
    assert result.metrics["usable"] is True and result.metrics["n_errors"] == 0
    rows, _, title = summary_table(result)
    assert "usable" in title and rows[0]["sequence"] == "00"


def _rot(deg):
    a = np.deg2rad(deg)
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


@pytest.mark.parametrize("name, expected", [
    ("transposed", "error:poses-transposed"), ("sim3", "error:poses-sim3"),
    ("reflection", "error:poses-reflection"), ("shear", "error:poses-not-rotations"),
    ("bottom", "error:poses-bottom-row"), ("identity", "warning:poses-identity")])
def test_pose_findings(tmp_path, name, expected):
    depth, poses, Kp = _good()
    poses[:, :3, :3] = _rot(10)
    if name == "transposed":
        poses = np.transpose(poses, (0, 2, 1))
    elif name == "sim3":
        poses[:, :3, :3] *= 2.0
    elif name == "reflection":
        poses[:, :3, 0] *= -1
    elif name == "shear":
        poses[:, 0, 1] += 0.2
    elif name == "bottom":
        poses[:, 3, 3] = 2.0
    elif name == "identity":
        poses = np.tile(np.eye(4), (N, 1, 1))
    codes, result = _codes(tmp_path, name, depth, poses, Kp)
    assert expected in codes, codes
    assert result.metrics["usable"] is (not expected.startswith("error"))


@pytest.mark.parametrize("name, expected, fix", [
    ("normalised", "error:intrinsics-normalised", "multiply the first row of K by 96"),
    ("double", "error:intrinsics-resolution", "by 0.5"),
    ("half", "error:intrinsics-resolution", "by 2"),
    ("offcentre", "error:intrinsics-principal-point", "x = column"),
    ("layout", "error:intrinsics-layout", "[[fx, 0, cx]"),
    ("focal", "error:intrinsics-focal", "fx, fy > 0"),
    ("fov", "warning:intrinsics-fov", "pixels of the depth grid"),
    ("aspect", "warning:intrinsics-aspect", "swapped")])
def test_intrinsics_findings(tmp_path, name, expected, fix):
    depth, poses, Kp = _good()
    if name == "normalised":
        Kp = np.diag([1 / WD, 1 / HD, 1.0]) @ Kp
    elif name == "double":
        Kp[:2] = (Kp[:2] + np.array([[0, 0, 0.5], [0, 0, 0.5]])) * 2 - np.array([[0, 0, 0.5],
                                                                                 [0, 0, 0.5]])
    elif name == "half":
        Kp[:2] /= 2
    elif name == "offcentre":
        Kp[0, 2] = 5.0
    elif name == "layout":
        Kp[2, 2] = 2.0
    elif name == "focal":
        Kp[1, 1] = -Kp[1, 1]
    elif name == "fov":
        Kp[0, 0] = Kp[1, 1] = 2000.0
    elif name == "aspect":
        Kp[1, 1] = 2 * Kp[0, 0]
    codes, result = _codes(tmp_path, name, depth, poses, Kp)
    assert expected in codes, codes
    finding = next(f for f in findings_of(result) if f.code == expected.split(":")[1])
    assert fix in finding.fix


@pytest.mark.parametrize("name, expected", [
    ("empty", "error:depth-empty"), ("some-empty", "warning:depth-empty-frames"),
    ("nan", "warning:depth-nonfinite"), ("negative", "warning:depth-negative"),
    ("unit", "warning:depth-range"), ("disparity", "warning:depth-grows-downwards"),
    ("int", "warning:depth-dtype")])
def test_depth_findings(tmp_path, name, expected):
    depth, poses, Kp = _good()
    depth = np.stack(depth)
    if name == "empty":
        depth[:] = 0
    elif name == "some-empty":
        depth[1] = 0
    elif name == "nan":
        depth[:, :10] = np.nan
    elif name == "negative":
        depth[:, 0, 0] = -1.0
    elif name == "unit":
        depth = depth / depth.max()
    elif name == "disparity":
        depth = 50.0 / depth
    elif name == "int":
        depth = (depth * 256).astype(np.uint16)
    codes, result = _codes(tmp_path, name, depth, poses, Kp)
    assert expected in codes, codes
    assert result.metrics["usable"] is (not expected.startswith("error"))


def test_unreadable_and_counts(tmp_path):
    depth, poses, Kp = _good()
    path = tmp_path / "noposes" / "00.npz"
    path.parent.mkdir()
    np.savez(path, depth=np.stack(depth), intrinsics=Kp)
    result = run(CheckJob(pred=path.parent))
    found = {f.code: f for f in findings_of(result)}
    assert "unreadable-poses" in found and "camera-to-world" in found["unreadable-poses"].fix
    codes, _ = _codes(tmp_path, "count", depth, np.concatenate([poses, poses[:1]]), Kp)
    assert "error:poses-count" in codes
    result = run(CheckJob(pred=tmp_path / "absent"))
    assert [f.code for f in findings_of(result)] == ["unreadable-dump"]
    assert result.metrics["usable"] is False
    result = run(CheckJob(pred=path.parent, sequences=("07",)))
    assert [f.code for f in findings_of(result)] == ["sequence-missing"]
    folder = tmp_path / "folder" / "00"
    (folder / "depth").mkdir(parents=True)
    np.save(folder / "depth" / "000000.npy", depth[0].astype(np.float32))
    np.save(folder / "depth" / "000001.npy", depth[1][:40].astype(np.float32))
    np.save(folder / "poses.npy", poses[:2])
    np.save(folder / "intrinsics.npy", Kp)
    result = run(CheckJob(pred=folder))
    assert "depth-shape" in [f.code for f in findings_of(result)]


def test_unreadable_finding_names_its_file_once(tmp_path, capsys):
    """The reader's error is kept as parts (file, problem, fix), not re-parsed from its text:
    the table shows "FILE: problem", the verdict line names the dump once."""
    depth, poses, Kp = _good()
    path = tmp_path / "pred" / "00.npz"
    path.parent.mkdir()
    np.savez(path, depth=np.stack(depth), intrinsics=Kp)
    result = run(CheckJob(pred=path.parent))
    finding = next(f for f in findings_of(result) if f.code == "unreadable-poses")
    assert finding.where is not None and finding.where.endswith("00.npz")
    assert not finding.message.startswith(finding.where) and ". Fix:" not in finding.message
    rows, _, _ = summary_table(result)
    row = next(r for r in rows if r["code"] == "unreadable-poses")
    assert row["message"] == f"{finding.where}: {finding.message}"
    with pytest.raises(SystemExit) as exc:
        main(["check", str(path.parent), "--no-conventions", "-q"])
    err = capsys.readouterr().err
    assert exc.value.code == 1 and err.count("\n") == 1
    assert err.startswith(f"error: {path.parent}: not usable (sequence 00): {finding.where}: ")
    assert err.count("Fix: ") == 1


def test_dataset_findings(tmp_path):
    scene = street(3)
    kitti = write_kitti(tmp_path / "kitti", scene)
    depth, poses = scene.depths, scene.poses
    codes, result = _codes(tmp_path, "subset", depth[:2], poses[:2], K, kitti=kitti)
    assert "info:frames-subset" in codes and "ok:dataset" in codes and "ok:conventions" in codes
    assert result.metrics["usable"]
    codes, _ = _codes(tmp_path, "outside", depth, poses, K, kitti=kitti,
                      frames=np.array([1, 2, 3]))
    assert "error:frames-outside" in codes
    codes, _ = _codes(tmp_path, "aspect", [d[:, :60] for d in depth], poses, K, kitti=kitti)
    assert "warning:resolution-aspect" in codes
    codes, _ = _codes(tmp_path, "noseq", depth, poses, K, kitti=tmp_path)
    assert "error:unreadable-dataset" in codes


def test_config_errors():
    with pytest.raises(ConfigError, match="at least 1 pair"):
        CheckConfig(test_pairs=0).validate()
    with pytest.raises(ConfigError, match="frame gap of at least 1"):
        CheckConfig(gap=0).validate()
    with pytest.raises(ConfigError, match="relative margin in"):
        CheckConfig(margin=1.5).validate()


def test_cli(tmp_path, capsys):
    depth, poses, Kp = _good()
    for name, p in (("good", poses), ("bad", np.transpose(poses, (0, 2, 1)))):
        (tmp_path / name).mkdir()
        np.savez(tmp_path / name / "00.npz", depth=np.stack(depth), poses=p, intrinsics=Kp)
    with pytest.raises(SystemExit) as exc:
        main(["check", str(tmp_path / "good"), "-q"])
    out = capsys.readouterr().out
    assert exc.value.code == 0 and "check: usable" in out and "pass --kitti ROOT" in out
    out_json = tmp_path / "check.json"
    with pytest.raises(SystemExit) as exc:
        main(["check", str(tmp_path / "bad"), "-q", "-o", str(out_json)])
    out = capsys.readouterr().out
    assert exc.value.code == 1 and "NOT usable" in out and "transpose every 4x4 pose" in out
    assert max(len(line) for line in out.splitlines()) < 150  # long findings wrap
    data = json.loads(out_json.read_text())
    assert data["schema"] == "vlrc-eval/check" and data["metrics"]["n_errors"] >= 1
    with pytest.raises(SystemExit) as exc:
        main(["check", str(tmp_path / "good"), "--margin", "0", "-q"])
    assert exc.value.code == 1 and "relative margin" in capsys.readouterr().err
