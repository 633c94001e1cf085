"""Scores of 3D features against text embeddings (``vlrc-eval query``, docs/query.md): cosine
and LERF's relevancy. Numpy only.
"""
from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from .similarity import unit_rows

LERF_TEMPERATURE = 10.0


def cosine_scores(features: np.ndarray, text: np.ndarray) -> np.ndarray:
    """cos(f_j, t_q). features: (M, D) float; text: (Q, D) float. Returns (Q, M) float32."""
    return unit_rows(text) @ unit_rows(features).T


def relevancy_scores(features: np.ndarray, positives: np.ndarray, negatives: np.ndarray,
                     temperature: float = LERF_TEMPERATURE) -> np.ndarray:
    """LERF's relevancy of each point to each positive query.

    features: (M, D) float. positives: (Q, D) float query embeddings. negatives: (K, D) float
    embeddings of the canonical phrases. Returns (Q, M) float32 in (0, 1):
    ``min_k exp(T c_q) / (exp(T c_q) + exp(T c_k))`` with c = cosine similarities, i.e. the
    pairwise softmax of the query against its hardest negative.
    """
    f = unit_rows(features)
    pos = unit_rows(positives) @ f.T  # (Q, M)
    neg = unit_rows(negatives) @ f.T  # (K, M)
    if neg.shape[0] == 0:
        raise ConfigError(where="--score relevancy", expected="at least one negative phrase",
                          found="none", fix="keep the canonical negatives")
    hardest = neg.max(axis=0)  # the softmax against c_k is smallest for the largest c_k
    z = np.float32(temperature) * (hardest[None, :] - pos)
    return (1.0 / (1.0 + np.exp(z))).astype(np.float32)
