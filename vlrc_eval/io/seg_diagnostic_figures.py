"""Pictures of kitti-seg's diagnostics (``--save-vis DIR``): the geometry ladder as bars
(``DIR/ladder.png``) and coverage (``DIR/coverage.png``: the histogram of views per scored
point, mIoU by LiDAR depth and by view count). Drawn from a result's metrics alone."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from .render_png import pyplot, save_figure

RUNG_COLOURS = {"pred": "#4c72b0", "gt-poses": "#dd8452", "lidar": "#55a868"}


def _pct(value) -> float:
    return np.nan if value is None else 100.0 * float(value)


def save_ladder_png(path: str | Path, ladder: Mapping[str, dict],
                    geometry_loss: float | None, title: str = "",
                    groups: Mapping[str, Mapping[str, dict]] | None = None) -> Path:
    """Bars of mIoU (%) per rung, labelled with their values; ``groups`` (name -> ladder),
    when given, draws one group of bars per name (e.g. one per dump) instead.

    ladder: rung -> {"miou": fraction or None, ...} (a result's ``metrics.ladder``).
    """
    plt = pyplot()
    groups = dict(groups) if groups else {"": ladder}
    rungs = [r for r in ("pred", "gt-poses", "lidar") if any(r in g for g in groups.values())]
    n_groups = len(groups)
    width = 0.8 / max(len(rungs), 1)
    fig, ax = plt.subplots(figsize=(max(5.5, 0.55 * n_groups * len(rungs) + 2.5), 3.8), dpi=110)
    for j, rung in enumerate(rungs):
        xs = np.arange(n_groups) + (j - (len(rungs) - 1) / 2) * width
        values = [_pct(g.get(rung, {}).get("miou")) for g in groups.values()]
        bars = ax.bar(xs, np.nan_to_num(values), width * 0.92, color=RUNG_COLOURS[rung],
                      label=rung)
        for bar, v in zip(bars, values):
            ax.text(bar.get_x() + bar.get_width() / 2, (0 if np.isnan(v) else v) + 1,
                    "n/a" if np.isnan(v) else f"{v:.1f}", ha="center", va="bottom", fontsize=8)
    if n_groups > 1:
        ax.set_xticks(range(n_groups), list(groups), rotation=20, ha="right", fontsize=8)
    else:
        ax.set_xticks([])
    ax.set_ylabel("mIoU (%)")
    ax.set_ylim(0, 105)
    ax.legend(title="geometry", fontsize=8, title_fontsize=8, loc="upper left",
              bbox_to_anchor=(1.0, 1.0))
    loss = ("" if geometry_loss is None or n_groups > 1
            else f"\ngeometry loss = mIoU(lidar) - mIoU(pred) = {100 * geometry_loss:.1f} points")
    ax.set_title(f"{title or 'kitti-seg geometry ladder'}{loss}", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def save_coverage_png(path: str | Path, coverage: dict, title: str = "") -> Path:
    """Three panels: scored points per number of views that counted (0 = none), and mIoU
    (%) per LiDAR-depth bin and per view-count bin, each bar labelled with its points.

    coverage: a result's ``metrics.coverage`` (views_histogram, by_range, by_views, ...).
    """
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(11.0, 3.4), dpi=110)
    hist = np.asarray(coverage["views_histogram"])
    axes[0].bar(np.arange(len(hist)), hist, color="#4c72b0")
    axes[0].set_xticks(np.arange(len(hist)))
    axes[0].set_xlabel("views that counted")
    axes[0].set_ylabel("scored points")
    share = coverage.get("target_only_share")
    axes[0].set_title("views per scored point" + ("" if share is None else
                                                  f"\n{100 * share:.1f} % seen by the target "
                                                  "alone"), fontsize=9)
    for ax, key, label in ((axes[1], "by_range", "LiDAR depth in camera 2"),
                           (axes[2], "by_views", "views that counted")):
        bins: Sequence[str] = list(coverage[key])
        values = [_pct(coverage[key][b]["miou"]) for b in bins]
        counts = [coverage[key][b]["n_points"] for b in bins]
        bars = ax.bar(range(len(bins)), np.nan_to_num(values), color="#55a868")
        for bar, v, n in zip(bars, values, counts):
            ax.text(bar.get_x() + bar.get_width() / 2, (0 if np.isnan(v) else v) + 1,
                    f"{'n/a' if np.isnan(v) else f'{v:.1f}'}\n{n} pts", ha="center",
                    va="bottom", fontsize=7)
        ax.set_xticks(range(len(bins)), bins, fontsize=8)
        ax.set_xlabel(label)
        ax.set_ylabel("mIoU (%)")
        ax.set_ylim(0, 115)
        ax.set_title(f"mIoU by {label.split(' in ')[0]}", fontsize=9)
    fig.suptitle(title or "kitti-seg coverage", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)
