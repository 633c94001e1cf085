"""``vlrc-eval check``: the dump doctor. Validates a prediction dump, then tests the classic
convention mistakes by scoring the alternatives with the consistency scores.

1. Structure (no dataset needed): the dump reads; depth maps on one grid, finite, with valid
   pixels; poses are (N, 4, 4) rigid transforms (bottom row 0 0 0 1, rotation blocks with
   R^T R = I and det +1: not transposed, not Sim(3), not reflections); intrinsics in pixels,
   positive focal lengths, a principal point near the middle of the depth grid (else they are
   for another resolution, or normalised), a plausible field of view.
2. Dataset (``--kitti``): the sequence exists, the dumped frames are frames of it, the depth
   grid has the images' aspect ratio (or a ``meta.json`` crop).
3. Conventions: on a few frame pairs spread over the sequence, the consistency of the dump as
   written -- photometric on the ``--kitti`` images (a ``--model`` adds the feature score), or
   without images the depth agreement between views -- is compared with that of each single fix -- poses inverted (world-to-camera given), OpenGL
   camera axes (y up, z back), depth inverted (disparity / inverse depth given), intrinsics
   scaled by 2 or 1/2 (another resolution), de-normalised, or scaled from the image to the
   depth grid. Each is scored at its best depth scale (a log search: scale is free in
   disparity, and a uniform depth/translation scale leaves the warp unchanged). A fix that
   lowers the score by more than ``margin`` is applied and the search repeats (so two mistakes
   at once are found); the fixes applied are the findings.

Every finding has a severity (``error`` makes the dump unusable: exit code 1), a code, a
one-line message and the one-line fix.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..errors import ConfigError, InputError
from ..geometry.lifting import ViewGeometry
from ..geometry.pinhole import GridMap
from ..geometry.transforms import invert_se3
from ..io.tables import Column
from ..metrics import consistency as cm
from ..schema import Result
from .provenance import list_record

SEVERITIES = ("error", "warning", "info", "ok")
OPENGL = np.diag([1.0, -1.0, -1.0, 1.0])  # OpenCV <-> OpenGL camera axes (its own inverse)
MIN_COVERAGE = 0.25  # a hypothesis must map this share of valid pixels into the other view
MAX_GRID_PIXELS = 24000  # pixels scored per pair in the convention tests (stride chosen so)


@dataclass(frozen=True)
class Finding:
    """One thing ``check`` found. severity: error | warning | info | ok. where: the file (and
    line) the finding is about when it is not the dump as a whole."""

    severity: str
    code: str
    message: str
    fix: str | None = None
    sequence: str | None = None
    where: str | None = None

    def text(self) -> str:
        """The message with its file in front (as the table shows it)."""
        return f"{self.where}: {self.message}" if self.where else self.message

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class CheckConfig:
    """test_pairs: frame pairs per sequence for the convention tests; gap: their frame
    distance; margin: how much lower (relative) a fix's score must be to count as a finding;
    max_frames: depth maps inspected per sequence (evenly spread; 0 = all)."""

    test_pairs: int = 6
    gap: int = 1
    margin: float = 0.15
    max_frames: int = 200
    conventions: bool = True

    def validate(self) -> None:
        if self.test_pairs < 1:
            raise ConfigError(where="--test-pairs", expected="at least 1 pair",
                              found=str(self.test_pairs), fix="pass --test-pairs 6")
        if self.gap < 1:
            raise ConfigError(where="--gap", expected="a frame gap of at least 1",
                              found=str(self.gap), fix="pass --gap 1")
        if not 0.0 < self.margin < 1.0:
            raise ConfigError(where="--margin", expected="a relative margin in (0, 1)",
                              found=str(self.margin), fix="pass --margin 0.15")


@dataclass(frozen=True)
class CheckJob:
    pred: Path
    kitti: Path | None = None
    sequences: tuple[str, ...] | None = None
    model: Path | None = None
    cache: Path | None = None
    device: str = "cpu"
    config: CheckConfig = field(default_factory=CheckConfig)


def job_from_options(pred, *, kitti=None, sequences=None, model=None, cache=None, device="cpu",
                     test_pairs=6, gap=1, margin=0.15, max_frames=200,
                     no_conventions=False) -> CheckJob:
    """The Job of ``vlrc-eval check`` from its options (plain values)."""
    from .options import as_path, check_choice, parse_sequences

    config = CheckConfig(test_pairs=test_pairs, gap=gap, margin=margin, max_frames=max_frames,
                         conventions=not no_conventions)
    config.validate()
    return CheckJob(pred=Path(pred), kitti=as_path(kitti), sequences=parse_sequences(sequences),
                    model=as_path(model), cache=as_path(cache),
                    device=check_choice("--device", device, ("cpu", "cuda")), config=config)


# --- 1. structure ----------------------------------------------------------------------------
def _read(findings: list, seq: str, what: str, func: Callable):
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
    from ..io.npz_members import load_member

    n = _read(findings, seq, "frames", lambda: len(dump))
    if n is None:
        return None
    if n == 0:
        findings.append(Finding("error", "empty", "the dump has no frames",
                                "write one depth map, pose and K per frame", seq))
        return None
    shape = _read(findings, seq, "depth", lambda: dump.depth_shape)
    if shape is None:
        return None
    if dump.is_npz:
        dtype = _read(findings, seq, "depth", lambda: load_member(dump.path, "depth").dtype)
        if dtype is not None and dtype.kind != "f":
            findings.append(Finding("warning", "depth-dtype", f"depth is stored as {dtype}, "
                                    "read as metres", "store z-depth in metres as float32 "
                                    "(divide scaled integers by their scale)", seq))
    idx = np.arange(n) if not max_frames or n <= max_frames else np.unique(
        np.linspace(0, n - 1, max_frames).round().astype(int))
    empty, nonfinite, negative, pixels = 0, 0, 0, 0
    top_gt_bottom, rows_tested, maxima = 0, 0, []
    for i in idx:
        d = _read(findings, seq, "depth", lambda i=i: dump.depth(int(i)))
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
    if gram.max() > 1e-3:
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
    from ..io.kitti import image_paths, sequence_length
    from ..models.scoring import read_rgb

    paths = _read(findings, seq, "dataset", lambda: image_paths(kitti, seq))
    if paths is None:
        return None
    n_data = _read(findings, seq, "dataset", lambda: sequence_length(kitti, seq))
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


# --- 3. conventions ----------------------------------------------------------------------------
STEPS = {
    "invert-poses": ("poses-inverted", "poses inverted"),
    "opengl": ("opengl-axes", "OpenGL axes"),
    "inverse-depth": ("depth-is-disparity", "depth inverted"),
    "K*2": ("intrinsics-resolution", "K x 2"),
    "K/2": ("intrinsics-resolution", "K x 1/2"),
    "K-pixels": ("intrinsics-normalised", "K de-normalised"),
    "K-to-grid": ("intrinsics-image-grid", "K image -> grid"),
}
EXCLUSIVE = [{"K*2", "K/2", "K-pixels", "K-to-grid"}]


ORDER = ("invert-poses", "opengl", "inverse-depth", "K*2", "K/2", "K-pixels", "K-to-grid")


def canonical(steps: Sequence[str]) -> tuple:
    """Fixes in the order they are applied: a pose is inverted before its camera axes are
    converted (``inverse(T) @ diag(1, -1, -1, 1)``; the other order only flips the world)."""
    return tuple(sorted(set(steps), key=ORDER.index))


def apply_steps(view: ViewGeometry, steps: Sequence[str], scale: float,
                to_grid: GridMap | None = None) -> ViewGeometry:
    """The view with the fixes ``steps`` applied (in :func:`canonical` order) and its depth
    multiplied by ``scale``."""
    T, K, d = view.T_world_cam, np.asarray(view.K, np.float64), view.depth
    for step in canonical(steps):
        if step == "invert-poses":
            T = invert_se3(T)
        elif step == "opengl":
            T = T @ OPENGL
        elif step == "inverse-depth":
            with np.errstate(divide="ignore", invalid="ignore"):
                d = np.where(np.isfinite(d) & (d > 0), 1.0 / d, 0.0)
        elif step == "K*2":
            K = GridMap(0.0, 0.0, 2.0, 2.0).scale_K(K)
        elif step == "K/2":
            K = GridMap(0.0, 0.0, 0.5, 0.5).scale_K(K)
        elif step == "K-pixels":
            h, w = view.depth.shape
            K = np.diag([float(w), float(h), 1.0]) @ K
        elif step == "K-to-grid":
            K = to_grid.scale_K(K)
    if scale != 1.0:
        d = d * scale
    return replace(view, T_world_cam=T, K=K, depth=np.asarray(d, dtype=np.float32))


@dataclass
class PairData:
    """One test pair: the dump's geometry of both frames, the source's image and features,
    and the target's samples (:func:`metrics.consistency.prepare_target`)."""

    target: ViewGeometry
    source: ViewGeometry
    prepared: cm.TargetSamples
    image_s: np.ndarray
    features_s: object = None


