"""Top-view trajectory pictures (matplotlib, Agg backend), written atomically as PNG."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .atomic import atomic_path


def top_view_axes(positions: np.ndarray) -> tuple[int, int]:
    """The two axes of largest spread (largest first), e.g. (x, z) for KITTI's camera 0.

    positions: (T, 3) float64, metres. Returns (a, b) axis indices.
    """
    order = np.argsort(np.var(np.asarray(positions), axis=0))
    return int(order[2]), int(order[1])


def save_trajectory_plot(path: str | Path, T_ref: np.ndarray, T_est_aligned: np.ndarray,
                         errors: np.ndarray, title: str) -> Path:
    """Ground truth (grey, dashed) and the aligned estimate coloured by its ATE, top view.

    T_ref: (T, 4, 4) float64 T_world_cam of the reference, metres.
    T_est_aligned: (T, 4, 4) float64, the estimate after alignment, paired with T_ref.
    errors: (T,) float64, metres, the ATE of each pose (the colour).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    ref = np.asarray(T_ref)[:, :3, 3]
    est = np.asarray(T_est_aligned)[:, :3, 3]
    errors = np.asarray(errors, dtype=np.float64)
    a, b = top_view_axes(ref)
    names = "xyz"
    fig, ax = plt.subplots(figsize=(7, 7), dpi=100)
    try:
        ax.plot(ref[:, a], ref[:, b], "--", color="0.5", linewidth=1.2, label="ground truth")
        pts = est[:, [a, b]].reshape(-1, 1, 2)
        segs = np.concatenate([pts[:-1], pts[1:]], axis=1)
        seg_err = 0.5 * (errors[:-1] + errors[1:]) if len(errors) > 1 else errors
        lc = LineCollection(segs, cmap="viridis", linewidth=2.0, label="estimate (aligned)")
        lc.set_array(seg_err)
        lc.set_clim(float(errors.min()), float(max(errors.max(), errors.min() + 1e-12)))
        ax.add_collection(lc)
        ax.scatter(est[:1, a], est[:1, b], color="k", marker="o", s=25, zorder=3, label="start")
        bar = fig.colorbar(lc, ax=ax, fraction=0.046, pad=0.04)
        bar.set_label("ATE (m)")
        ax.set_xlabel(f"{names[a]} (m)")
        ax.set_ylabel(f"{names[b]} (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()
        ax.legend(loc="best")
        ax.set_title(title)
        ax.grid(True, linewidth=0.3)
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", bbox_inches="tight")
    finally:
        plt.close(fig)
    return Path(path)
