"""Reproducible results: the same inputs give byte-identical JSON (metrics, per_sequence,
per_class, state, inputs) across runs, across ``--shard`` counts after ``merge``, and across
thread counts (``VLRC_EVAL_THREADS``, which also sets the OpenMP / BLAS / OpenCV counts), for
kitti-seg, depth, pose and consistency; and every result records the toolkit version, the
preset, the model's sha256 and the sha256 of its input lists (docs/reproducibility.md)."""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import vlrc_eval
from _consistency_scenes import conv_feature_model, street as consistency_street
from _consistency_scenes import write_dump, write_kitti
from _depth_data import make_frames, write_npy
from _long_scene import compared_parts, write_street
from test_alignment import random_trajectory
from test_trajectory_io import write_tum
from vlrc_eval._threads import NATIVE_ENVS
from vlrc_eval.cli.main import main


def run_subprocess(args, threads: int, hashseed: int) -> dict:
    """The command's JSON from a fresh interpreter with ``VLRC_EVAL_THREADS=threads`` (and no
    OMP / BLAS variables of our own, so the knob sets them) and its own hash seed."""
    env = {k: v for k, v in os.environ.items() if k not in NATIVE_ENVS}
    env.update(VLRC_EVAL_THREADS=str(threads), PYTHONHASHSEED=str(hashseed))
    done = subprocess.run([sys.executable, "-m", "vlrc_eval", *map(str, args), "--format",
                           "json", "-q"], capture_output=True, text=True, env=env, timeout=180)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def run_here(args, capsys) -> dict:
    with pytest.raises(SystemExit) as exc:
        main([*map(str, args), "--format", "json"])
    out = capsys.readouterr()
    assert exc.value.code == 0, out.err
    return json.loads(out.out)


def run_sharded(args, n: int, tmp_path, capsys) -> tuple[dict, list[dict]]:
    """(merge of the n shards, the shards), shards run in this process, merged by the CLI."""
    paths, shards = [], []
    for i in range(n):
        path = tmp_path / f"shard-{i}-of-{n}.json"
        shards.append(run_here([*args, "--shard", f"{i}/{n}", "-o", path, "-q"], capsys))
        paths.append(path)
    return run_here(["merge", *paths[::-1]], capsys), shards  # (order does not matter)


def same_numbers(a: dict, b: dict) -> None:
    """metrics, per_sequence, per_class, state byte for byte; inputs and config (but shard)."""
    assert compared_parts(a) == compared_parts(b)
    assert json.dumps(a["inputs"], sort_keys=True) == json.dumps(b["inputs"], sort_keys=True)
    strip = ({k: v for k, v in r["config"].items() if k != "shard"} for r in (a, b))
    assert json.dumps(next(strip), sort_keys=True) == json.dumps(next(strip), sort_keys=True)


def check_reproducible(args, tmp_path, capsys, shard_counts=(2, 3), fresh=None) -> dict:
    """One command: thread counts 1 and 4 in fresh interpreters, a second run here, and each
    shard count merged, all byte-identical. ``fresh(tag)`` gives extra args per run (a cache
    of its own, so the model really runs under each thread count)."""
    extra = fresh or (lambda tag: [])
    one = run_subprocess([*args, *extra("t1")], threads=1, hashseed=1)
    four = run_subprocess([*args, *extra("t4")], threads=4, hashseed=2)
    same_numbers(one, four)
    again = run_here([*args, *extra("t1"), "-q"], capsys)
    same_numbers(one, again)
    for n in shard_counts:
        merged, shards = run_sharded([*args, *extra(f"s{n}")], n, tmp_path, capsys)
        assert merged["config"]["shard"] == "merged"
        same_numbers(one, merged)
        for shard in shards:  # every shard records the whole evaluation's input lists
            assert lists_of(shard) == lists_of(one) != {}
    return one


def lists_of(result: dict) -> dict:
    """The input-list records of a result (``<name>_sha256``, ``n_<name>``) but the model's."""
    return {k: v for k, v in result["inputs"].items() if k != "model_sha256" and (
        k.endswith("_sha256") or (k.startswith("n_") and f"{k[2:]}_sha256" in result["inputs"]))}


def digest(items) -> str:
    """Independent: sha256 of the sorted list, one item a line."""
    return hashlib.sha256("\n".join(sorted(items)).encode("utf-8")).hexdigest()


