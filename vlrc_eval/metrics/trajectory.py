"""Camera-motion metrics: ATE, RPE (evo's definitions) and KITTI t_err / r_err (the KITTI
odometry devkit's, as kitti-odom-eval computes them). Numpy only, no files.

Convention: poses are ``T_world_cam`` (T, 4, 4) float64 camera-to-world, the estimate already
aligned to the reference and paired with it row by row.

- ATE (evo ``evo_ape``, translation part): ``e_i = |p_est_i - p_ref_i|``.
- RPE (evo ``evo_rpe``): ``E_ij = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)`` (Q reference, P estimate,
  rigid inverses), translation ``|t(E_ij)|`` and rotation ``angle(R(E_ij))`` in degrees
  (SO(3) log angle of the nearest rotation, as scipy computes it for evo).
- KITTI: segments of 100, 200, ..., 800 m of ground-truth path starting every 10th frame;
  ``t_err = |t(E)| / len`` and ``r_err = arccos((tr R(E) - 1) / 2) / len`` with
  ``E = (P_f^-1 P_l)^-1 (Q_f^-1 Q_l)`` (general matrix inverses), averaged over segments.
"""
from __future__ import annotations

import math

import numpy as np

from ..geometry.transforms import invert_se3, so3_angle, so3_angle_trace

KITTI_LENGTHS = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)
KITTI_STEP = 10
STAT_KEYS = ("rmse", "mean", "median", "std", "min", "max")


def error_stats(errors: np.ndarray) -> dict:
    """evo's statistics of an error array.

    errors: (N,) float64, N >= 1. Returns rmse, mean, median, std (population, ``np.std``),
    min, max, plus ``n``, ``sum`` and ``sse`` (sum of squares: what merging adds).
    """
    e = np.asarray(errors, dtype=np.float64)
    sq = np.power(e, 2)
    return {"rmse": math.sqrt(float(np.mean(sq))), "mean": float(np.mean(e)),
            "median": float(np.median(e)), "std": float(np.std(e)), "min": float(np.min(e)),
            "max": float(np.max(e)), "n": int(e.size), "sum": float(np.sum(e)),
            "sse": float(np.sum(sq))}


def ate_errors(T_ref: np.ndarray, T_est: np.ndarray) -> np.ndarray:
    """Absolute position errors.

    T_ref, T_est: (T, 4, 4) float64 T_world_cam, aligned and paired. Returns (T,) float64,
    metres of the reference.
    """
    d = np.asarray(T_est)[:, :3, 3] - np.asarray(T_ref)[:, :3, 3]
    return np.sqrt(np.einsum("ij,ij->i", d, d))


def rpe_pairs(T_est: np.ndarray, delta: float, unit: str = "frames",
              all_pairs: bool = False, rel_tol: float = 0.1) -> np.ndarray:
    """evo's index pairs ``(i, j)`` for the RPE (``filter_pairs_by_index`` / ``_by_path``).

    T_est: (T, 4, 4) float64, the poses whose path decides the pairs (evo uses the aligned
    estimate). delta: frames (an integer) or metres of path. unit: ``frames`` or ``m``.
    all_pairs: every start frame (``--all_pairs``) instead of consecutive, non-overlapping
    pairs. rel_tol: in metres mode with all pairs, accept ``|path - delta| <= rel_tol delta``.
    Returns (P, 2) int64, possibly empty.
    """
    n = len(T_est)
    if unit == "frames":
        d = int(delta)
        if all_pairs:
            i = np.arange(max(n - d, 0))
        else:
            i = np.arange(0, n, d)[:-1]
        return np.stack([i, i + d], axis=1).astype(np.int64).reshape(-1, 2)
    pos = np.asarray(T_est)[:, :3, 3]
    steps = np.linalg.norm(pos[:-1] - pos[1:], axis=1)
    if all_pairs:
        dist = np.concatenate([[0.0], np.cumsum(steps)])
        pairs = []
        tol = delta * rel_tol
        for i in range(n - 1):
            k = int(np.searchsorted(dist, dist[i] + delta))
            best, best_err = -1, np.inf
            for c in (k - 1, k):
                if i + 1 <= c < n:
                    c = int(np.searchsorted(dist, dist[c], side="left"))  # first of a plateau
                    c = max(c, i + 1)
                    err = abs((dist[c] - dist[i]) - delta)
                    if err < best_err or (err == best_err and c < best):
                        best, best_err = c, err
            if best >= 0 and best_err <= tol:
                pairs.append((i, best))
        return np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    ids, current = [0], 0.0
    for i, step in enumerate(steps.tolist(), start=1):
        current += step
        if current >= delta:
            ids.append(i)
            current = 0.0
    return np.stack([ids[:-1], ids[1:]], axis=1).astype(np.int64).reshape(-1, 2)


