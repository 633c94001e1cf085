"""What every ``merge_results`` shares: refuse results of other commands or configurations."""
from __future__ import annotations

from typing import Sequence

from ..errors import IncompatibleStateError
from ..schema import Result

# config keys that may differ between shards of one evaluation
SHARD_KEYS = ("shard",)


def check_mergeable(results: Sequence[Result], command: str) -> None:
    if not results:
        raise IncompatibleStateError(expected="at least one result", found="none",
                                     fix="pass the shard JSON files")
    for r in results:
        if r.command != command:
            raise IncompatibleStateError(expected=f"results of '{command}'",
                                         found=f"a result of '{r.command}'",
                                         fix="merge results of one command only")
    base = {k: v for k, v in results[0].config.items() if k not in SHARD_KEYS}
    for r in results[1:]:
        other = {k: v for k, v in r.config.items() if k not in SHARD_KEYS}
        if other != base:
            diff = sorted(k for k in set(base) | set(other) if base.get(k) != other.get(k))
            raise IncompatibleStateError(expected="results of one configuration",
                                         found=f"different {', '.join(diff)}",
                                         fix="merge shards of the same evaluation only")
