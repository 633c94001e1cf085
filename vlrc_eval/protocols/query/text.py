"""The text side of ``vlrc-eval query``: query and negative embeddings from an npz of prompts
or a text encoder (docs/query.md, "Text")."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ...cityscapes import DEFAULT_PROMPT
from ..._threads import NUMPY_FILE_LOCK
from ...errors import ConfigError, FileFormatError


def _npz_rows(path: Path) -> tuple[list[str], np.ndarray]:
    """All rows of a text-embedding npz: (prompts, (R, D) float32 unit rows)."""
    from ...models.text import load_text_embeddings

    try:
        with NUMPY_FILE_LOCK, np.load(path, allow_pickle=False) as data:
            rows = int(np.asarray(data["embeddings"]).shape[0]) if "embeddings" in data.files \
                and np.asarray(data["embeddings"]).ndim >= 1 else 0
    except Exception:  # unreadable: let the shared reader say why, in its words
        rows = 0
    prompts, emb = load_text_embeddings(path, rows)
    if not prompts:
        raise FileFormatError(where=path, expected="a 'prompts' array naming each row",
                              found="no prompts", fix="save prompts= with the embeddings")
    return prompts, emb


def _pick_rows(prompts: Sequence[str], emb: np.ndarray, wanted: Sequence[str], where: Path,
               what: str) -> np.ndarray:
    """Rows whose prompt is ``w`` or ``"a photo of a w."`` for each ``w`` in ``wanted``."""
    lookup = {p.strip().lower(): i for i, p in enumerate(prompts)}
    out = []
    for w in wanted:
        keys = (w.strip().lower(), DEFAULT_PROMPT.replace("[CLASS]", w.strip()).lower())
        hit = next((lookup[k] for k in keys if k in lookup), None)
        if hit is None:
            shown = ", ".join(repr(p) for p in list(prompts)[:4])
            raise ConfigError(where=where, expected=f"a row for the {what} {w!r} (its prompt "
                              f"{w!r} or {keys[1]!r})", found=f"prompts {shown}"
                              f"{', ...' if len(prompts) > 4 else ''}",
                              fix="add the phrase to the npz, or use --text-encoder and "
                              "--tokenizer to embed any text")
        out.append(emb[hit])
    return np.stack(out) if out else np.zeros((0, emb.shape[1]), np.float32)


def query_texts(job: QueryJob) -> tuple[list[str], np.ndarray, np.ndarray | None, dict]:
    """(queries, (Q, D) unit embeddings, (K, D) negatives or None, inputs info)."""
    from ...models.text import encode_prompts

    config = job.config
    want_neg = config.score == "relevancy"
    if job.text_embeddings is not None:
        prompts, emb = _npz_rows(Path(job.text_embeddings))
        queries = list(config.queries) or list(prompts)
        text = _pick_rows(prompts, emb, queries, Path(job.text_embeddings), "query")
        neg = _pick_rows(prompts, emb, config.negatives, Path(job.text_embeddings),
                         "negative phrase") if want_neg else None
        return queries, text, neg, {"text_embeddings": str(job.text_embeddings)}
    if job.text_encoder is not None and job.tokenizer is not None:
        if not config.queries:
            raise ConfigError(where="query", expected="at least one --text", found="none",
                              fix='pass --text "car" (repeatable)')
        queries = list(config.queries)
        text = encode_prompts(job.text_encoder, job.tokenizer, queries, job.device)
        neg = encode_prompts(job.text_encoder, job.tokenizer, list(config.negatives),
                             job.device) if want_neg else None
        return queries, text, neg, {"text_encoder": str(job.text_encoder),
                                    "tokenizer": str(job.tokenizer)}
    raise ConfigError(where="query", expected="--text-embeddings Q.npz, or --text-encoder "
                      "T.onnx with --tokenizer tokenizer.json", found="neither",
                      fix="pass the text side of the vision-language model")
