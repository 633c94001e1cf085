"""Write a Converted sequence as a docs/design.md section 2 dump: a folder or one ``.npz``.

Folder: ``depth/<frame:06d>.npy`` (float32), ``poses.npy`` (N, 4, 4) float64 T_world_cam,
``intrinsics.npy`` (N, 3, 3) float64, ``frames.txt``, and ``meta.json`` when the depth stays
on the model's grid with a known crop/resize. ``.npz``: the same arrays as members ``depth``
(N, H, W), ``poses``, ``intrinsics``, ``frames`` and ``meta`` (a JSON string), stored
uncompressed so that readers memory-map them.

Frames are written one at a time (an npz member is streamed), so a long sequence never has
to fit in memory; the dump appears atomically (a folder is built beside the target and renamed
onto it; an npz goes through io/atomic.py).
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Callable

import numpy as np

from ...errors import FileFormatError, ShapeError
from ..atomic import atomic_path


def _check_map(depth: np.ndarray, shape: tuple[int, int], i: int) -> np.ndarray:
    depth = np.asarray(depth, dtype=np.float32)
    if depth.shape != shape:
        raise ShapeError(where=f"frame entry {i}", expected=f"a depth map of {shape[1]}x"
                         f"{shape[0]} like the first", found=f"{depth.shape[1]}x{depth.shape[0]}",
                         fix="convert frames of one resolution together")
    return depth


# what a dump folder written by write_dump holds (docs/design.md section 2): --overwrite
# replaces a folder holding only these, never anything else
DUMP_ENTRIES = ("depth", "poses.npy", "poses.txt", "intrinsics.npy", "intrinsics.txt",
                "frames.txt", "meta.json")


def _prepare_target(out: Path, overwrite: bool, src: Path | None = None) -> None:
    if out.exists() and not overwrite:
        raise FileFormatError(where=out, expected="a new output path", found="it exists",
                              fix="pass --overwrite to replace this dump, or another OUT")
    if out.exists() and out.is_dir() != (out.suffix != ".npz"):
        raise FileFormatError(where=out, expected="a folder (or a .npz file) as OUT",
                              found="the other kind already there", fix="pick another OUT")
    if src is not None:
        o, s = out.resolve(), Path(src).resolve()
        if o == s or o in s.parents:
            raise FileFormatError(where=out, expected="an OUT apart from SRC",
                                  found=f"OUT {'is' if o == s else 'contains'} SRC {src}",
                                  fix="write the dump to another path (e.g. PRED/<seq>)")
    if out.exists() and out.is_dir():
        other = sorted(p.name for p in out.iterdir() if p.name not in DUMP_ENTRIES)
        if other:
            raise FileFormatError(where=out, expected="a dump folder to overwrite (depth/, "
                                  "poses, intrinsics, frames.txt, meta.json)",
                                  found=f"other entries: {', '.join(other[:4])}"
                                  f"{' ...' if len(other) > 4 else ''}",
                                  fix="OUT is one sequence's dump: pass PRED/<seq> (--overwrite "
                                  "replaces only that dump), or move those files away")


def write_dump(out: str | Path, n: int, depth: Callable[[int], np.ndarray],
               poses: np.ndarray, intrinsics: np.ndarray, frames: np.ndarray,
               meta: dict | None = None, overwrite: bool = False,
               src: str | Path | None = None) -> Path:
    """Write the dump; ``out`` ending in ``.npz`` gives one archive, else a folder.

    depth: i -> (H, W) float32 z-depth of entry i (all of one size).
    poses: T_world_cam (N, 4, 4) float64. intrinsics: (N, 3, 3) float64, pixels of the depth
    grid. frames: (N,) int64. meta: docs/design.md section 2 meta.json content or None.
    src: what the dump is converted from: an ``out`` that is or holds it is refused, and
    ``overwrite`` replaces only a folder holding nothing but a dump's entries.
    """
    out = Path(out)
    _prepare_target(out, overwrite, src)
    if out.suffix == ".npz":
        _write_npz(out, n, depth, poses, intrinsics, frames, meta)
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        (tmp / "depth").mkdir()
        shape = None
        for i in range(n):
            d = np.asarray(depth(i), dtype=np.float32)
            shape = shape or d.shape
            np.save(tmp / "depth" / f"{int(frames[i]):06d}.npy", _check_map(d, shape, i))
        np.save(tmp / "poses.npy", np.asarray(poses, dtype=np.float64))
        np.save(tmp / "intrinsics.npy", np.asarray(intrinsics, dtype=np.float64))
        (tmp / "frames.txt").write_text("".join(f"{int(f)}\n" for f in frames))
        if meta:
            (tmp / "meta.json").write_text(json.dumps(meta, sort_keys=True) + "\n")
        if out.exists():
            old = out.with_name(f".{out.name}.old-{os.getpid()}")
            os.replace(out, old)
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _write_npz(out: Path, n: int, depth, poses, intrinsics, frames, meta) -> None:
    first = np.asarray(depth(0), dtype=np.float32)
    shape = first.shape
    with atomic_path(out) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
            with zf.open("depth.npy", "w", force_zip64=True) as handle:
                np.lib.format.write_array_header_2_0(
                    handle, {"descr": np.lib.format.dtype_to_descr(np.dtype("<f4")),
                             "fortran_order": False, "shape": (n,) + shape})
                for i in range(n):
                    d = first if i == 0 else _check_map(depth(i), shape, i)
                    handle.write(np.ascontiguousarray(d, dtype="<f4").tobytes())
            for key, array in (("poses", np.asarray(poses, dtype=np.float64)),
                               ("intrinsics", np.asarray(intrinsics, dtype=np.float64)),
                               ("frames", np.asarray(frames, dtype=np.int64)),
                               ("meta", np.array(json.dumps(meta or {}, sort_keys=True)))):
                with zf.open(f"{key}.npy", "w", force_zip64=True) as handle:
                    np.lib.format.write_array(handle, array, allow_pickle=False)