def file_sha256(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def check_recorded(result: dict, preset, sequences, frames=None, model=None) -> None:
    assert result["vlrc_eval_version"] == vlrc_eval.__version__
    # the preset where the command has presets; the others have none (config is the protocol)
    assert result["config"].get("preset", "no presets") == preset
    inputs = result["inputs"]
    assert inputs["sequences_sha256"] == digest(sequences)
    assert inputs["n_sequences"] == len(sequences)
    if frames is not None:
        assert inputs["frames_sha256"] == digest(frames)
        assert inputs["n_frames"] == len(frames)
    if model is not None:
        assert inputs["model_sha256"] == file_sha256(model)


# --- kitti-seg -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def seg_street(tmp_path_factory):
    # 96x320 gives about 10k LiDAR points a frame: the lifting splits them over 2 threads
    return write_street(tmp_path_factory.mktemp("seg"), 16, (96, 320), noise=0.5)


def test_kitti_seg(seg_street, tmp_path, capsys):
    s = seg_street
    args = ["kitti-seg", "--kitti", s.kitti, "--pred", s.pred, "--model", s.model,
            "--labels", s.labels, "--window", "6"]
    one = check_reproducible(args, tmp_path, capsys,
                             fresh=lambda tag: ["--cache", tmp_path / f"cache-{tag}"])
    assert 0 < one["metrics"]["miou"] < 1  # noisy depth: the numbers depend on every frame
    check_recorded(one, "no presets", ["00"], [f"00/{i:06d}" for i in range(s.n)], s.model)
    assert one["inputs"]["labeler_sha256"] is None


# --- depth -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def depth_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("depth")
    gts, preds = make_frames(n=12, seed=3)
    return write_npy(root / "gt", gts), write_npy(root / "pred", preds)


def test_depth(depth_data, tmp_path, capsys):
    gt, pred = depth_data
    one = check_reproducible(["depth", "--gt", gt, "--pred", pred], tmp_path, capsys)
    keys = [p.stem for p in sorted(gt.glob("*.npy"))]
    seq = next(iter(one["per_sequence"]))
    check_recorded(one, "kitti", [seq], [f"{seq}/{k}" for k in keys])


# --- pose ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pose_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("pose")
    rng = np.random.default_rng(0)
    for side in ("gt", "pred"):
        (root / side).mkdir()
    for k in range(4):
        T = random_trajectory(rng, 40 + 7 * k)
        E = T.copy()
        E[:, :3, 3] = 1.7 * E[:, :3, 3] + rng.normal(scale=0.05, size=(len(T), 3))
        write_tum(root / "gt" / f"s{k}.txt", np.arange(len(T)) * 0.1, T)
        write_tum(root / "pred" / f"s{k}.txt", np.arange(len(T)) * 0.1 + 0.002, E)
    return root / "gt", root / "pred"


def test_pose(pose_data, tmp_path, capsys):
    gt, pred = pose_data
    one = check_reproducible(["pose", "--gt", gt, "--pred", pred, "--preset", "monst3r"],
                             tmp_path, capsys, shard_counts=(2, 4))
    check_recorded(one, "monst3r", [f"s{k}" for k in range(4)])


# --- consistency -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def consistency_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("consistency")
    scene = consistency_street(6)
    write_kitti(root / "kitti", scene)
    rng = np.random.default_rng(0)
    poses = scene.poses.copy()
    poses[1:, :3, 3] += rng.normal(0, 0.1, (5, 3))
    write_dump(root / "pred" / "00.npz", scene.depths, poses)
    return root, conv_feature_model(root / "feat.onnx")


def test_consistency(consistency_data, tmp_path, capsys):
    root, model = consistency_data
    args = ["consistency", "--kitti", root / "kitti", "--pred", root / "pred", "--model", model,
            "--photometric", "--window", "3"]
    one = check_reproducible(args, tmp_path, capsys,
                             fresh=lambda tag: ["--cache", tmp_path / f"cache-{tag}"])
    check_recorded(one, "no presets", ["00"], [f"00/{i:06d}" for i in range(6)], model)


# --- what the other commands record --------------------------------------------------------
def test_intrinsics_records_its_inputs(tmp_path, capsys):
    rng = np.random.default_rng(0)
    for side in ("gt", "pred"):
        (tmp_path / side).mkdir()
    for name in ("b", "a"):
        K = np.tile(np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]), (5, 1, 1))
        np.save(tmp_path / "gt" / f"{name}.npy", K)
        K[:, 0, 0] += rng.normal(0, 5, 5)
        np.save(tmp_path / "pred" / f"{name}.npy", K)
    args = ["intrinsics", "--gt", tmp_path / "gt", "--pred", tmp_path / "pred",
            "--pred-size", "640x480", "--gt-size", "640x480"]
    one = run_here([*args, "-q"], capsys)
    check_recorded(one, "no presets", ["a", "b"])
    merged, _ = run_sharded(args, 2, tmp_path, capsys)
    same_numbers(one, merged)


