"""Relative camera pose accuracy: RRA / RTA at thresholds and AUC, as VGGT's
``evaluation/test_co3d.py`` (and PoseDiffusion before it) computes them. Numpy only, no files.

Convention: poses are ``T_world_cam`` (N, 4, 4) float64 camera-to-world, the prediction paired
with the reference row by row. VGGT's extrinsics are world-to-camera ``E = T^-1``; its
relative pose of a pair (i, j) is ``E_i E_j^-1 = T_i^-1 T_j`` (camera j in camera i's frame),
so here ``R_ij = R_i^T R_j`` and ``t_ij = R_i^T (t_j - t_i)``.

- rotation error: the angle of ``R_ij(gt)^T R_ij(pred)`` in degrees;
- translation error: the angle between the directions of ``t_ij(gt)`` and ``t_ij(pred)`` in
  degrees; VGGT folds the direction ambiguity (its squared cosine gives ``acos(|cos|)``, and
  ``min(theta, 180 - theta)`` after it changes nothing); ``fold=False`` keeps ``acos(cos)`` in
  [0, 180]. A zero-length translation has no direction: VGGT's normalisation makes its cosine 0
  (90 degrees); the same here, and the count is reported;
- ``RRA@tau = share(rot_err < tau)``, ``RTA@tau = share(trans_err < tau)``;
- ``AUC@T``: the histogram of ``max(rot_err, trans_err)`` over the bins ``0, 1, ..., T``
  (``np.histogram``: the last bin is closed), divided by the number of pairs, cumulated, and
  averaged over its T values.

Both angles are computed in a form accurate near 0 (a perfect prediction scores ~1e-14 deg;
VGGT's ``clamp(min=1e-15)`` floors each of its errors at about 3.6e-6 degrees, far below the
1-degree bins).
"""
from __future__ import annotations

import numpy as np

from .._checks import check_shape
from ..errors import ShapeError

THRESHOLDS = (3, 5, 15, 30)
AUC_THRESHOLDS = (30, 15, 5, 3)


