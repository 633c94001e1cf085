"""Where the commands keep what they compute once: the cache root (docs/reproducibility.md
lists every cached value and its key)."""
from __future__ import annotations

import os
from pathlib import Path


def default_cache_dir() -> Path:
    """``$VLRC_EVAL_CACHE``, else ``$XDG_CACHE_HOME/vlrc-eval`` (``~/.cache/vlrc-eval``)."""
    if os.environ.get("VLRC_EVAL_CACHE"):
        return Path(os.environ["VLRC_EVAL_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "vlrc-eval"