def evaluate(pairs: Sequence[PairData], steps: Sequence[str], scale: float,
             to_grid: GridMap | None = None, geometric: bool = False) -> dict:
    """Pooled scores of ``pairs`` under a hypothesis: {vlrc, photometric, geometric, coverage,
    objective}.

    objective: the photometric score (mean with the feature score when features are given),
    or with ``geometric`` (no images) the depth-agreement score; inf when fewer than
    MIN_COVERAGE of the valid pixels land in the other view.
    """
    sums = cm.add_sums(
        cm.score_pair(apply_steps(p.target, steps, scale, to_grid),
                      apply_steps(p.source, steps, scale, to_grid), prepared=p.prepared,
                      image_s=p.image_s, features_s=p.features_s, geometric=geometric)
        for p in pairs)
    s = cm.scores_from_sums(sums)
    parts = ([s["geometric"]] if geometric else [s["photometric"], s["vlrc"]])
    parts = [v for v in parts if v is not None]
    objective = float(np.mean(parts)) if parts else math.inf
    if s["coverage"] is None or s["coverage"] < MIN_COVERAGE:
        objective = math.inf
    return {**s, "objective": objective}


def best_scale(pairs, steps, to_grid, centre: float, half_range: int,
               geometric: bool = False) -> tuple:
    """(scale, scores): log search of the depth scale, factors 4^k around ``centre`` with
    2|k| <= half_range, then refined at steps of 2, 2^(1/2) and 2^(1/4)."""
    cache: dict = {}

    def at(logc: float) -> dict:
        key = round(logc, 6)
        if key not in cache:
            cache[key] = evaluate(pairs, steps, centre * 2.0 ** logc, to_grid, geometric)
        return cache[key]

    def rank(k: float) -> tuple:
        return at(k)["objective"], abs(k)

    best = float(min(range(-half_range, half_range + 1, 2), key=rank))
    for step in (1.0, 0.5, 0.25):
        best = min((best - step, best, best + step), key=rank)
    return centre * 2.0 ** best, at(best)