@pytest.fixture(scope="module")
def synth_street(tmp_path_factory):
    from vlrc_eval.protocols.synth import SynthConfig
    from vlrc_eval.protocols.synth import SynthJob
    from vlrc_eval.protocols.synth import run as synth

    root = tmp_path_factory.mktemp("synth")
    synth(SynthJob(root, SynthConfig(frames=4, width=160, height=48, lidar_azimuth=32)))
    return root


def test_query_records_its_inputs(synth_street, tmp_path, capsys):
    root = synth_street
    model = root / "models" / "synth_clip.onnx"
    result = run_here(["query", "--kitti", root, "--sequences", "00", "--pred", root / "gt",
                       "--model", model, "--text-embeddings",
                       root / "models" / "synth_clip_text.npz", "--text", "car",
                       "--frames", "1:3", "--cache", tmp_path / "cache", "--out-dir",
                       tmp_path / "q", "--no-pictures", "-q"], capsys)
    check_recorded(result, "no presets", ["00"], ["00/000001", "00/000002"], model)


def test_check_records_its_inputs(synth_street, tmp_path, capsys):
    root = synth_street
    model = root / "models" / "synth_clip.onnx"
    with pytest.raises(SystemExit):
        main(["check", str(root / "gt"), "--kitti", str(root), "--model", str(model),
              "--cache", str(tmp_path / "cache"), "--format", "json", "-q"])
    result = json.loads(capsys.readouterr().out)
    check_recorded(result, "no presets", ["00"], model=model)


# --- the knob reaches every threaded path -----------------------------------------------------
def test_one_knob_sets_every_thread_count(seg_street, monkeypatch):
    from vlrc_eval.io.prefetch import default_workers
    from vlrc_eval.models.onnx_model import DenseModel
    from vlrc_eval.kernels.threaded import thread_count

    monkeypatch.setenv("VLRC_EVAL_THREADS", "3")
    assert thread_count() == 3 and default_workers() == 3
    options = DenseModel.open(seg_street.model, "cpu").session.get_session_options()
    assert options.intra_op_num_threads == 3 and options.inter_op_num_threads == 1
    for bad in ("0", "four", ""):  # not a positive integer: the defaults
        monkeypatch.setenv("VLRC_EVAL_THREADS", bad)
        assert thread_count() == max(1, min(os.cpu_count() or 1, 8))
        assert default_workers() == max(1, min(4, os.cpu_count() or 1))
    env = {k: v for k, v in os.environ.items() if k not in NATIVE_ENVS}
    env.update(VLRC_EVAL_THREADS="3", OPENBLAS_NUM_THREADS="2")
    code = ("import os, vlrc_eval; import numpy, cv2; print(' '.join(os.environ[k] for k in "
            f"{NATIVE_ENVS!r}), cv2.getNumThreads())")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=60)
    assert done.returncode == 0, done.stderr
    values = done.stdout.split()
    # every native variable set from the knob, but the one set by hand; OpenCV's pool follows
    assert values[:-1] == ["3" if k != "OPENBLAS_NUM_THREADS" else "2" for k in NATIVE_ENVS]
    assert values[-1] == "3"
    # without the knob: numpy's BLAS gets one thread (the toolkit's own threads do the parallel
    # work), a BLAS variable set by hand wins, the other libraries keep their defaults
    env = {k: v for k, v in os.environ.items()
           if k not in NATIVE_ENVS and k != "VLRC_EVAL_THREADS"}
    code = ("import os, vlrc_eval; print(' '.join(os.environ.get(k, '-') for k in "
            f"{NATIVE_ENVS!r}))")
    for extra, want in (({}, "- 1 1 - -"), ({"MKL_NUM_THREADS": "5"}, "- 1 5 - -")):
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              env={**env, **extra}, timeout=60)
        assert done.returncode == 0 and done.stdout.split() == want.split(), done.stderr
