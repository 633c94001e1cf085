"""``check`` steps 1 and 2: the structure of a dump (no dataset needed) and, with ``--kitti``,
its frames and resolution against the dataset.

1. Structure: the dump reads; depth maps on one grid, finite, with valid pixels; poses are
   (N, 4, 4) rigid transforms (bottom row 0 0 0 1, rotation blocks with R^T R = I and det +1:
   not transposed, not Sim(3), not reflections); intrinsics in pixels, positive focal lengths,
   a principal point near the middle of the depth grid (else they are for another resolution,
   or normalised), a plausible field of view.
2. Dataset: the sequence exists, the dumped frames are frames of it, the depth grid has the
   images' aspect ratio (or a ``meta.json`` crop).

Each function appends ``Finding``s to ``findings`` and returns what the later steps need.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import numpy as np

from ...errors import InputError
from ...geometry.transforms import ROTATION_TOL
from .findings import Finding


def read_or_finding(findings: list, seq: str, what: str, func: Callable):
    """func() or None, an unreadable part becoming an error finding."""
    try:
        return func()
    except InputError as exc:
        findings.append(Finding("error", f"unreadable-{what}", exc.detail,
                                exc.fix or "write the dump as in docs/design.md section 2", seq,
                                where=exc.location))
        return None


def inspect_depth(dump, findings: list, seq: str, max_frames: int = 200) -> tuple | None:
    """Depth checks; returns the depth grid (Hd, Wd) or None when unusable."""
    from ...io.npz_members import load_member

    n = read_or_finding(findings, seq, "frames", lambda: len(dump))
    if n is None:
        return None
    if n == 0:
        findings.append(Finding("error", "empty", "the dump has no frames",
                                "write one depth map, pose and K per frame", seq))
        return None
    shape = read_or_finding(findings, seq, "depth", lambda: dump.depth_shape)
    if shape is None:
        return None
    if dump.is_npz:
        dtype = read_or_finding(findings, seq, "depth",
                                lambda: load_member(dump.path, "depth").dtype)
        if dtype is not None and dtype.kind != "f":
            findings.append(Finding("warning", "depth-dtype", f"depth is stored as {dtype}, "
                                    "read as metres", "store z-depth in metres as float32 "
                                    "(divide scaled integers by their scale)", seq))
    idx = np.arange(n) if not max_frames or n <= max_frames else np.unique(
        np.linspace(0, n - 1, max_frames).round().astype(int))
    empty, nonfinite, negative, pixels = 0, 0, 0, 0
    top_gt_bottom, rows_tested, maxima = 0, 0, []
    for i in idx:
        d = read_or_finding(findings, seq, "depth", lambda i=i: dump.depth(int(i)))
        if d is None:
            return None
        if d.shape != shape:
            findings.append(Finding("error", "depth-shape", f"depth of frame "
                                    f"{int(dump.frames[i])} is {d.shape[1]}x{d.shape[0]}, "
                                    f"frame {int(dump.frames[0])}'s {shape[1]}x{shape[0]}",
                                    "write every depth map on one grid", seq))
            return None
        finite = np.isfinite(d)
        valid = finite & (d > 0)
        pixels += d.size
        nonfinite += int(d.size - finite.sum())
        negative += int((finite & (d < 0)).sum())
        if not valid.any():
            empty += 1
            continue
        maxima.append(float(d[valid].max()))
        third = max(1, d.shape[0] // 3)
        top, bottom = d[:third], d[-third:]
        vt, vb = valid[:third], valid[-third:]
        if vt.sum() > 0.3 * vt.size and vb.sum() > 0.3 * vb.size:
            rows_tested += 1
            top_gt_bottom += int(np.median(top[vt]) > np.median(bottom[vb]))
    n_seen = len(idx)
    if empty == n_seen:
        findings.append(Finding("error", "depth-empty", "no frame has a valid depth pixel "
                                "(> 0 and finite)", "write positive z-depth in metres", seq))
        return None
    if empty:
        findings.append(Finding("warning", "depth-empty-frames", f"{empty} of {n_seen} "
                                "inspected frames have no valid depth pixel",
                                "check those frames' depth maps", seq))
    if nonfinite > 0.01 * pixels:
        findings.append(Finding("warning", "depth-nonfinite", f"{nonfinite / pixels:.1%} of "
                                "the depth pixels are NaN or inf (treated as invalid)",
                                "write 0 where the model has no depth", seq))
    if negative:
        findings.append(Finding("warning", "depth-negative", f"{negative} negative depth "
                                "pixels (treated as invalid)", "write z-depth (positive, "
                                "metres), not signed or log depth", seq))
    if maxima and max(maxima) <= 1.0:
        findings.append(Finding("warning", "depth-range", "every depth value is <= 1: "
                                "normalised depth or inverse depth?",
                                "write z-depth in metres (or the pose translations' unit)",
                                seq))
    if rows_tested >= 3 and top_gt_bottom <= 0.2 * rows_tested:
        farther = rows_tested - top_gt_bottom
        findings.append(Finding("warning", "depth-grows-downwards", f"in {farther} of "
                                f"{rows_tested} frames the bottom third is "
                                "farther than the top third (the ground near the camera should"
                                " be near): disparity or inverse depth?",
                                "write z-depth = focal * baseline / disparity (or 1 / inverse "
                                "depth)", seq))
    findings.append(Finding("ok", "depth", f"{n} depth maps of {shape[1]}x{shape[0]}", None,
                            seq))
    return shape


def inspect_poses(poses: np.ndarray, findings: list, seq: str) -> bool:
    """Rigid-transform checks of T_world_cam (N, 4, 4) float64; True when usable."""
    n = poses.shape[0]
    bottom = poses[:, 3]
    if not np.allclose(bottom, [0, 0, 0, 1], atol=1e-6):
        if np.allclose(poses[:, :3, 3], 0) and np.allclose(poses[:, 3, 3], 1) \
                and np.abs(poses[:, 3, :3]).max() > 1e-6:
            findings.append(Finding("error", "poses-transposed", "the translations sit in the "
                                    "bottom row: the 4x4 poses are transposed",
                                    "transpose every 4x4 pose", seq))
        else:
            findings.append(Finding("error", "poses-bottom-row", "pose bottom rows are not "
                                    "(0, 0, 0, 1)", "write 4x4 rigid transforms "
                                    "[[R, t], [0, 0, 0, 1]]", seq))
        return False
    R = poses[:, :3, :3]
    det = np.linalg.det(R)
    if (det <= 0).any():
        k = int((det <= 0).sum())
        findings.append(Finding("error", "poses-reflection", f"{k} of {n} rotation blocks have "
                                "det <= 0 (a reflection: a flipped axis or left-handed frame)",
                                "write right-handed rotations (det +1)", seq))
        return False
    scale = np.cbrt(det)
    Rn = R / scale[:, None, None]
    gram = np.abs(np.einsum("nji,njk->nik", Rn, Rn) - np.eye(3)).max(axis=(1, 2))
    if gram.max() > ROTATION_TOL:
        findings.append(Finding("error", "poses-not-rotations", f"rotation blocks are not "
                                f"rotations (max |R^T R - I| = {gram.max():.2g})",
                                "write orthonormal rotations (row-major 3x4 [R | t])", seq))
        return False
    if np.abs(scale - 1).max() > 1e-3:
        findings.append(Finding("error", "poses-sim3", f"rotation blocks carry a scale "
                                f"(Sim(3) poses, s = {np.median(scale):.4g})", "divide each "
                                "rotation block by its scale (the cube root of its det)", seq))
        return False
    if np.allclose(poses, np.eye(4), atol=1e-9) and n > 1:
        findings.append(Finding("warning", "poses-identity", "every pose is the identity",
                                "write the predicted camera-to-world poses", seq))
    findings.append(Finding("ok", "poses", f"{n} rigid camera poses", None, seq))
    return True


def inspect_intrinsics(K: np.ndarray, grid_hw: tuple[int, int], findings: list,
                       seq: str) -> bool:
    """K (N, 3, 3) float64 against the depth grid (Hd, Wd); True when usable as written."""
    Hd, Wd = grid_hw
    if not np.allclose(K[:, 2], [0, 0, 1], atol=1e-6) or not np.allclose(K[:, 1, 0], 0) \
            or not np.allclose(K[:, 2, :2], 0):
        findings.append(Finding("error", "intrinsics-layout", "intrinsics are not upper "
                                "triangular with a last row (0, 0, 1)",
                                "write K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] in pixels",
                                seq))
        return False
    fx, fy, cx, cy = K[:, 0, 0], K[:, 1, 1], K[:, 0, 2], K[:, 1, 2]
    if (fx <= 0).any() or (fy <= 0).any():
        findings.append(Finding("error", "intrinsics-focal", "focal lengths must be positive",
                                "write fx, fy > 0 in pixels", seq))
        return False
    f, c_x, c_y = float(np.median(fx)), float(np.median(cx)), float(np.median(cy))
    if f < 10 and abs(c_x) <= 2 and abs(c_y) <= 2:
        findings.append(Finding("error", "intrinsics-normalised", f"intrinsics look normalised "
                                f"(fx = {f:.3g}, cx = {c_x:.3g}, cy = {c_y:.3g}); K must be "
                                f"in pixels of the {Wd}x{Hd} depth grid",
                                f"multiply the first row of K by {Wd} and the second by {Hd}",
                                seq))
        return False
    rx, ry = (c_x + 0.5) / (Wd / 2.0), (c_y + 0.5) / (Hd / 2.0)
    ok = True
    if not (0.6 <= rx <= 1.5 and 0.6 <= ry <= 1.5):
        if abs(rx / ry - 1) < 0.2:
            r = math.sqrt(rx * ry)
            nice = 2.0 ** round(math.log2(1 / r))
            factor = nice if abs(1 / r / nice - 1) < 0.05 else 1 / r
            findings.append(Finding("error", "intrinsics-resolution", f"the principal point "
                                    f"({c_x:.1f}, {c_y:.1f}) sits at {r:.2f}x the centre of "
                                    f"the {Wd}x{Hd} depth grid: K is for a grid of about "
                                    f"{Wd * r:.0f}x{Hd * r:.0f}",
                                    f"scale fx, fy, cx, cy by {factor:.3g} to the depth grid "
                                    f"(docs/design.md section 2: K is for the depth grid)", seq))
        else:
            findings.append(Finding("error", "intrinsics-principal-point", f"the principal "
                                    f"point ({c_x:.1f}, {c_y:.1f}) is far from the centre of "
                                    f"the {Wd}x{Hd} depth grid", "write cx, cy in pixels of "
                                    "the depth grid (x = column, y = row)", seq))
        ok = False
    fov = math.degrees(2 * math.atan(Wd / (2 * f)))
    if ok and not 10 <= fov <= 160:
        findings.append(Finding("warning", "intrinsics-fov", f"horizontal field of view "
                                f"{fov:.1f} deg for fx = {f:.1f} px on {Wd} px",
                                "check that fx is in pixels of the depth grid", seq))
    if ok and not 0.8 <= float(np.median(fx / fy)) <= 1.25:
        findings.append(Finding("warning", "intrinsics-aspect", f"fx / fy = "
                                f"{np.median(fx / fy):.3g} (non-square pixels)",
                                "check that fx and fy are not swapped and K matches the "
                                "depth grid's resize", seq))
    if ok:
        findings.append(Finding("ok", "intrinsics", f"fx {f:.1f} px, principal point "
                                f"({c_x:.1f}, {c_y:.1f}) on {Wd}x{Hd} (fov {fov:.0f} deg)",
                                None, seq))
    return ok


def inspect_dataset(dump, kitti: Path, grid_hw, findings: list, seq: str) -> dict | None:
    """Frames and resolution against ``kitti``; returns {frame: image path} when usable."""
    from ...datasets.kitti import KittiDataset
    from ...io.images import read_rgb

    sequence = read_or_finding(findings, seq, "dataset",
                               lambda: KittiDataset(kitti).sequence(seq))
    paths = None if sequence is None else read_or_finding(findings, seq, "dataset",
                                                          lambda: sequence.images)
    if paths is None:
        return None
    n_data = read_or_finding(findings, seq, "dataset", lambda: sequence.n_frames)
    frames = np.asarray(dump.frames)
    bad = [int(f) for f in frames if f < 0 or f >= (n_data or 0) or int(f) not in paths]
    if bad:
        findings.append(Finding("error", "frames-outside", f"{len(bad)} dumped frames are not "
                                f"frames of sequence {seq} ({n_data} frames), e.g. {bad[0]}",
                                "index frames from 0 like the dataset (frames.txt)", seq))
        return None
    if len(frames) < (n_data or 0):
        findings.append(Finding("info", "frames-subset", f"the dump covers {len(frames)} of "
                                f"{n_data} frames", None, seq))
    image = read_rgb(paths[int(frames[0])])
    H, W = image.shape[:2]
    crop = dump.meta.get("crop")
    cw, ch = (float(crop[2]), float(crop[3])) if crop else (float(W), float(H))
    aspect_img, aspect_grid = cw / ch, grid_hw[1] / grid_hw[0]
    if abs(aspect_grid / aspect_img - 1) > 0.03:
        findings.append(Finding("warning", "resolution-aspect", f"the depth grid "
                                f"{grid_hw[1]}x{grid_hw[0]} (aspect {aspect_grid:.3f}) is not "
                                f"a resize of the {'crop' if crop else 'image'} {cw:.0f}x"
                                f"{ch:.0f} (aspect {aspect_img:.3f})",
                                'write meta.json {"crop": [x0, y0, w, h]} for a cropped grid',
                                seq))
    findings.append(Finding("ok", "dataset", f"{len(frames)} frames of sequence {seq}, images "
                            f"{W}x{H}", None, seq))
    return paths