def search_conventions(pairs: Sequence[PairData], config: CheckConfig,
                       to_grid: GridMap | None, looks_normalised: bool, seq: str,
                       findings: list, geometric: bool = False) -> dict:
    """Greedy search over the fixes of STEPS; findings for each fix applied. Returns the
    scores of every hypothesis tried (for the JSON)."""
    candidates = ["invert-poses", "opengl", "inverse-depth"]
    # a K fix is tried only where it puts the principal point near the grid's centre: a
    # centred K is not for another resolution, whatever else is wrong with the dump
    view = pairs[0].target
    for step in ("K*2", "K/2", "K-pixels", "K-to-grid"):
        if step == "K-pixels" and not looks_normalised:
            continue
        if step == "K-to-grid" and (to_grid is None or to_grid.is_identity):
            continue
        if step == "K-pixels" or _centred(apply_steps(view, [step], 1.0, to_grid)):
            candidates.append(step)
    valid = np.concatenate([p.target.depth[np.isfinite(p.target.depth) & (p.target.depth > 0)]
                            for p in pairs])
    depth_median = float(np.median(valid)) if valid.size else 1.0
    tried: dict = {}

    def score(steps: tuple) -> tuple:
        key = "+".join(steps) or "as-is"
        if key not in tried:
            inverse = "inverse-depth" in steps
            centre = depth_median ** 2 if inverse else 1.0
            c, s = best_scale(pairs, steps, to_grid, centre, 10 if inverse else 4, geometric)
            tried[key] = {**s, "scale": c, "steps": list(steps)}
        return tried[key]

    def allowed(steps) -> bool:
        return all(len(group & set(steps)) <= 1 for group in EXCLUSIVE)

    def objective(steps) -> float:
        return score(canonical(steps))["objective"]

    current: tuple = ()
    plain = evaluate(pairs, (), 1.0, to_grid, geometric)
    tried["as-is (scale 1)"] = {**plain, "scale": 1.0, "steps": []}
    for _ in range(3):  # add the fix that helps most, while it helps by more than the margin
        options = [canonical(current + (c,)) for c in candidates
                   if c not in current and allowed(current + (c,))]
        if not options:
            break
        best = min(options, key=objective)
        if not objective(best) < (1 - config.margin) * objective(current):
            break
        current = best
    for _ in range(4):  # then swap a fix for a better one, or drop one that no longer helps
        swaps = [canonical(tuple(x for x in current if x != old) + (new,))
                 for old in current for new in candidates
                 if new not in current and allowed(tuple(x for x in current if x != old)
                                                   + (new,))]
        drops = [canonical(tuple(x for x in current if x != old)) for old in current]
        better = [st for st in swaps if objective(st) < objective(current)]
        better += [st for st in drops
                   if (1 - config.margin) * objective(st) <= objective(current)]
        if not better:
            break
        current = min(better, key=lambda st: (len(st), objective(st)))
    final = score(current)
    if not math.isfinite(final["objective"]):
        findings.append(Finding("warning", "conventions-untested", "too few pixels map into "
                                "the other view under any hypothesis to test conventions",
                                "check the poses (or pass pairs with overlap via --gap)", seq))
        return tried
    asis = score(())
    for step in current:
        code, _ = STEPS[step]
        findings.append(Finding("error", code, _message(step, asis, final, current),
                                _fix(step), seq))
    if not current and abs(math.log2(final["scale"])) >= math.log2(1.5) \
            and final["objective"] < (1 - config.margin) * plain["objective"]:
        findings.append(Finding("warning", "depth-scale", f"the scores are best with depth "
                                f"x {final['scale']:.3g} ({_fmt(final)} against "
                                f"{_fmt(plain)}): depth and pose translations are in "
                                "different scales", f"multiply the translations by "
                                f"{1 / final['scale']:.3g} (or the depth by "
                                f"{final['scale']:.3g})", seq))
    if not current:
        others = ", ".join(f"{STEPS[k][1]} {tried[k]['objective']:.3f}" for k in candidates
                           if k in tried)
        findings.append(Finding("ok", "conventions", f"the dump as written scores best "
                                f"({_fmt(final)}; the score with each fix instead: {others})",
                                None, seq))
    return tried


