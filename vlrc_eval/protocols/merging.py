"""What every ``merge_results`` shares: refuse results of other commands or configurations."""
from __future__ import annotations

from typing import Sequence

from ..errors import IncompatibleStateError
from ..schema import Result

# config keys that may differ between shards of one evaluation
SHARD_KEYS = ("shard",)


def check_mergeable(results: Sequence[Result], command: str,
                    names: Sequence | None = None) -> None:
    """IncompatibleStateError unless every result is of ``command``, of one configuration
    (but for the shard) and carries a ``state`` with the first one's keys. names: the file of
    each result (named in the error), when known."""
    if not results:
        raise IncompatibleStateError(expected="at least one result", found="none",
                                     fix="pass the shard JSON files")
    names = list(names) if names is not None else [None] * len(results)
    for r, where in zip(results, names):
        if r.command != command:
            raise IncompatibleStateError(where=where, expected=f"results of '{command}'",
                                         found=f"a result of '{r.command}'",
                                         fix="merge results of one command only")
    base = {k: v for k, v in results[0].config.items() if k not in SHARD_KEYS}
    for r, where in zip(results[1:], names[1:]):
        other = {k: v for k, v in r.config.items() if k not in SHARD_KEYS}
        if other != base:
            diff = sorted(k for k in set(base) | set(other) if base.get(k) != other.get(k))
            raise IncompatibleStateError(where=where, expected="results of one configuration",
                                         found=f"different {', '.join(diff)}",
                                         fix="merge shards of the same evaluation only")
    keys = sorted(results[0].state)
    for r, where in zip(results, names):
        if not r.state or sorted(r.state) != keys:
            raise IncompatibleStateError(where=where, expected="a 'state' with the sums and "
                                         f"counts merge needs (keys {', '.join(keys) or '-'})",
                                         found=f"keys {', '.join(sorted(r.state)) or 'none'}",
                                         fix="merge unmodified results written with -o")


def merged_stats(results: Sequence[Result]) -> dict:
    """``stats`` of a merge: how many shards, and their seconds added up."""
    return {"merged_from": len(results),
            "seconds": sum(r.stats.get("seconds", 0.0) for r in results)}


def merge_sequence_states(results: Sequence[Result], command: str) -> tuple[dict, dict, dict]:
    """Shards split by sequence (pose, intrinsics): union their ``state.sequences`` and
    ``inputs.sequences``; a sequence in two shards is refused.

    Returns (config, inputs, state) for the protocol's ``finalize``.
    """
    check_mergeable(results, command)
    merged: dict = {"sequences": {}}
    inputs: dict = {**results[0].inputs, "sequences": {}}  # (the lists' digests are shared)
    for r in results:
        for name, entry in r.state.get("sequences", {}).items():
            if name in merged["sequences"]:
                raise IncompatibleStateError(expected="disjoint shards",
                                             found=f"sequence {name} twice",
                                             fix="merge each shard once")
            merged["sequences"][name] = entry
            inputs["sequences"][name] = r.inputs.get("sequences", {}).get(name)
    return dict(results[0].config, shard="merged"), inputs, merged


def merge_frame_shards(results: Sequence[Result]) -> tuple[dict, dict]:
    """Shards split by frame (kitti-seg, label-agreement): their ``state.frames`` must be
    disjoint. Returns (frames: sequence -> sorted frames, per_sequence: sequence -> the sum of
    the shards' ``state.per_sequence`` confusion matrices as lists)."""
    from ..metrics.confusion import add_confusions

    frames: dict[str, set] = {}
    per_seq: dict[str, list] = {}
    for r in results:
        for seq, fs in r.state.get("frames", {}).items():
            seen = frames.setdefault(seq, set())
            overlap = seen & set(fs)
            if overlap:
                raise IncompatibleStateError(expected="disjoint shards",
                                             found=f"frame {min(overlap)} of {seq} twice",
                                             fix="merge each shard once")
            seen.update(fs)
        for seq, m in r.state.get("per_sequence", {}).items():
            per_seq.setdefault(seq, []).append(m)
    return ({s: sorted(fs) for s, fs in frames.items()},
            {s: add_confusions(ms).tolist() for s, ms in per_seq.items()})
