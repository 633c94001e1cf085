"""Multi-view point-map reconstruction metrics (DUSt3R / Spann3R / CUT3R / VGGT ``mv_recon``):
accuracy, completeness, chamfer, normal consistency, completion ratio. Numpy only, no files:
the nearest-neighbour distances and indices come from a KD-tree in the protocol layer.

Definitions (CUT3R ``eval/mv_recon/utils.py``, copied by VGGT ``evaluation/utils/mv_recon.py``
and used by its ``evaluation/pointcloud.py``):

- accuracy: for each predicted point, the distance to its nearest ground-truth point; mean and
  median;
- completeness: for each ground-truth point, the distance to its nearest predicted point; mean
  and median;
- chamfer: ``(accuracy_mean + completeness_mean) / 2`` (DUSt3R / Spann3R's "Chamfer" of the
  two means; our choice of the common form, stated);
- normal consistency: ``|n_gt . n_pred|`` of each matched pair, over the accuracy matches (NC1)
  and the completeness matches (NC2); ``normal_consistency_mean = (mean NC1 + mean NC2) / 2``
  and ``normal_consistency_median = (median NC1 + median NC2) / 2`` (VGGT's NC-mean / NC-med);
- completion ratio: the share of ground-truth points whose completeness distance is below a
  threshold (CUT3R ``completion_ratio``, strict ``<``, 0.05 by default).
"""
from __future__ import annotations

import numpy as np

from .._checks import check_shape
from ..errors import NonFiniteError


def normal_agreement(normals_a: np.ndarray, normals_b: np.ndarray) -> np.ndarray:
    """``|n_a . n_b|`` per row: (P,) float64 from two (P, 3) float arrays of unit normals
    (unoriented: the sign of an estimated normal is arbitrary)."""
    return np.abs(np.einsum("ij,ij->i", np.asarray(normals_a, np.float64),
                            np.asarray(normals_b, np.float64)))


def reconstruction_metrics(acc_dist: np.ndarray, comp_dist: np.ndarray,
                           nc_acc: np.ndarray | None, nc_comp: np.ndarray | None,
                           completion_threshold: float) -> dict:
    """The metrics of one sequence.

    acc_dist: (P,) float64, each predicted point's distance to the nearest GT point (the
    GT cloud's unit). comp_dist: (G,) float64, each GT point's distance to the nearest
    predicted point. nc_acc, nc_comp: (P,) / (G,) float64 ``|n_gt . n_pred|`` of those
    matches, or None (no normals). completion_threshold: distance, the GT cloud's unit.
    """
    acc = np.asarray(acc_dist, dtype=np.float64)
    comp = np.asarray(comp_dist, dtype=np.float64)
    check_shape(acc, ("P",), "accuracy distances")
    check_shape(comp, ("G",), "completeness distances")
    for name, values in (("accuracy distances", acc), ("completeness distances", comp)):
        if values.size == 0 or not np.all(np.isfinite(values)):
            raise NonFiniteError(expected=f"finite {name} of at least one point",
                                 found=f"{values.size} values, some not finite" if values.size
                                 else "no points", fix="check both clouds hold finite points")
    out = {"accuracy_mean": float(np.mean(acc)), "accuracy_median": float(np.median(acc)),
           "completeness_mean": float(np.mean(comp)),
           "completeness_median": float(np.median(comp)),
           "completion_ratio": float(np.mean(comp < completion_threshold)),
           "n_pred_points": int(acc.size), "n_gt_points": int(comp.size)}
    out["chamfer"] = 0.5 * (out["accuracy_mean"] + out["completeness_mean"])
    if nc_acc is not None and nc_comp is not None:
        n1, n2 = np.asarray(nc_acc, np.float64), np.asarray(nc_comp, np.float64)
        out.update(normal_consistency_mean=0.5 * (float(np.mean(n1)) + float(np.mean(n2))),
                   normal_consistency_median=0.5 * (float(np.median(n1))
                                                    + float(np.median(n2))),
                   nc_acc_mean=float(np.mean(n1)), nc_comp_mean=float(np.mean(n2)))
    return out


MEAN_KEYS = ("accuracy_mean", "accuracy_median", "completeness_mean", "completeness_median",
             "chamfer", "completion_ratio", "normal_consistency_mean",
             "normal_consistency_median", "nc_acc_mean", "nc_comp_mean")


def mean_over_sequences(per_sequence: dict[str, dict]) -> dict:
    """The plain mean of each metric over sequences (VGGT / CUT3R divide the per-sequence sums
    by the number of sequences); counts are summed."""
    out: dict = {}
    seqs = list(per_sequence.values())
    for key in MEAN_KEYS:
        values = [m[key] for m in seqs if key in m]
        if values and len(values) == len(seqs):
            out[key] = float(np.mean(values))
    out["n_pred_points"] = sum(m["n_pred_points"] for m in seqs)
    out["n_gt_points"] = sum(m["n_gt_points"] for m in seqs)
    out["n_sequences"] = len(seqs)
    return out