def _centred(view: ViewGeometry) -> bool:
    """The principal point within 0.6 .. 1.5 x the centre of the depth grid (both axes)."""
    h, w = view.depth.shape
    K = np.asarray(view.K)
    rx, ry = (K[0, 2] + 0.5) / (w / 2.0), (K[1, 2] + 0.5) / (h / 2.0)
    return bool(0.6 <= rx <= 1.5 and 0.6 <= ry <= 1.5)


def _fmt(s: dict) -> str:
    parts = []
    if s.get("geometric") is not None:
        parts.append(f"depth disagreement {s['geometric']:.3f}")
    if s.get("photometric") is not None:
        parts.append(f"photometric {s['photometric']:.3f}")
    if s.get("vlrc") is not None:
        parts.append(f"feature {s['vlrc']:.3f}")
    return ", ".join(parts) or "no score"


def _message(step: str, asis: dict, final: dict, current: tuple) -> str:
    what = {
        "invert-poses": "the poses look world-to-camera (T_cam_world): inverted",
        "opengl": "the poses look like OpenGL camera axes (x right, y up, z back): converted",
        "inverse-depth": "the depth looks like disparity or inverse depth: inverted",
        "K*2": "the intrinsics are for a grid half as large as the depth grid: scaled by 2",
        "K/2": "the intrinsics are for a grid twice as large as the depth grid: halved",
        "K-pixels": "the intrinsics are normalised: multiplied by the grid size",
        "K-to-grid": "the intrinsics are for the image, not the depth grid: scaled to the grid",
    }[step]
    fixes = " + ".join(STEPS[s][1] for s in current)
    return (f"{what}, the consistency improves from {_fmt(asis)} to {_fmt(final)} (fixes: "
            f"{fixes})")


