"""Property tests: every reader, fed arbitrary bytes, returns a valid result or raises an
InputError (FileFormatError, ShapeError, ...) -- never another exception."""
from __future__ import annotations

import io
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

from vlrc_eval.errors import InputError
from vlrc_eval.io.depth_files import read_depth
from vlrc_eval.io.dumps import PredictionDump
from vlrc_eval.io.kitti import read_calib
from vlrc_eval.io.results import read_result
from vlrc_eval.io.trajectories import read_kitti_poses

# Deterministic by default (the same examples every run); VLRC_FUZZ_EXAMPLES=500 hunts with
# that many random examples per property instead (docs/errors.md).
HUNT = int(os.environ.get("VLRC_FUZZ_EXAMPLES", "0") or 0)


def fuzz_settings(max_examples: int) -> settings:
    return settings(max_examples=HUNT or max_examples, deadline=None, derandomize=not HUNT,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])


SETTINGS = fuzz_settings(60)


def _npy_bytes(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def _npz_bytes(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


# bytes that look like the real formats, then damaged: truncated, flipped, or noise
def damaged(seed_bytes: bytes):
    return st.one_of(
        st.binary(max_size=300),
        st.integers(0, max(len(seed_bytes) - 1, 0)).map(lambda n: seed_bytes[:n]),
        st.tuples(st.integers(0, max(len(seed_bytes) - 1, 0)), st.integers(0, 255)).map(
            lambda t: seed_bytes[:t[0]] + bytes([t[1]]) + seed_bytes[t[0] + 1:]),
    )


def check(reader, suffix: str, data: bytes) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"f{suffix}"
        path.write_bytes(data)
        try:
            reader(path)
        except InputError:
            pass


GOOD_NPY = _npy_bytes(np.ones((4, 5), np.float32))
GOOD_NPZ = _npz_bytes(depth=np.ones((2, 4, 5), np.float32),
                      poses=np.tile(np.eye(4), (2, 1, 1)), intrinsics=np.eye(3))
GOOD_KITTI = b"1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 1 0 1 0 0 0 0 1 0\n"
GOOD_CALIB = b"P0: " + b"1 " * 12 + b"\nP2: " + b"1 " * 12 + b"\nTr: " + b"0 " * 12 + b"\n"
GOOD_RESULT = b'{"schema": "vlrc-eval/depth", "schema_version": 1, "metrics": {}}'


@SETTINGS
@given(damaged(GOOD_NPY))
def test_npy_depth(data):
    check(read_depth, ".npy", data)


@SETTINGS
@given(damaged(GOOD_NPZ))
def test_npz_depth(data):
    check(read_depth, ".npz", data)


@SETTINGS
@given(damaged(b"\x89PNG\r\n\x1a\n" + bytes(range(64))))
def test_png_depth(data):
    check(read_depth, ".png", data)


@SETTINGS
@given(damaged(np.array([202021.25], "<f4").tobytes() + np.array([2, 2], "<i4").tobytes()
               + bytes(16)))
def test_dpt_depth(data):
    check(read_depth, ".dpt", data)


@SETTINGS
@given(damaged(b"Pf\n2 2\n-1.0\n" + bytes(16)))
def test_pfm_depth(data):
    check(read_depth, ".pfm", data)


@SETTINGS
@given(damaged(GOOD_KITTI))
def test_kitti_poses(data):
    check(read_kitti_poses, ".txt", data)


@SETTINGS
@given(damaged(GOOD_CALIB))
def test_calib(data):
    check(read_calib, ".txt", data)


@SETTINGS
@given(damaged(GOOD_RESULT))
def test_result_json(data):
    check(read_result, ".json", data)


def _read_dump(path: Path):
    dump = PredictionDump.open(path)
    dump.frames
    dump.poses
    dump.intrinsics
    dump.depth(0)


@SETTINGS
@given(damaged(GOOD_NPZ))
def test_npz_dump(data):
    check(_read_dump, ".npz", data)


def test_compressed_npz_member_is_read():
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "d.npz"
        np.savez_compressed(path, depth=np.full((2, 3, 4), 7.0, np.float32),
                            poses=np.tile(np.eye(4), (2, 1, 1)), intrinsics=np.eye(3))
        dump = PredictionDump.open(path)
        assert dump.depth(1).shape == (3, 4) and float(dump.depth(1)[0, 0]) == 7.0
        assert zipfile.ZipFile(path).infolist()[0].compress_type == zipfile.ZIP_DEFLATED


def test_uncompressed_npz_member_is_memory_mapped():
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "d.npz"
        np.savez(path, depth=np.arange(24, dtype=np.float32).reshape(2, 3, 4),
                 poses=np.tile(np.eye(4), (2, 1, 1)), intrinsics=np.eye(3))
        dump = PredictionDump.open(path)
        assert isinstance(dump._depth_stack, np.memmap)
        assert dump.depth(1)[2, 3] == 23.0
        assert dump.intrinsics.shape == (2, 3, 3)
