"""An interrupted run (SIGINT or SIGTERM mid-sequence) leaves no partial output behind."""
from __future__ import annotations

import ast
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from _depth_data import write_npy
from _long_scene import (check_cache_intact, compared_parts, distinct_images, kitti_seg_args,
                         write_street)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_killed_depth_run_leaves_nothing(tmp_path, sig):
    rng = np.random.default_rng(0)
    frames = [rng.uniform(1, 50, (375, 1242)).astype(np.float32) for _ in range(4)]
    gt = write_npy(tmp_path / "gt", frames * 60)  # 240 frames: a couple of seconds of work
    pred = write_npy(tmp_path / "pred", frames * 60)
    out = tmp_path / "res" / "depth.json"
    out.parent.mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "vlrc_eval", "depth", "--gt", str(gt),
                             "--pred", str(pred), "--save-vis", str(tmp_path / "vis"),
                             "--vis-frames", "all", "-o", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not any((tmp_path / "vis").rglob("*.png")):
        time.sleep(0.05)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert list(out.parent.iterdir()) == []
    leftovers = [p for p in (tmp_path / "vis").rglob("*") if ".tmp" in p.name]
    assert leftovers == []


# --- kitti-seg: killed mid-sequence, then resumed from the cache -----------------------------
KITTI_SEG_FRAMES = 90  # about a second of work on one core: the kill lands mid-way
HW = (64, 224)


@pytest.fixture(scope="module")
def street(tmp_path_factory):
    return write_street(tmp_path_factory.mktemp("street"), KITTI_SEG_FRAMES, HW)


@pytest.mark.parametrize("sig,labeler", [(signal.SIGINT, False), (signal.SIGTERM, True)],
                         ids=["SIGINT-labels-folder", "SIGTERM-labeler"])
def test_killed_kitti_seg_run_resumes_from_the_cache(street, tmp_path, sig, labeler):
    whole_cache = tmp_path / "cache-whole"
    done = subprocess.run(kitti_seg_args(street, whole_cache, labeler=labeler),
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    whole = json.loads(done.stdout)
    whole_entries, whole_labels = check_cache_intact(whole_cache, street.hw)
    assert whole_labels == (distinct_images(street.kitti) if labeler else 0)

    cache, out = tmp_path / "cache", tmp_path / "res" / "seg.json"
    out.parent.mkdir()
    proc = subprocess.Popen(kitti_seg_args(street, cache, out, labeler), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and proc.poll() is None and \
            len(list((cache / "outputs").rglob("*.vlrc"))) < 10:
        time.sleep(0.01)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err  # (0 would mean the run ended before the signal)
    assert "interrupted" in err and "Traceback" not in err
    assert list(out.parent.iterdir()) == []  # no result, no temporary file
    entries, labels = check_cache_intact(cache, street.hw)
    print(f"killed with {entries} of {whole_entries} entries, {labels} label entries")
    assert 10 <= entries < whole_entries  # killed mid-way, and what is there is whole

    rerun = subprocess.run(kitti_seg_args(street, cache, out, labeler), capture_output=True,
                           text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    result = json.loads(out.read_text())
    assert json.loads(rerun.stdout) == result
    assert result["stats"]["cache_hits"] >= entries
    # the rerun runs the dense model and the labeler only for the entries (logits, labels)
    # the killed run did not cache
    assert result["stats"]["model_runs"] <= whole_entries - entries
    assert result["stats"]["model_runs"] < whole["stats"]["model_runs"]
    if not labeler:  # (with the labeler, model_runs counts both networks)
        assert result["stats"]["model_runs"] < result["stats"]["n_frames"] == KITTI_SEG_FRAMES
    assert compared_parts(result) == compared_parts(whole)
    assert check_cache_intact(cache, street.hw) == (whole_entries, whole_labels)


# --- every writer goes through io/atomic ------------------------------------------------------
WRITE_CALLS = {"save", "savez", "savez_compressed", "imwrite", "savefig", "tofile",
               "write_point_cloud", "write_triangle_mesh", "write_image"}


def _temporary_names(tree) -> set[str]:
    """Names bound to a temporary path: ``with atomic_path(...) as N`` and ``N = ...mkdtemp``."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.withitem) and isinstance(node.optional_vars, ast.Name) and \
                "atomic_path" in ast.unparse(node.context_expr):
            names.add(node.optional_vars.id)
        if isinstance(node, ast.Assign) and "mkdtemp(" in ast.unparse(node.value):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
    return names


def _root(node):
    while isinstance(node, (ast.BinOp, ast.Attribute, ast.Call, ast.Subscript)):
        if isinstance(node, ast.Call):
            if not (isinstance(node.func, ast.Name) and node.func.id in ("str", "Path")
                    and node.args):
                return None
            node = node.args[0]
        else:
            node = node.left if isinstance(node, ast.BinOp) else node.value
    return node.id if isinstance(node, ast.Name) else None


def unsafe_writes(path) -> list[str]:
    """File writes in a module that do not land on a temporary path of io/atomic."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    temporary = _temporary_names(tree)
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        func, target = node.func, None
        if isinstance(func, ast.Attribute) and func.attr in ("write_text", "write_bytes"):
            target = func.value  # pathlib's (the io.atomic functions are plain names)
        elif isinstance(func, ast.Attribute) and func.attr in WRITE_CALLS:
            target = func.value if func.attr == "tofile" else (node.args or [None])[0]
        elif isinstance(func, ast.Name) and func.id == "open" and len(node.args) > 1 and \
                isinstance(node.args[1], ast.Constant) and set("wax+") & set(node.args[1].value):
            target = node.args[0]
        else:
            continue
        if _root(target) not in temporary:
            found.append(f"{path}:{node.lineno}: {ast.unparse(node)[:70]}")
    return found


def test_every_writer_is_atomic(tmp_path):
    import vlrc_eval

    package = Path(vlrc_eval.__file__).parent
    found = [w for p in sorted(package.rglob("*.py")) if p.name != "atomic.py"
             for w in unsafe_writes(p)]
    assert found == []  # write through io.atomic (atomic_path, write_text, write_bytes)
    probe = tmp_path / "probe.py"  # the guard itself finds plain writes
    probe.write_text("def f(p, a):\n    np.save(p, a)\n    with atomic_path(p) as tmp:\n"
                     "        np.save(tmp, a)\n    Path(p).write_text('x')\n"
                     "    with open(p / 'x', 'wb') as h:\n        h.write(b'')\n")
    assert [w.split(": ", 1)[1] for w in unsafe_writes(probe)] == [
        "np.save(p, a)", "Path(p).write_text('x')", "open(p / 'x', 'wb')"]
