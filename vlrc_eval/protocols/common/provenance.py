"""What a result records about its inputs (docs/reproducibility.md).

Every evaluation result's ``inputs`` holds, besides the paths given, ``<name>_sha256``: the
sha256 of a sorted input list (one item a line, no trailing newline) and ``n_<name>`` its
length, for the lists the command reads: ``sequences`` (sequence names) and, for commands that
evaluate frames, ``frames`` (``<seq>/<frame:06d>``). The lists are those of the whole
evaluation, all ``--shard`` parts together, so every shard and the merged result record the
same inputs. Models are recorded as ``model_sha256`` (the sha256 of the ONNX file's bytes).
"""
from __future__ import annotations

from typing import Iterable, Mapping

import numpy as np

from ...io.depth_sources import list_digest


def frame_name(seq: str, frame: int | str) -> str:
    """``<seq>/<frame:06d>`` (a frame key that is not an index, e.g. a file stem: as it is)."""
    if isinstance(frame, (int, np.integer)):
        return f"{seq}/{int(frame):06d}"
    return f"{seq}/{frame}"


def frame_names(frames: Mapping[str, Iterable[int]]) -> list[str]:
    """:func:`frame_name` of every (sequence, frame), sorted."""
    return sorted(frame_name(seq, f) for seq, fs in frames.items() for f in fs)


def list_record(name: str, items: Iterable[str]) -> dict:
    """``{"<name>_sha256": sha256 of the sorted items, "n_<name>": their count}``."""
    items = sorted(str(i) for i in items)
    return {f"{name}_sha256": list_digest(items), f"n_{name}": len(items)}


def frames_record(frames: Mapping[str, Iterable[int]]) -> dict:
    """:func:`list_record` of the sequences and of the frames of ``frames`` (seq -> frames)."""
    return {**list_record("sequences", frames), **list_record("frames", frame_names(frames))}


def paths_record(name: str, pairs) -> dict:
    """``{"<name>_sha256": ...}``: the fingerprints (io/fingerprints.py) of every sequence's
    path, ``pairs`` = [(sequence, path)], for every shard alike."""
    from ...io.dumps import path_fingerprint

    return {f"{name}_sha256": list_digest([f"{seq}:{path_fingerprint(p)}" for seq, p in pairs])}