def _fix(step: str) -> str:
    return {
        "invert-poses": "invert every pose (write T_world_cam = inverse(T_cam_world))",
        "opengl": "right-multiply every pose by diag(1, -1, -1, 1) (OpenGL -> OpenCV axes)",
        "inverse-depth": "write z-depth = focal * baseline / disparity (or 1 / inverse depth, "
                         "in the poses' scale)",
        "K*2": "multiply fx, fy, cx, cy by 2 (K for the depth grid, docs/design.md section 2)",
        "K/2": "divide fx, fy, cx, cy by 2 (K for the depth grid, docs/design.md section 2)",
        "K-pixels": "multiply the first row of K by the grid width and the second by its height",
        "K-to-grid": ("scale K from the image to the depth grid (docs/design.md section 1 "
                      "half-pixel rule)"),
    }[step]


def _test_pairs(n: int, count: int, gap: int) -> list[tuple[int, int]]:
    """``count`` pairs (t, t + gap) with t spread evenly over 0 .. n - 1 - gap."""
    if n <= gap:
        return []
    ts = np.unique(np.linspace(0, n - 1 - gap, min(count, n - gap)).round().astype(int))
    return [(int(t), int(t) + gap) for t in ts]


# --- the run -------------------------------------------------------------------------------------
def check_sequence(name: str, path: Path, job: CheckJob, feature_fn=None) -> tuple[list, dict]:
    """Findings and convention scores of one sequence."""
    from ..io.dumps import PredictionDump
    from .consistency import FrameSource

    config = job.config
    findings: list[Finding] = []
    dump = _read(findings, name, "dump", lambda: PredictionDump.open(path, name))
    if dump is None:
        return findings, {}
    grid = inspect_depth(dump, findings, name, config.max_frames)
    poses = _read(findings, name, "poses", lambda: dump.poses)
    K = _read(findings, name, "intrinsics", lambda: dump.intrinsics)
    if poses is not None and grid is not None and poses.shape[0] != len(dump):
        findings.append(Finding("error", "poses-count", f"{poses.shape[0]} poses for "
                                f"{len(dump)} frames", "write one pose per frame", name))
        poses = None
    poses_ok = poses is not None and inspect_poses(poses, findings, name)
    K_ok = K is not None and grid is not None and inspect_intrinsics(K, grid, findings, name)
    looks_normalised = any(f.code == "intrinsics-normalised" for f in findings)
    paths = None
    if job.kitti is not None and grid is not None:
        paths = inspect_dataset(dump, job.kitti, grid, findings, name)
    if job.kitti is None and config.conventions:
        findings.append(Finding("info", "conventions-depth-only", "no images: conventions "
                                "tested with the depth agreement between views only",
                                "pass --kitti ROOT to test them on the images (photometric)",
                                name))
    usable_K = K_ok or looks_normalised or any(f.code == "intrinsics-resolution"
                                               for f in findings)
    if not (config.conventions and (paths or job.kitti is None) and poses_ok and usable_K
            and grid):
        return findings, {}
    geometric = job.kitti is None
    source = FrameSource(dump, paths, feature_fn=feature_fn)
    to_grid = None if source.to_depth.is_identity else source.to_depth
    plan = _test_pairs(len(dump), config.test_pairs, config.gap)
    if not plan:
        findings.append(Finding("warning", "conventions-untested", f"fewer than {config.gap + 1}"
                                " frames: no pair to test conventions", None, name))
        return findings, {}
    stride = max(1, math.ceil(math.sqrt(grid[0] * grid[1] / MAX_GRID_PIXELS)))
    pairs = [PairData(source.geometry(t), source.geometry(s),
                      cm.prepare_target(source.geometry(t), stride, source.image(t),
                                        source.features(t)),
                      source.image(s), source.features(s)) for t, s in plan]
    new: list[Finding] = []
    tried = search_conventions(pairs, config, to_grid, looks_normalised, name, new, geometric)
    for f in new:  # a structural finding confirmed by the scores keeps one line
        same = next((g for g in findings if g.code == f.code and g.severity == f.severity), None)
        if same is not None:
            findings[findings.index(same)] = replace(same, message=f"{same.message}; {f.message}")
        else:
            findings.append(f)
    return findings, {"pairs": [list(p) for p in plan], "stride": stride, "hypotheses": tried}


