"""``vlrc-eval query``: free-form text queries over the predicted 3D cloud of a sequence.

For each chosen frame t (``--frames START:STOP``, dataset frame indices):

1. every valid pixel of t's depth grid (every ``stride``-th row and column) is lifted with the
   dump's depth, K and ``T_world_cam`` (docs/design.md section 5 step 3), and its embedding is fused
   over t's window exactly as ``kitti-seg`` fuses logits (window, visibility, mean of the
   bilinear samples of every visible view; :func:`vlrc_eval.geometry.lifting.lift_window`);
   each view's embeddings are made unit length per cell before fusion, so every view weighs
   the same;
2. the points of all chosen frames are merged into one world-frame cloud, voxel-downsampled
   with Open3D (``voxel_down_sample_and_trace``: a voxel's position is the mean of its points);
   a voxel's feature is the mean of its points' fused features, its colour the mean of their
   image colours, its label (with ``--labels``) the most frequent label of its pixels;
3. every voxel is scored against every query: ``cosine`` = cos(f3D, t_q) (docs/design.md section
5), or
   ``relevancy`` = LERF's score (Kerr et al. 2023, ``get_relevancy`` of the LERF code):
   ``min_k softmax(T * [cos(f, t_q), cos(f, t_neg_k)])_0`` over the canonical negatives
   "object", "things", "stuff", "texture", temperature T = 10; 0.5 means "no better than a
   negative". Points with ``score > tau`` form the query's 3D mask.

Outputs per query in ``OUT/<slug>/``: ``heat.ply`` (every point, coloured by score),
``mask.ply`` (points above tau, image colours), ``cloud.png`` (render from behind and above the
first camera, with the cameras), ``frames/<frame>.png`` (heat map over each chosen frame: each
pixel shows its voxel's score) and ``panel.png`` (input frame, point cloud, prompt heat map,
depth). ``OUT/cloud.npz`` holds the cloud, its colours, labels and every query's scores.

This package's ``__init__`` is the command (Job, run, result); its parts sit beside it:
``text`` (query and negative embeddings from prompts or a text encoder), ``voxels`` (one cloud
from many frames' points) and ``outputs`` (cloud.npz, the per-query PLY files and pictures).
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from ...cityscapes import CLASSES, DEFAULT_PROMPT, NUM_CLASSES
from ...errors import ConfigError, FileFormatError, ModelError
from ...geometry.lifting import VISIBILITIES, FeatureMap, FeatureStack, backproject, \
    lift_window, window_range
from ...io.tables import Column
from ...metrics.similarity import unit_rows
from ...metrics.text_scores import LERF_TEMPERATURE, cosine_scores, relevancy_scores
from ...schema import Result
from ...kernels.threaded import threaded_rows_sum
from ..common.progress import progress
from ..common.provenance import frames_record
from .outputs import slug, write_outputs
from .text import query_texts
from .voxels import majority_labels, scatter_sum, voxelize

__all__ = ["CANONICAL_NEGATIVES", "LERF_TEMPERATURE", "QueryConfig", "QueryJob", "SCORES",
           "cosine_scores", "job_from_options", "majority_labels", "query_texts",
           "relevancy_scores", "run",
           "scatter_sum", "slug", "summary_table", "target_class", "unit_rows", "voxelize"]

SCORES = ("cosine", "relevancy")
CANONICAL_NEGATIVES = ("object", "things", "stuff", "texture")
FUSE_CHUNK_BYTES = 8 << 20  # fused features of one chunk of pixels (float32)
VOXEL_SUMS_BYTES = 64 << 20  # feature sums of one range of voxels (float64)


def target_class(query: str, classes: Sequence[str] = CLASSES,
                 template: str = DEFAULT_PROMPT) -> int | None:
    """The class a query names: its text is a class name or that class's prompt (case and
    surrounding blanks ignored); None for any other text."""
    q = query.strip().lower()
    for k, name in enumerate(classes):
        if q in (name.lower(), template.replace("[CLASS]", name).lower()):
            return k
    return None


# --- configuration --------------------------------------------------------------------------
@dataclass(frozen=True)
class QueryConfig:
    """Settings that decide the scores."""

    queries: tuple[str, ...] = ()
    score: str = "cosine"
    tau: float = 0.5
    voxel: float = 0.1
    window: int = 10
    visibility: str = "depth"
    depth_ratio: float = 0.25
    stride: int = 1
    frames: str | None = None  # START:STOP, dataset frame indices
    negatives: tuple[str, ...] = CANONICAL_NEGATIVES
    temperature: float = LERF_TEMPERATURE

    def validate(self) -> None:
        from ..common.frame_range import parse_frames

        if self.score not in SCORES:
            raise ConfigError(where="--score", expected=f"one of {', '.join(SCORES)}",
                              found=repr(self.score), fix="pick a listed value")
        if self.visibility not in VISIBILITIES:
            raise ConfigError(where="--visibility", expected=f"one of {', '.join(VISIBILITIES)}",
                              found=repr(self.visibility), fix="pick a listed value")
        if not (np.isfinite(self.voxel) and self.voxel > 0):
            raise ConfigError(where="--voxel", expected="a voxel size > 0 metres",
                              found=str(self.voxel), fix="pass --voxel 0.1")
        if not np.isfinite(self.tau):
            raise ConfigError(where="--tau", expected="a finite threshold", found=str(self.tau),
                              fix="pass --tau 0.5")
        if self.window < 1:
            raise ConfigError(where="--window", expected="at least 1 frame",
                              found=str(self.window), fix="use the protocol's 10")
        if self.stride < 1:
            raise ConfigError(where="--pixel-stride", expected="a pixel stride >= 1",
                              found=str(self.stride), fix="pass --pixel-stride 1 (every pixel)")
        if not (self.depth_ratio > 0 and np.isfinite(self.depth_ratio)):
            raise ConfigError(where="--depth-ratio", expected="a ratio > 0",
                              found=str(self.depth_ratio), fix="use the protocol's 0.25")
        if not (self.temperature > 0 and np.isfinite(self.temperature)):
            raise ConfigError(where="relevancy temperature", expected="a temperature > 0",
                              found=str(self.temperature), fix="use LERF's 10")
        parse_frames(self.frames)


@dataclass(frozen=True)
class QueryJob:
    """What to query. ``queries`` in ``config`` (empty with ``text_embeddings``: every row)."""

    kitti: Path
    sequence: str
    pred: Path
    model: Path
    out: Path
    text_embeddings: Path | None = None
    text_encoder: Path | None = None
    tokenizer: Path | None = None
    labels: Path | None = None
    cache: Path | None = None
    device: str = "cpu"
    pictures: bool = True
    config: QueryConfig = field(default_factory=QueryConfig)


def job_from_options(*, kitti, sequence, pred, model, texts=(), text_embeddings=None,
                     text_encoder=None, tokenizer=None, frames=None, tau=0.5, score="cosine",
                     voxel=0.1, window=10, visibility="depth", depth_ratio=0.25, pixel_stride=1,
                     labels=None, cache=None, device="cpu", out="vlrc-query",
                     no_pictures=False) -> QueryJob:
    """The Job of ``vlrc-eval query`` from its options (plain values)."""
    from ..common.options import as_path, check_choice

    texts = (texts,) if isinstance(texts, str) else tuple(texts)
    config = QueryConfig(queries=texts, score=score, tau=tau, voxel=voxel, window=window,
                         visibility=visibility, depth_ratio=depth_ratio, stride=pixel_stride,
                         frames=frames)
    return QueryJob(kitti=Path(kitti), sequence=str(sequence), pred=Path(pred),
                    model=Path(model), out=Path(out), text_embeddings=as_path(text_embeddings),
                    text_encoder=as_path(text_encoder), tokenizer=as_path(tokenizer),
                    labels=as_path(labels), cache=as_path(cache),
                    device=check_choice("--device", device, ("cpu", "cuda")),
                    pictures=not no_pictures, config=config)


# --- the run --------------------------------------------------------------------------------
@dataclass
class _Frame:
    """The lifted pixels of one chosen frame.

    uv: (n, 2) float64 image pixels; cells: (n, 2) int64 depth-grid cells (col, row);
    points: (n, 3) float32 world; rgb: (n, 3) uint8; labels: (n,) uint8 or None;
    voxel: (n,) int64 (after voxelisation).
    """

    frame: int
    uv: np.ndarray
    cells: np.ndarray
    points: np.ndarray
    rgb: np.ndarray
    labels: np.ndarray | None
    voxel: np.ndarray | None = None


def _grid_pixels(view, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """Every ``stride``-th cell of the depth grid that lies on the image and has valid depth:
    (uv (n, 2) float64 image pixels, cells (n, 2) int64 (col, row) of the depth grid)."""
    hd, wd = view.depth.shape
    yv, xv = np.mgrid[0:hd:stride, 0:wd:stride]
    xv, yv = xv.ravel(), yv.ravel()
    u, v = view.to_depth.to_image(xv.astype(np.float64), yv.astype(np.float64))
    H, W = view.image_hw
    d = view.depth[yv, xv]
    with np.errstate(invalid="ignore"):
        keep = (u >= 0) & (u <= W - 1) & (v >= 0) & (v <= H - 1) & np.isfinite(d) & (d > 0)
    return np.stack([u[keep], v[keep]], axis=1), np.stack([xv[keep], yv[keep]], axis=1)


def voxel_groups(m: int, dim: int) -> list[tuple[int, int]]:
    """Ranges [j0, j1) of voxel ids whose (voxels, dim) float64 feature sums fit in
    ``VOXEL_SUMS_BYTES``: fused and scored one range at a time (one range for most runs)."""
    size = max(1, VOXEL_SUMS_BYTES // (8 * max(1, int(dim))))
    return [(j0, min(m, j0 + size)) for j0 in range(0, m, size)]


def fuse_frames(frames, j0: int, j1: int, dv, n: int, config: QueryConfig, window_features,
                sums: np.ndarray, tick=lambda: None) -> None:
    """Add the fused embeddings of every lifted pixel whose voxel is in [j0, j1) to ``sums``
    ((j1 - j0, D) float64, in place), frame by frame in order.

    frames: the lifted frames (``_Frame``, with ``voxel``); dv: the dump's views
    (io/dump_views.py DumpViews), n the sequence's length; window_features(k): frame k's
    unit-length ``FeatureMap``. Each frame's window is
    loaded as it slides (views and feature maps kept for the frames it shares with the next).
    """
    stack = FeatureStack(min(config.window, n))
    views: dict = {}
    need_depth = config.visibility == "depth"
    for f in frames:
        tick()
        sel = np.flatnonzero((f.voxel >= j0) & (f.voxel < j1))
        if not sel.size:
            continue
        lo, hi = window_range(f.frame, n, config.window)
        for k in list(views):
            if not lo <= k < hi:
                del views[k]
        for k in range(lo, hi):
            has_depth = k in views and views[k].depth is not None
            if k not in views or ((need_depth or k == f.frame) and not has_depth):
                views[k] = dv.view(k, with_depth=need_depth or k == f.frame)
            if k not in stack:
                stack.put(k, window_features(k))
        fuse_frame(f.uv[sel], f.voxel[sel] - j0, f.frame - lo, [views[k] for k in range(lo, hi)],
                   stack.window(range(lo, hi)), config, sums)


def fuse_frame(uv: np.ndarray, voxel: np.ndarray, target: int, views, features,
               config: QueryConfig, sums: np.ndarray) -> None:
    """Add the fused embeddings of one frame's pixels ``uv`` ((n, 2) image pixels) to their
    voxels' ``sums`` (rows ``voxel`` (n,) of (M', D) float64, in place). target: the frame's
    index in its window ``views``; features: the window's ``WindowFeatures``.

    Points are independent, so chunks of them fuse exactly as all of them at once; only one
    chunk's (points, D) float32 fused features (``FUSE_CHUNK_BYTES``) is held at a time.
    """
    step = max(1024, FUSE_CHUNK_BYTES // (4 * features.channels))
    for a in range(0, len(uv), step):
        res = lift_window(uv[a:a + step], target, views, features, config.visibility,
                          config.depth_ratio, "mean-logits", rows_sum=threaded_rows_sum)
        scatter_sum(voxel[a:a + step], res.scores, sums.shape[0], out=sums)


def run(job: QueryJob) -> Result:
    """Lift, fuse, merge, score and write the outputs of ``job``."""
    from ...io.images import read_rgb
    from ...datasets.kitti import KittiDataset
    from ...datasets.pseudo_labels import frame_labels
    from ...io.dump_views import DumpViews
    from ...models.cache import OutputCache
    from ...models.onnx_model import DenseModel
    from ...models.scoring import ClassScorer
    from ...models.text import check_text_dimension
    from ..common.cache_dir import default_cache_dir
    from ..common.frame_range import parse_frames

    t_start = time.perf_counter()
    config = job.config
    config.validate()
    cache_root = Path(job.cache) if job.cache is not None else default_cache_dir()
    cache = OutputCache(cache_root / "outputs")
    model = DenseModel.open(job.model, job.device)
    if model.output != "embeddings":
        raise ModelError(where=job.model, expected='an embeddings model ("output": '
                         '"embeddings" in its sidecar) to score free-form text',
                         found='"output": "logits"',
                         fix="use a CLIP-style dense embedding model for queries")
    queries, text, negatives, text_info = query_texts(job)
    scorer = ClassScorer(model, CLASSES, cache, text)

    from ...io.dumps import PredictionDump, list_sequences

    available = list_sequences(job.pred)
    if job.sequence not in available:
        raise FileFormatError(where=job.pred, expected=f"a dump of sequence {job.sequence} "
                              f"({job.sequence}.npz or {job.sequence}/)",
                              found=f"{', '.join(sorted(available)) or 'none'}",
                              fix="pass --pred the folder holding the sequence's dump")
    dump = PredictionDump.open(available[job.sequence], job.sequence)
    seq = KittiDataset(job.kitti).sequence(job.sequence)
    n = seq.n_frames
    seq.images, seq.calib  # noqa: B018 - read in this order before the dump's views
    dv = DumpViews(dump, seq.image_hw)
    start, stop = parse_frames(config.frames)
    targets = list(range(start or 0, min(stop if stop is not None else n, n)))
    if not targets:
        raise ConfigError(where="--frames", expected=f"frames inside the sequence (0..{n - 1})",
                          found=repr(config.frames), fix="pick frames the sequence has")

    # pass 1: lift every valid pixel of each chosen frame (positions only)
    frames: list[_Frame] = []
    for t in progress(targets, "query: lifting", length=len(targets)):
        view = dv.view(t, with_depth=True)
        uv, cells = _grid_pixels(view, config.stride)
        points, valid = backproject(uv, view)
        rgb = read_rgb(seq.image_path(t))
        H, W = seq.image_hw
        px = np.clip(np.round(uv).astype(np.int64), 0, [W - 1, H - 1])
        labels = None
        if job.labels is not None:
            lab = frame_labels(None, Path(job.labels), job.sequence, t, seq.image_path(t),
                               seq.image_hw)
            labels = lab[px[:, 1], px[:, 0]].astype(np.uint8)[valid]
        frames.append(_Frame(frame=t, uv=uv[valid], cells=cells[valid],
                             points=points[valid].astype(np.float32),
                             rgb=rgb[px[:, 1], px[:, 0]][valid], labels=labels))
    all_points = np.concatenate([f.points for f in frames]) if frames else np.zeros((0, 3))
    t_vox = time.perf_counter()
    centres, index = voxelize(all_points, config.voxel)
    seconds_voxel = time.perf_counter() - t_vox
    m = centres.shape[0]
    offset = 0
    for f in frames:
        f.voxel = index[offset:offset + len(f.points)]
        offset += len(f.points)
    counts = np.bincount(index, minlength=m).astype(np.float64)
    colour = np.stack([np.bincount(index, weights=np.concatenate([f.rgb[:, c] for f in frames]),
                                   minlength=m) for c in range(3)], axis=1)
    colour = np.clip(np.round(colour / np.maximum(counts, 1)[:, None]), 0, 255).astype(np.uint8)
    voxel_labels = None
    if job.labels is not None:
        voxel_labels = majority_labels(index, np.concatenate([f.labels for f in frames]), m)

    # pass 2: fuse each frame's embeddings over its window; average and score per voxel
    t_lift = time.perf_counter()
    if not any(len(f.uv) for f in frames):
        raise FileFormatError(where=dump.path, expected="valid depth in the chosen frames",
                              found="no valid pixel", fix="check the dump's depth maps")

    def window_features(k: int):
        raw = scorer.raw(seq.image_path(k))
        h, w, d = raw.shape
        check_text_dimension(d, text, job.model)
        unit = unit_rows(raw.reshape(h * w, d)).reshape(h, w, d)
        return FeatureMap.from_dense(unit, seq.image_hw)

    scores = np.zeros((len(queries), m), dtype=np.float32)
    groups = voxel_groups(m, text.shape[1])
    bar = iter(progress(range(len(groups) * len(frames)), "query: fusing",
                        length=len(groups) * len(frames)))
    for j0, j1 in groups:
        sums = np.zeros((j1 - j0, text.shape[1]), dtype=np.float64)
        fuse_frames(frames, j0, j1, dv, n, config, window_features, sums,
                    lambda: next(bar, None))
        sums /= np.maximum(counts[j0:j1], 1)[:, None]  # in place: the voxels' mean features
        if config.score == "cosine":
            scores[:, j0:j1] = cosine_scores(sums, text)
        else:
            scores[:, j0:j1] = relevancy_scores(sums, text, negatives, config.temperature)
        del sums
    for _ in bar:
        pass
    seconds_lift = time.perf_counter() - t_lift

    # outputs
    out = Path(job.out)
    rows = []
    for qi, q in enumerate(queries):
        s = scores[qi]
        sel = s > config.tau
        row = {"query": q, "slug": slug(q), "n_selected": int(sel.sum()),
               "selected_fraction": float(sel.mean()) if m else None,
               "score_min": float(s.min()), "score_mean": float(s.mean()),
               "score_max": float(s.max())}
        k = target_class(q)
        row["target_class"] = CLASSES[k] if k is not None else None
        if voxel_labels is not None:
            share = {}
            for c in range(NUM_CLASSES):
                of_c = voxel_labels == c
                if of_c.any():
                    share[CLASSES[c]] = float(sel[of_c].mean())
            row["selected_share_by_class"] = share
            if k is not None:
                of_k = voxel_labels == k
                row["target_points"] = int(of_k.sum())
                row["recall"] = float(sel[of_k].mean()) if of_k.any() else None
                row["precision"] = float(of_k[sel].mean()) if sel.any() else None
        rows.append(row)
    write_outputs(job, out, queries, scores, centres, colour, voxel_labels, frames, dv,
                  seq.image_path)
    metrics = {"n_frames": len(frames), "n_pixels": int(len(all_points)), "n_points": int(m),
               "queries": {r["query"]: {k: v for k, v in r.items() if k != "query"}
                           for r in rows}}
    inputs = {"kitti": str(job.kitti), "sequence": job.sequence, "pred": str(dump.path),
              "model": str(job.model), "model_sha256": model.sha256,
              "labels": str(job.labels) if job.labels is not None else None,
              **frames_record({job.sequence: [f.frame for f in frames]}), **text_info}
    stats = {"model_runs": scorer.model_runs, "seconds_network": round(scorer.seconds_network, 4),
             "seconds_fusion": round(seconds_lift, 4), "seconds_voxels": round(seconds_voxel, 4),
             "seconds_total": round(time.perf_counter() - t_start, 4),
             "cache_hits": cache.hits, "cache_misses": cache.misses,
             "outputs": {"folder": str(out), "cloud": "cloud.npz",
                         "per_query": ["heat.ply", "mask.ply", "cloud.png", "panel.png",
                                       "frames/%06d.png"]}}
    cfg = asdict(config)
    cfg["queries"], cfg["negatives"] = list(queries), list(config.negatives)
    result = Result(command="query", config=cfg, inputs=inputs, metrics=metrics, stats=stats)
    from ...io.results import write_result

    write_result(result, out / "query.json")
    return result


COLUMNS = [Column("query", "query", "str"), Column("n_selected", "points > tau", "int"),
           Column("selected_fraction", "share of cloud", "pct", 3),
           Column("score_mean", "mean score", "float", 3),
           Column("target_class", "class", "str"), Column("recall", "class selected", "pct", 3),
           Column("precision", "precision", "pct", 3)]


def summary_table(result: Result) -> tuple[list[dict], list[Column], str]:
    """One row per query."""
    rows = [{"query": q, **v} for q, v in result.metrics.get("queries", {}).items()]
    c, m = result.config, result.metrics
    title = (f"query ({c.get('score')}, tau {c.get('tau')}, voxel {c.get('voxel')} m, window "
             f"{c.get('window')}): {m.get('n_frames')} frames, {m.get('n_points')} points")
    return rows, COLUMNS, title
