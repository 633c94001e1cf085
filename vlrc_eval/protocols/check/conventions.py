"""``check`` step 3: convention mistakes found by scoring their fixes.

On a few frame pairs spread over the sequence, the consistency of the dump as written --
photometric on the ``--kitti`` images (a ``--model`` adds the feature score), or without
images the depth agreement between views -- is compared with that of each single fix: poses
inverted (world-to-camera given), OpenGL camera axes (y up, z back), depth inverted (disparity
/ inverse depth given), intrinsics scaled by 2 or 1/2 (another resolution), de-normalised, or
scaled from the image to the depth grid. Each is scored at its best depth scale (a log search:
scale is free in disparity, and a uniform depth/translation scale leaves the warp unchanged).
A fix that lowers the score by more than ``margin`` is applied and the search repeats (so two
mistakes at once are found); the fixes applied are the findings.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from ...geometry.lifting import ViewGeometry
from ...geometry.pinhole import GridMap
from ...geometry.transforms import invert_se3
from ...metrics import consistency as cm
from .findings import Finding

OPENGL = np.diag([1.0, -1.0, -1.0, 1.0])  # OpenCV <-> OpenGL camera axes (its own inverse)
MIN_COVERAGE = 0.25  # a hypothesis must map this share of valid pixels into the other view
MAX_GRID_PIXELS = 24000  # pixels scored per pair in the convention tests (stride chosen so)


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


def search_conventions(pairs: Sequence[PairData], margin: float,
                       to_grid: GridMap | None, looks_normalised: bool, seq: str,
                       findings: list, geometric: bool = False) -> dict:
    """Greedy search over the fixes of STEPS; findings for each fix applied. margin: how much
    lower (relative) a fix's objective must be to count. Returns the scores of every
    hypothesis tried (for the JSON)."""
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
        if not objective(best) < (1 - margin) * objective(current):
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
                   if (1 - margin) * objective(st) <= objective(current)]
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
            and final["objective"] < (1 - margin) * plain["objective"]:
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


def spread_pairs(n: int, count: int, gap: int) -> list[tuple[int, int]]:
    """``count`` pairs (t, t + gap) with t spread evenly over 0 .. n - 1 - gap."""
    if n <= gap:
        return []
    ts = np.unique(np.linspace(0, n - 1 - gap, min(count, n - gap)).round().astype(int))
    return [(int(t), int(t) + gap) for t in ts]


