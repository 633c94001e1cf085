"""What ``vlrc-eval query`` writes: cloud.npz, per-query PLY files and pictures
(docs/query.md, "Outputs")."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np


def slug(text: str) -> str:
    """A file-name-safe form of a query: lower case, runs of other characters as '-'."""
    s = re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")
    return (s or "query")[:60]


def write_outputs(job, out: Path, queries, scores, centres, colour, voxel_labels, frames,
                  sq, image_path) -> None:
    """Write cloud.npz, every query's PLY files and (with ``job.pictures``) its pictures.

    job: the ``QueryJob``; frames: its lifted frames (``query._Frame``); sq: the dump's views
    (io/dump_views.py ``DumpViews``); image_path(frame): the frame's image; scores (Q, M), centres (M, 3), colour (M, 3) uint8, voxel_labels (M,)
    uint8 or None."""
    from ...io.atomic import atomic_path
    from ...io.pointclouds import write_ply
    from ...vis.render_png import scalar_colours, value_range
    from ...io.images import read_rgb

    config = job.config
    arrays = {"points": centres.astype(np.float32), "rgb": colour,
              "scores": scores.astype(np.float32), "queries": np.array(queries)}
    if voxel_labels is not None:
        arrays["labels"] = voxel_labels
    with atomic_path(out / "cloud.npz") as tmp:
        np.savez(tmp, **arrays)
    pictures = job.pictures
    camera = None
    if pictures:
        from ...vis.figures import save_heat_overlay_png, save_query_panel
        from ...vis.render_png import render_cloud, save_cloud_png

        poses = np.stack([sq.poses[sq.entry(f.frame)] for f in frames])
        Ks = np.stack([sq.view(f.frame, with_depth=False).K for f in frames])
        depth_hw = sq.depth_hw
        camera = save_cloud_png(out / "cloud_rgb.png", centres, colours=colour,
                                title=f"sequence {job.sequence}: predicted cloud "
                                f"({len(centres)} points, voxel {config.voxel:g} m), "
                                f"frames {frames[0].frame}..{frames[-1].frame}",
                                poses=poses, K=Ks, frame_hw=depth_hw)
        if voxel_labels is not None:
            save_cloud_png(out / "cloud_labels.png", centres, labels=voxel_labels,
                           title=f"sequence {job.sequence}: labels of the cloud (majority of "
                           "each voxel's pixels)", camera=camera, poses=poses, K=Ks,
                           frame_hw=depth_hw)
    score_name = "cos(f3D, t_q)" if config.score == "cosine" else "LERF relevancy"
    for qi, q in enumerate(queries):
        folder = out / slug(q)
        s = scores[qi]
        if config.score == "relevancy":
            vmin, vmax = 0.0, 1.0  # LERF's range; 0.5 = no better than a negative
        else:
            vmin, vmax = value_range(s)  # 2nd..98th percentile, widened to show tau
        vmin, vmax = min(vmin, config.tau - 0.05), max(vmax, config.tau + 0.05)
        write_ply(folder / "heat.ply", centres, colors=scalar_colours(s, vmin, vmax))
        sel = s > config.tau
        write_ply(folder / "mask.ply", centres[sel], colors=colour[sel],
                  labels=voxel_labels[sel] if voxel_labels is not None else None)
        if not pictures:
            continue
        save_cloud_png(folder / "cloud.png", centres, values=s, value_label=score_name,
                       vmin=vmin, vmax=vmax, tau=config.tau, camera=camera, poses=poses,
                       K=Ks, frame_hw=depth_hw,
                       title=f'"{q}": {score_name} over the cloud, {int(sel.sum())} of '
                       f"{len(s)} points above tau = {config.tau:g}")
        for f in frames:
            heat = frame_heat(f, s, sq, config.stride)
            rgb = read_rgb(image_path(f.frame))
            save_heat_overlay_png(folder / "frames" / f"{f.frame:06d}.png", rgb, heat,
                                  f'"{q}" in frame {f.frame:06d} (each pixel: its voxel\'s '
                                  f"{config.score}; white outline: above tau)",
                                  vmin=vmin, vmax=vmax, value_label=score_name, tau=config.tau)
        mid = frames[len(frames) // 2]
        rgb = read_rgb(image_path(mid.frame))
        picture, _, _ = render_cloud(centres, scalar_colours(s, vmin, vmax), camera=camera,
                                     poses=poses, K=Ks, frame_hw=depth_hw)
        save_query_panel(folder / "panel.png", rgb, picture,
                         frame_heat(mid, s, sq, config.stride),
                         sq.dump.depth(sq.entry(mid.frame)), q, vmin=vmin, vmax=vmax,
                         value_label=score_name, tau=config.tau,
                         frame_label=f"{job.sequence}/{mid.frame:06d}")


def frame_heat(f, scores: np.ndarray, sq, stride: int) -> np.ndarray:
    """(H, W) float64: each image pixel shows the score of the voxel of its nearest lifted
    depth-grid cell (NaN where that cell was not lifted)."""
    H, W = sq.image_hw
    hd, wd = sq.depth_hw
    gh, gw = -(-hd // stride), -(-wd // stride)
    grid = np.full((gh, gw), np.nan)
    grid[f.cells[:, 1] // stride, f.cells[:, 0] // stride] = scores[f.voxel]
    v, u = np.mgrid[0:H, 0:W]
    xm, ym = sq.to_depth.to_map(u.astype(np.float64), v.astype(np.float64))
    col = np.round(xm / stride).astype(np.int64)
    row = np.round(ym / stride).astype(np.int64)
    inside = (col >= 0) & (col < gw) & (row >= 0) & (row < gh)
    heat = np.full((H, W), np.nan)
    heat[inside] = grid[row[inside], col[inside]]
    return heat
