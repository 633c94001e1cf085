"""Where the commands keep what they compute once: the cache root and the pseudo-label folder."""
from __future__ import annotations

import os
from pathlib import Path


def default_cache_dir() -> Path:
    """``$VLRC_EVAL_CACHE``, else ``$XDG_CACHE_HOME/vlrc-eval`` (``~/.cache/vlrc-eval``)."""
    if os.environ.get("VLRC_EVAL_CACHE"):
        return Path(os.environ["VLRC_EVAL_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "vlrc-eval"


def labels_folder(job_labels: Path | None, labeler, cache_root: Path) -> Path:
    """Where pseudo labels are read (and, with a labeler, written once)."""
    if job_labels is not None:
        return Path(job_labels)
    return cache_root / "labels" / labeler.model.sha256[:16]