def pair_index(n: int, max_gap: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """All pairs ``(i, j)``, ``i < j``, of n frames in ``torch.combinations`` order (row-major:
    (0, 1), (0, 2), ..., (1, 2), ...); with ``max_gap`` only ``j - i <= max_gap``.

    Returns two (P,) int64 arrays.
    """
    i, j = np.triu_indices(int(n), k=1)
    if max_gap is not None:
        keep = (j - i) <= int(max_gap)
        i, j = i[keep], j[keep]
    return i.astype(np.int64), j.astype(np.int64)


def _angle_between_unit(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(P,) radians between unit vectors a, b (P, 3): ``2 atan2(|a - b|, |a + b|)``."""
    return 2.0 * np.arctan2(np.linalg.norm(a - b, axis=1), np.linalg.norm(a + b, axis=1))


def relative_pose_errors(T_gt: np.ndarray, T_pred: np.ndarray, i: np.ndarray, j: np.ndarray,
                         fold: bool = True) -> tuple[np.ndarray, np.ndarray, int]:
    """Rotation and translation-direction errors of the pairs (i, j).

    T_gt, T_pred: (N, 4, 4) float64 ``T_world_cam``, paired row by row.
    i, j: (P,) int64 frame rows of each pair.
    fold: fold the translation direction ambiguity (VGGT), or not.
    Returns rot_err_deg (P,) float64, trans_err_deg (P,) float64, and the number of pairs whose
    ground-truth or predicted relative translation has zero length (scored 90 degrees).
    """
    T_gt = np.asarray(T_gt, dtype=np.float64)
    T_pred = np.asarray(T_pred, dtype=np.float64)
    n = check_shape(T_gt, ("N", 4, 4), "ground-truth poses")["N"]
    check_shape(T_pred, (n, 4, 4), "predicted poses")
    Rg, tg = T_gt[:, :3, :3], T_gt[:, :3, 3]
    Rp, tp = T_pred[:, :3, :3], T_pred[:, :3, 3]
    # M = R_ij(gt)^T R_ij(pred) = R_gj^T A_i R_pj with A_k = R_gk R_pk^T, so (orthogonal
    # invariance of the Frobenius norm) |M - I|_F = |A_i - A_j|_F = 2 sqrt(2) sin(theta / 2):
    # A once per frame, one difference per pair (accurate near 0, unlike the trace).
    A = np.einsum("nab,ncb->nac", Rg, Rp).reshape(n, 9)
    d = np.linalg.norm(A[i] - A[j], axis=1) / (2.0 * np.sqrt(2.0))
    rot = np.rad2deg(2.0 * np.arcsin(np.clip(d, 0.0, 1.0)))

    def directions(R, t):
        rel = np.einsum("pba,pb->pa", R[i], t[j] - t[i])  # R_i^T (t_j - t_i)
        norm = np.linalg.norm(rel, axis=1)
        zero = norm == 0.0
        unit = rel / np.where(zero, 1.0, norm)[:, None]
        return unit, zero

    ug, zg = directions(Rg, tg)
    up, zp = directions(Rp, tp)
    trans = np.rad2deg(_angle_between_unit(ug, up))
    if fold:
        trans = np.minimum(trans, np.abs(180.0 - trans))
    zero = zg | zp
    trans[zero] = 90.0
    return rot, trans, int(np.count_nonzero(zero))


def auc_histogram(max_err_deg: np.ndarray, threshold: int) -> np.ndarray:
    """Counts of ``max(rot, trans)`` errors in the bins 0..threshold degrees.

    max_err_deg: (P,) float64. Returns (threshold,) int64: ``np.histogram`` with
    ``bins = arange(threshold + 1)`` (half-open bins, the last one closed).
    """
    counts, _ = np.histogram(np.asarray(max_err_deg, dtype=np.float64),
                             bins=np.arange(int(threshold) + 1))
    return counts.astype(np.int64)


def auc_from_histogram(counts: np.ndarray, n_pairs: int) -> float:
    """VGGT's AUC: ``mean(cumsum(counts / n_pairs))``; n_pairs >= 1."""
    return float(np.mean(np.cumsum(np.asarray(counts, dtype=np.float64) / float(n_pairs))))


def auc_state(rot_err_deg: np.ndarray, trans_err_deg: np.ndarray, n_zero: int = 0) -> dict:
    """The mergeable counts of a set of pairs: per threshold the RRA / RTA counts and the AUC
    histogram (integers only: shards add).

    rot_err_deg, trans_err_deg: (P,) float64 degrees, P >= 1.
    """
    r = np.asarray(rot_err_deg, dtype=np.float64)
    t = np.asarray(trans_err_deg, dtype=np.float64)
    if r.size == 0:
        raise ShapeError(expected="at least one frame pair", found="none",
                         fix="evaluate at least two frames (or raise --max-gap)")
    m = np.maximum(r, t)
    return {"n_pairs": int(r.size), "n_zero_translation": int(n_zero),
            "rra": {str(k): int(np.count_nonzero(r < k)) for k in THRESHOLDS},
            "rta": {str(k): int(np.count_nonzero(t < k)) for k in THRESHOLDS},
            "hist": {str(k): auc_histogram(m, k).tolist() for k in AUC_THRESHOLDS}}


def add_states(states) -> dict:
    """The sum of :func:`auc_state` dictionaries (the counts of all their pairs together)."""
    states = list(states)
    out = {"n_pairs": sum(s["n_pairs"] for s in states),
           "n_zero_translation": sum(s["n_zero_translation"] for s in states),
           "rra": {str(k): sum(s["rra"][str(k)] for s in states) for k in THRESHOLDS},
           "rta": {str(k): sum(s["rta"][str(k)] for s in states) for k in THRESHOLDS},
           "hist": {str(k): np.sum([s["hist"][str(k)] for s in states], axis=0).tolist()
                    for k in AUC_THRESHOLDS}}
    return out


def auc_metrics(state: dict) -> dict:
    """``auc_30`` .. ``auc_3``, ``rra_3`` .. ``rra_30``, ``rta_3`` .. ``rta_30`` (fractions)
    and ``auc_n_pairs`` from an :func:`auc_state`."""
    n = state["n_pairs"]
    out = {f"auc_{k}": auc_from_histogram(state["hist"][str(k)], n) for k in AUC_THRESHOLDS}
    out.update({f"rra_{k}": state["rra"][str(k)] / n for k in THRESHOLDS})
    out.update({f"rta_{k}": state["rta"][str(k)] / n for k in THRESHOLDS})
    out["auc_n_pairs"] = n
    return out
