"""Pictures of kitti-seg's diagnostics (``--save-vis DIR``): the geometry ladder as bars
(``DIR/ladder.png``) and coverage (``DIR/coverage.png``: the histogram of views per scored
point, mIoU by LiDAR depth and by view count). Drawn from a result's metrics alone."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from .render_png import pyplot, save_figure
from ..io.tables import signed_points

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
            else f"\ngeometry loss = mIoU(lidar) - mIoU(pred) = {signed_points(geometry_loss)} "
            "points")
    ax.set_title(f"{title or 'kitti-seg geometry ladder'}{loss}", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


MIN_BIN_POINTS = 100  # coverage bins with fewer scored points are greyed out (too few to read)


def bin_order(name: str) -> float:
    """Sort key of a coverage bin name ("1", "2-4", "10+", "0-10 m", ">40 m"): its lower
    bound, so that bins read in order even after a JSON file sorted their keys."""
    import re

    match = re.search(r"\d+(\.\d+)?", name)
    return float(match.group(0)) if match else float("inf")


def save_coverage_png(path: str | Path, coverage: dict, title: str = "",
                      min_points: int = MIN_BIN_POINTS) -> Path:
    """Three panels: scored points per number of views that counted (0 = none), and mIoU and
    overall accuracy (%) per LiDAR-depth bin and per view-count bin, each bin labelled with its
    points; a bin of fewer than ``min_points`` points is greyed out (its values are noise:
    2 points can score 100 %).

    coverage: a result's ``metrics.coverage`` (views_histogram, by_range, by_views, ...).
    """
    from matplotlib.patches import Patch

    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(12.0, 3.8), dpi=110)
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
        bins: Sequence[str] = sorted(coverage[key], key=bin_order)
        xs = np.arange(len(bins))
        counts = [int(coverage[key][b]["n_points"]) for b in bins]
        few = [n < min_points for n in counts]
        for offset, metric, colour, name in ((-0.2, "miou", "#55a868", "mIoU"),
                                             (0.2, "overall_acc", "#8172b3", "overall acc.")):
            values = [_pct(coverage[key][b].get(metric)) for b in bins]
            ax.bar(xs + offset, np.nan_to_num(values), 0.38,
                   color=["#c8c8c8" if f else colour for f in few])
            for x, v in zip(xs + offset, values):
                ax.text(x, (0 if np.isnan(v) else v) + 1, "n/a" if np.isnan(v) else f"{v:.0f}",
                        ha="center", va="bottom", fontsize=6)
        ax.set_xticks(xs, [f"{b}\n{n} pts{' (few)' if f else ''}"
                           for b, n, f in zip(bins, counts, few)], fontsize=7)
        ax.set_xlabel(label, fontsize=8)
        ax.set_ylabel("%")
        ax.set_ylim(0, 130)
        ax.legend(handles=[Patch(color="#55a868", label="mIoU"),  # not the first bar's grey
                           Patch(color="#8172b3", label="overall acc."),
                           Patch(color="#c8c8c8", label=f"< {min_points} points")],
                  fontsize=6, loc="upper center", ncol=3)
        ax.set_title(f"mIoU and overall accuracy by {label.split(' in ')[0]}", fontsize=9)
    fig.suptitle(f"{title or 'kitti-seg coverage'}\nbins under {min_points} points in grey "
                 "(too few to read)", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def class_iou(per_class: Sequence[Mapping]) -> dict[str, float | None]:
    """class name -> IoU (fraction; None = undefined) from a result's ``per_class`` rows."""
    out = {}
    for row in per_class:
        name = row.get("name", row.get("class"))
        out[str(name)] = row.get("iou")
    return out


def save_class_iou_png(path: str | Path, groups: Mapping[str, Sequence[Mapping]],
                       title: str = "") -> Path:
    """Per-class IoU (%) bars (mmseg's per-class table drawn), one group of bars per class and
    one bar per result side by side; a class whose IoU is undefined (no point of it in the
    ground truth or the prediction) is marked "n/a" at its foot instead of drawn as 0.

    groups: result name -> its ``per_class`` rows ({"name", "iou", ...}); classes matched by
    name, in the order they first appear.
    """
    plt = pyplot()
    tables = {name: class_iou(rows) for name, rows in groups.items()}
    classes: list[str] = []
    for t in tables.values():
        classes += [c for c in t if c not in classes]
    n, k = len(classes), max(len(tables), 1)
    width = 0.84 / k
    fig, ax = plt.subplots(figsize=(min(max(8.0, 0.12 * n * k + 3.0), 14.0), 4.2), dpi=110)
    colours = plt.get_cmap("tab10")
    for j, (name, t) in enumerate(tables.items()):
        xs = np.arange(n) + (j - (k - 1) / 2) * width
        values = [_pct(t.get(c)) for c in classes]
        ax.bar(xs, np.nan_to_num(values), width * 0.92, color=colours(j % 10),
               label=name or "IoU")
        for x, v in zip(xs, values):
            if np.isnan(v):
                ax.text(x, 1, "n/a", rotation=90, ha="center", va="bottom", fontsize=6,
                        color="0.35")
            elif k <= 2 or v < 0.5:  # a zero is written: an empty slot would read as n/a
                ax.text(x, v + 1, f"{v:.0f}", ha="center", va="bottom", fontsize=6)
    ax.set_xticks(range(n), classes, rotation=45, ha="right", fontsize=8)
    ax.set_xlim(-0.6, n - 0.4)
    ax.set_ylim(0, 105)
    ax.set_ylabel("IoU (%)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0),
              title="n/a: undefined (no point of the class)", title_fontsize=7)
    ax.set_title(title or "per-class IoU", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)
