"""Which way is better for each metric, and how much change counts (for ``compare``).

Numpy-free tables: the metric names of every protocol's result JSON (docs/design.md section 6/7)
with
their direction (``higher`` better, ``lower`` better, or ``info`` = a count or fitted quantity
that is shown but never judged) and the default tolerance under which a change is "ok".

A tolerance is ``(abs, rel)``: a change ``d = new - base`` is within tolerance when
``|d| <= max(abs, rel * |base|)``. Defaults (docs/compare.md):

- accuracies that papers print as percentages with one decimal (delta1..3, mIoU, mAcc, IoU,
  Acc): ``abs = 5e-4`` (0.05 percentage points), ``rel = 0``;
- errors and distances (abs_rel, rmse, ATE, RPE, t_err, AFE, ...): ``rel = 1e-3`` (0.1 % of the
  baseline value), with an ``abs = 1e-9`` floor so that a zero baseline does not make any
  round-off a regression.

Pure tables (this layer is numpy-only and pattern matching lives in protocols/compare.py):
names in ``EXACT`` first, then the shell-style patterns of ``PATTERNS`` in order.
"""
from __future__ import annotations

from dataclasses import dataclass

HIGHER, LOWER, INFO = "higher", "lower", "info"
DIRECTIONS_ALLOWED = (HIGHER, LOWER, INFO)


@dataclass(frozen=True)
class Tolerance:
    """Allowed change: ``|new - base| <= max(abs, rel * |base|)`` is not a change."""

    abs: float = 0.0
    rel: float = 0.0

    def allowed(self, base: float) -> float:
        return max(self.abs, self.rel * abs(base))

    def describe(self) -> str:
        if self.abs and self.rel:
            return f"max({self.abs:g},{100.0 * self.rel:g}%)"
        if self.rel:
            return f"{100.0 * self.rel:g}%"
        return f"{self.abs:g}"


ACCURACY_TOL = Tolerance(abs=5e-4, rel=0.0)
ERROR_TOL = Tolerance(abs=1e-9, rel=1e-3)
INFO_TOL = Tolerance(abs=0.0, rel=0.0)

# Exact names first. Sources: depth (metrics/depth.py, monodepth2), pose / intrinsics
# (issue 3: evo's APE/RPE, kitti-odom-eval, AFE/RFE), kitti-seg (issue 4 / docs/design.md section
# 5),
# consistency (issue 7 / docs/design.md section 6: 1 - cos, lower is better).
EXACT: dict[str, str] = {
    # depth
    "abs_rel": LOWER, "sq_rel": LOWER, "rmse": LOWER, "rmse_log": LOWER, "log10": LOWER,
    "silog": LOWER, "delta1": HIGHER, "delta2": HIGHER, "delta3": HIGHER,
    # pose
    "ate_rmse": LOWER, "ate_mean": LOWER, "ate_median": LOWER, "ate_std": LOWER,
    "ate_min": LOWER, "ate_max": LOWER, "rpe_trans_rmse": LOWER, "rpe_trans_mean": LOWER,
    "rpe_rot_rmse_deg": LOWER, "rpe_rot_mean_deg": LOWER, "kitti_t_err_pct": LOWER,
    "kitti_r_err_deg_per_100m": LOWER,
    # kitti-seg
    "miou": HIGHER, "macc": HIGHER, "overall_acc": HIGHER, "iou": HIGHER, "acc": HIGHER,
    # consistency
    "vlrc": LOWER, "photometric": LOWER,
    # fitted quantities and counts: shown, never judged
    "scale": INFO, "shift": INFO, "sim3_scale": INFO, "support": INFO, "coverage": INFO,
    # synth's description of the generated scene
    "id": INFO, "pixels": INFO, "lidar_points": INFO, "path_length_m": INFO,
    # issue 23: every metric a command writes has a direction (kitti-seg's geometry loss
    # mIoU(lidar) - mIoU(pred) shrinks as geometry improves; coverage counts are info)
    "geometry_loss": LOWER, "kitti_n_segments": INFO, "target_only": INFO,
    "target_only_share": INFO, "unseen": INFO,
    # query's per-query rows (a text query's 3D mask against its class's points)
    "recall": HIGHER, "precision": HIGHER, "target_points": INFO, "score_min": INFO,
    "score_mean": INFO, "score_max": INFO, "selected_fraction": INFO,
    # label-agreement's abstentions; convert's sizes
    "pseudo_ignore": INFO, "pseudo_ignore_share": INFO, "width": INFO, "height": INFO,
    "grid_width": INFO, "grid_height": INFO,
    # check's per-sequence findings: the frame stride it read the dump at
    "stride": INFO,
}

# Then patterns, in order (fnmatch on the metric name).
PATTERNS: tuple[tuple[str, str], ...] = (
    ("n_*", INFO), ("*_count", INFO), ("seconds*", INFO),
    ("delta*", HIGHER), ("*iou*", HIGHER), ("*acc*", HIGHER),
    ("ate_*", LOWER), ("rpe_*", LOWER), ("kitti_*_err*", LOWER), ("afe*", LOWER),
    ("rfe*", LOWER), ("*_err*", LOWER), ("*error*", LOWER), ("*rmse*", LOWER),
    ("*_deg", LOWER), ("vlrc*", LOWER), ("photometric*", LOWER),
    # nested tables of shares per class (query): shown, never judged
    ("*.selected_share_by_class.*", INFO),
    # check's convention hypotheses (each one's fit objective): diagnostics, never judged
    ("hypotheses.*", INFO),
)

ACCURACY_PATTERNS = ("delta*", "*iou*", "*acc*")