def run(job: CheckJob, feature_fn=None) -> Result:
    """Check every sequence of ``job.pred`` (or ``job.sequences``)."""
    from ..io.dumps import list_sequences
    from .consistency import model_feature_fn

    t0 = time.perf_counter()
    job.config.validate()
    model_sha = None
    if job.model is not None and feature_fn is None:
        from .cache_dir import default_cache_dir

        feature_fn, model_sha = model_feature_fn(job.model, job.cache or default_cache_dir(),
                                                 job.device)
    findings: list[Finding] = []
    per_sequence: dict = {}
    dumps = _read(findings, None, "dump", lambda: list_sequences(job.pred)) or {}
    names = list(job.sequences) if job.sequences else sorted(dumps)
    for name in names:
        if name not in dumps:
            findings.append(Finding("error", "sequence-missing", f"no dump of sequence {name} "
                                    f"(found {', '.join(sorted(dumps)) or 'none'})",
                                    f"write {name}.npz or {name}/ under the dump folder", name))
            continue
        seq_findings, tests = check_sequence(name, dumps[name], job, feature_fn)
        findings += seq_findings
        per_sequence[name] = {"findings": [f.to_dict() for f in seq_findings], **tests}
    loose = [f for f in findings if f.sequence is None or f.sequence not in per_sequence]
    if loose:
        per_sequence["*"] = {"findings": [f.to_dict() for f in loose]}
    errors = sum(f.severity == "error" for f in findings)
    warnings = sum(f.severity == "warning" for f in findings)
    metrics = {"usable": errors == 0, "n_errors": errors, "n_warnings": warnings,
               "n_sequences": len(names)}
    config = {**asdict(job.config), "model_sha256": model_sha}
    inputs = {"pred": str(job.pred), "kitti": None if job.kitti is None else str(job.kitti),
              "model": None if job.model is None else str(job.model), "model_sha256": model_sha,
              **list_record("sequences", names)}
    return Result(command="check", config=config, inputs=inputs, metrics=metrics,
                  per_sequence=per_sequence,
                  stats={"seconds": round(time.perf_counter() - t0, 3)})


def findings_of(result: Result) -> list[Finding]:
    """Every finding of a check result, sequence by sequence."""
    return [Finding(**f) for seq in result.per_sequence.values() for f in seq["findings"]]


COLUMNS = [Column("sequence", "sequence", "str"), Column("severity", "severity", "str"),
           Column("code", "check", "str"), Column("message", "finding", "str"),
           Column("fix", "fix", "str")]


def summary_table(result: Result) -> tuple[list[dict], list[Column], str]:
    rows = [{**f.to_dict(), "message": f.text(), "sequence": f.sequence or "-",
             "fix": f.fix or ""} for f in findings_of(result)]
    m = result.metrics
    verdict = "usable" if m.get("usable") else "NOT usable"
    title = f"check: {verdict} ({m.get('n_errors')} errors, {m.get('n_warnings')} warnings)"
    return rows, COLUMNS, title
