"""Depth inputs of ``vlrc-eval depth``: folders of per-frame files, ``.npz`` stacks,
prediction dumps, or folders of sequences of these.

A path resolves to sequences of frames:
- an ``.npz`` with ``depth`` (N, H, W) (a prediction dump, or GT stacked the same way) or an
  ``.npy`` (N, H, W): one sequence named after the file, frames from ``frames`` or 0..N-1;
- a folder with ``depth/`` (a dump folder) or with depth files: one sequence, frames named by
  file stem;
- a folder of such folders / ``.npz`` files: one sequence each, matched by name.
Frame keys are ints when the stem is all digits ("000042" -> 42), else the stem.
"""
from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Union

import numpy as np

from ..errors import FileFormatError
from .depth_files import DEPTH_SUFFIXES, read_depth
from .dumps import PredictionDump
from .npz_members import load_npy, npz_keys

FrameKey = Union[int, str]


def frame_key(stem: str) -> FrameKey:
    return int(stem) if stem.isdigit() else stem


def sort_key(key: FrameKey) -> tuple:
    """Natural order: numbers by value, then names with their digit runs compared as numbers."""
    if isinstance(key, int):
        return (0, key, "")
    parts = re.split(r"(\d+)", key)
    return (1, 0, tuple((int(p) if p.isdigit() else p) for p in parts if p))


@dataclass
class DepthSequence:
    """One sequence of depth maps. load(key) -> (H, W) float32 in the file's unit.

    dump: the prediction dump it was read from (its meta.json crop/resize places the grid in
    the image: :meth:`PredictionDump.grid_map`), or None for plain depth files.
    """

    name: str
    where: Path
    keys: list
    loader: Callable[[FrameKey], np.ndarray]
    dump: PredictionDump | None = None

    def load(self, key: FrameKey) -> np.ndarray:
        return self.loader(key)

    def fingerprint(self) -> str:
        """sha256 of the frame keys and the first and last maps (io/fingerprints.py)."""
        from .fingerprints import hash_array

        h = hashlib.sha256("\n".join(map(str, self.keys)).encode())
        for key in dict.fromkeys((self.keys[0], self.keys[-1])) if self.keys else ():
            hash_array(h, self.load(key))
        return h.hexdigest()


def _folder_sequence(name: str, folder: Path, png_scale: float | None,
                     scale_fix: str) -> DepthSequence | None:
    files = {}
    for f in folder.iterdir():
        if f.is_file() and f.suffix.lower() in DEPTH_SUFFIXES and not f.name.startswith("."):
            key = frame_key(f.stem)
            if key in files:
                raise FileFormatError(where=f, expected="one depth file per frame",
                                      found=f"{files[key].name} and {f.name}",
                                      fix="keep one file per frame stem")
            files[key] = f
    if not files:
        return None
    return DepthSequence(name, folder, sorted(files, key=sort_key),
                         lambda k: read_depth(files[k], png_scale, scale_fix))


def _dump_sequence(name: str, path: Path, png_scale: float | None) -> DepthSequence:
    """A prediction dump (``.npz`` with ``depth``, or a folder with ``depth/``) read through
    :class:`PredictionDump`, the reader every command shares."""
    dump = PredictionDump.open(path, name, png_scale=png_scale)
    if not dump.has_depth:
        raise FileFormatError(where=path, expected="a 'depth' array (N, H, W)",
                              found=f"members {dump.members}", fix="name the depth stack "
                              "'depth' (numpy.savez(path, depth=stack))")
    dump.depth_shape  # noqa: B018 - checks the stack's shape and dtype now
    frames = [int(f) for f in dump.frames]
    if dump.is_npz and dump._depth_stack.shape[0] != len(frames):
        raise FileFormatError(where=path, expected=f"{dump._depth_stack.shape[0]} frame "
                              "indices", found=f"{len(frames)}",
                              fix="write one index per depth map")
    return DepthSequence(name, path, frames, lambda k: dump.depth(dump.index_of(k)), dump)


def _stack_sequence(name: str, path: Path) -> DepthSequence:
    stack = load_npy(path, "a .npy depth stack (N, H, W)", mmap=True)
    frames = np.arange(stack.shape[0] if stack.ndim else 0)
    if stack.ndim != 3:
        raise FileFormatError(where=path, expected="depth of shape (N, H, W)",
                              found=f"shape {tuple(stack.shape)}", fix="stack one map per frame")
    if len(frames) != stack.shape[0]:
        raise FileFormatError(where=path, expected=f"{stack.shape[0]} frame indices",
                              found=f"{len(frames)}", fix="write one index per depth map")
    index = {int(f): i for i, f in enumerate(frames)}

    def load(key: FrameKey) -> np.ndarray:
        return np.asarray(stack[index[key]], dtype=np.float32)

    return DepthSequence(name, path, sorted(index), load)


