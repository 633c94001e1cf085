"""Every numpy file read of the package holds ``_threads.NUMPY_FILE_LOCK``.

numpy parses ``.npy`` headers with ``ast.literal_eval``; CPython 3.11's AST constructor keeps
its recursion depth in interpreter-wide state, so two threads parsing at once (the per-frame
prefetch) can fail with ``SystemError: AST constructor recursion depth mismatch`` (CPython
gh-106905), reported as an unreadable file. The lock makes those reads one at a time.
"""
import ast
import threading
from pathlib import Path

import numpy as np

from vlrc_eval import _threads
from vlrc_eval.io.npz_members import load_member, load_npy
from vlrc_eval.io.prefetch import ordered_map

PKG = Path(__file__).resolve().parents[1] / "vlrc_eval"
READS = {"load", "read_array", "read_magic", "read_array_header_1_0", "read_array_header_2_0"}


def _is_numpy_read(call: ast.Call) -> bool:
    f = call.func
    if not isinstance(f, ast.Attribute) or f.attr not in READS:
        return False
    base = f.value
    if f.attr == "load":  # np.load
        return isinstance(base, ast.Name) and base.id in ("np", "numpy")
    return isinstance(base, ast.Attribute) and base.attr == "format"  # np.lib.format.*


def _unlocked_reads(tree: ast.AST) -> list[int]:
    found = []

    def visit(node, locked):
        if isinstance(node, (ast.With, ast.AsyncWith)):
            holds = any("NUMPY_FILE_LOCK" in ast.unparse(item.context_expr) for item in node.items)
            for item in node.items:
                visit(item.context_expr, locked or holds)
            for child in node.body:
                visit(child, locked or holds)
            return
        if isinstance(node, ast.Call) and _is_numpy_read(node) and not locked:
            found.append(node.lineno)
        for child in ast.iter_child_nodes(node):
            visit(child, locked)

    visit(tree, False)
    return found


def test_every_numpy_read_holds_the_lock():
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        bad += [f"{path.relative_to(PKG)}:{line}" for line in _unlocked_reads(ast.parse(path.read_text()))]
    assert not bad, f"np.load / np.lib.format reads outside NUMPY_FILE_LOCK: {bad}"


def test_checker_sees_an_unlocked_read():
    tree = ast.parse("import numpy as np\nwith open('x') as h:\n    np.load(h)\n"
                     "with NUMPY_FILE_LOCK, np.load('y') as d:\n    d['a']\n")
    assert _unlocked_reads(tree) == [3]


def test_reads_hold_the_lock(tmp_path, monkeypatch):
    """The readers really take the lock: while another thread holds it, a read waits."""
    np.save(tmp_path / "a.npy", np.arange(6, dtype=np.float32).reshape(2, 3))
    np.savez(tmp_path / "b.npz", depth=np.ones((2, 2), np.float32))
    done = []
    with _threads.NUMPY_FILE_LOCK:
        t = threading.Thread(target=lambda: done.append(
            (load_npy(tmp_path / "a.npy", "x").sum(), load_member(tmp_path / "b.npz", "depth").sum())))
        t.start()
        t.join(0.3)
        assert not done, "a read went ahead while the lock was held"
    t.join(5)
    assert done == [(15.0, 4.0)]


def test_threaded_reads_equal_serial(tmp_path):
    rng = np.random.default_rng(0)
    paths = []
    for i in range(40):
        paths.append(tmp_path / f"{i:06d}.npy")
        np.save(paths[-1], rng.random((8, 9), dtype=np.float32))
    serial = [np.asarray(load_npy(p, "x", mmap=True)).copy() for p in paths]
    threaded = list(ordered_map(lambda p: np.asarray(load_npy(p, "x", mmap=True)).copy(), paths,
                                workers=4))
    assert all(np.array_equal(a, b) for a, b in zip(serial, threaded))
