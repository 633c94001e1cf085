"""Cosine similarity of embedding rows (numpy only): the one row normalisation that the text
encoders, the query scores and the fused embeddings share."""
from __future__ import annotations

import numpy as np


def unit_rows(x: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """(..., D) float -> (..., D) float32 rows of unit L2 length along the last axis (rows of
    norm below ``eps``, zero rows included, are divided by ``eps``: zero rows stay zero)."""
    x = np.asarray(x, dtype=np.float32)
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), eps)