def _single(path: Path, png_scale: float | None, scale_fix: str) -> DepthSequence | None:
    if path.is_file() and path.suffix == ".npz":
        return _dump_sequence(path.stem, path, png_scale)
    if path.is_file() and path.suffix == ".npy":
        return _stack_sequence(path.stem, path)
    if path.is_dir():
        if (path / "depth").is_dir():
            return _dump_sequence(path.name, path, png_scale)
        if _holds_npz_dumps(path):
            return None  # PRED/<seq>.npz dumps: a folder of sequences
        return _folder_sequence(path.name, path, png_scale, scale_fix)
    return None


def _holds_npz_dumps(folder: Path) -> bool:
    """True when the folder's first .npz is a prediction dump (members depth and poses or
    intrinsics, docs/design.md section 2) rather than one frame's depth map."""
    first = next((f for f in sorted(folder.iterdir()) if f.suffix.lower() == ".npz"
                  and f.is_file() and not f.name.startswith(".")), None)
    if first is None:
        return False
    try:
        keys = set(npz_keys(first))
    except FileFormatError:  # damaged: reading it as a frame says so
        return False
    return "depth" in keys and bool(keys & {"poses", "intrinsics"})


def open_depth_source(path: str | Path, png_scale: float | None,
                      scale_fix: str = "pass the PNG value per metre") \
        -> tuple[dict[str, DepthSequence], bool]:
    """Resolve ``path`` to sequences; returns (name -> sequence, found_as_folder_of_sequences).

    png_scale: PNG value per metre of plain PNG files (a dump's own meta.json
    ``depth_scale`` wins; both given and different is an error); None: a PNG is an error whose
    fix is ``scale_fix``.
    """
    from .dumps import resolve_dump_path

    path = resolve_dump_path(Path(path))
    if not path.exists():
        raise FileFormatError(where=path, expected="a depth folder or .npz", found="no such path",
                              fix="check the path")
    single = _single(path, png_scale, scale_fix)
    if single is not None:
        return {single.name: single}, False
    if path.is_file():
        raise FileFormatError(where=path, expected="a folder of depth files or an .npz/.npy "
                              "stack", found=f"a {path.suffix or 'plain'} file",
                              fix="pass the folder that holds the per-frame files")
    seqs = {}
    for child in sorted(path.iterdir()):
        if child.name.startswith("."):
            continue
        seq = _single(child, png_scale, scale_fix)
        if seq is not None:
            seqs[seq.name] = seq
    if not seqs:
        raise FileFormatError(where=path, expected=f"depth files ({', '.join(DEPTH_SUFFIXES)}),"
                              " an .npz stack, or folders of sequences", found="none",
                              fix="check the path")
    return seqs, True


def pair_frames(gt: DepthSequence, pred: DepthSequence) -> tuple[list[tuple], str]:
    """Match frames by name: every GT frame needs the prediction of the same name. Only when
    *no* name matches and the counts agree are the frames paired in sorted order (e.g. GT
    named by dataset index, predictions 0..N-1), which the result records as
    ``matched_by: order``. Names that partly match are an error listing the names without a
    partner (pairing them by order would score frame i against frame i + 1).
    Returns ([(gt_key, pred_key)], "key" | "order")."""
    pred_keys = set(pred.keys)
    if all(k in pred_keys for k in gt.keys):
        return [(k, k) for k in gt.keys], "key"
    lacking = [str(k) for k in gt.keys if k not in pred_keys]
    shared = len(gt.keys) - len(lacking)
    if shared == 0 and len(gt.keys) == len(pred.keys):
        return list(zip(gt.keys, pred.keys)), "order"
    gt_keys = set(gt.keys)
    extra = [str(k) for k in pred.keys if k not in gt_keys]
    found = (f"{len(pred.keys)} frames, {shared} named like GT frames; GT frames without a "
             f"prediction: {_few(lacking)}")
    if extra:
        found += f"; predictions without a GT frame: {_few(extra)}"
    raise FileFormatError(where=pred.where, expected=f"a prediction for each of the "
                          f"{len(gt.keys)} GT frames of {gt.where}, named like the GT files",
                          found=found,
                          fix="dump every GT frame, named like the GT files")


def _few(names: list[str], n: int = 4) -> str:
    return ", ".join(names[:n]) + (f" ... ({len(names)} in all)" if len(names) > n else "")


def list_digest(items: list[str]) -> str:
    """sha256 of a list of names (one per line), to record what was evaluated."""
    return hashlib.sha256("\n".join(items).encode()).hexdigest()


def sources_fingerprint(seqs) -> str:
    """sha256 over (name, fingerprint) of DepthSequence objects, in the order given."""
    return list_digest([f"{s.name}:{s.fingerprint()}" for s in seqs])