def rpe_errors(T_ref: np.ndarray, T_est: np.ndarray,
               pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Relative pose errors of index pairs.

    T_ref, T_est: (T, 4, 4) float64 T_world_cam, paired. pairs: (P, 2) int.
    Returns translation (P,) float64 metres and rotation (P,) float64 degrees.
    """
    i, j = pairs[:, 0], pairs[:, 1]
    Q_rel = invert_se3(T_ref[i]) @ T_ref[j]
    P_rel = invert_se3(T_est[i]) @ T_est[j]
    E = invert_se3(Q_rel) @ P_rel
    t = E[:, :3, 3]
    return np.sqrt(np.einsum("ij,ij->i", t, t)), so3_angle(E[:, :3, :3], degrees=True)


def kitti_path_distances(T_gt: np.ndarray) -> np.ndarray:
    """Distance travelled along the ground truth from its first frame.

    T_gt: (T, 4, 4) float64. Returns (T,) float64 metres, summed frame by frame in order (as
    the devkit's ``trajectoryDistances``).
    """
    p = np.asarray(T_gt)[:, :3, 3]
    dx, dy, dz = (p[:-1] - p[1:]).T
    return np.concatenate([[0.0], np.cumsum(np.sqrt(dx ** 2 + dy ** 2 + dz ** 2))])


def kitti_segment_errors(T_gt: np.ndarray, T_est: np.ndarray, valid: np.ndarray | None = None,
                         lengths=KITTI_LENGTHS, step: int = KITTI_STEP) -> dict:
    """Per-segment KITTI odometry errors.

    T_gt: (T, 4, 4) float64, every ground-truth frame in order (the path length is measured
    over all of them). T_est: (T, 4, 4) float64, the estimate at the same frames (rows where
    ``valid`` is False are ignored). valid: (T,) bool, frames the estimate has (default all);
    a segment counts only when its first and last frames are valid.
    Returns ``first`` (S,) int64 start frames, ``length`` (S,) float64 metres,
    ``t_err`` (S,) float64 translation error per metre, ``r_err`` (S,) float64 radians per
    metre, in the devkit's order (start frame, then length).
    """
    T_gt = np.asarray(T_gt, dtype=np.float64)
    T_est = np.asarray(T_est, dtype=np.float64)
    n = len(T_gt)
    valid = np.ones(n, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    dist = kitti_path_distances(T_gt)
    firsts = np.arange(0, n, step)
    F, L = np.meshgrid(firsts, np.asarray(lengths, dtype=np.float64), indexing="ij")
    last = np.searchsorted(dist, dist[F] + L, side="right")
    keep = last < n
    F, L, last = F[keep], L[keep], last[keep]
    keep = valid[F] & valid[last]
    F, L, last = F[keep], L[keep], last[keep]
    if F.size == 0:
        empty = np.zeros(0)
        return {"first": F.astype(np.int64), "length": empty, "t_err": empty, "r_err": empty}
    d_gt = np.linalg.inv(T_gt[F]) @ T_gt[last]
    d_est = np.linalg.inv(T_est[F]) @ T_est[last]
    E = np.linalg.inv(d_est) @ d_gt
    t = E[:, :3, 3]
    t_err = np.sqrt(t[:, 0] ** 2 + t[:, 1] ** 2 + t[:, 2] ** 2)
    return {"first": F.astype(np.int64), "length": L, "t_err": t_err / L,
            "r_err": so3_angle_trace(E[:, :3, :3]) / L}


def kitti_summary(n_segments: int, sum_t_err: float, sum_r_err: float) -> dict:
    """``kitti_t_err_pct`` (% of distance) and ``kitti_r_err_deg_per_100m`` from segment sums
    (t in metres per metre, r in radians per metre); None when there is no segment."""
    if n_segments <= 0:
        return {"kitti_t_err_pct": None, "kitti_r_err_deg_per_100m": None}
    return {"kitti_t_err_pct": 100.0 * sum_t_err / n_segments,
            "kitti_r_err_deg_per_100m": sum_r_err / n_segments / np.pi * 180.0 * 100.0}
