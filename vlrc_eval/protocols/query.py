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
"""
from __future__ import annotations

import re
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from ..cityscapes import CLASSES, DEFAULT_PROMPT, IGNORE, NUM_CLASSES
from ..errors import ConfigError, FileFormatError, ModelError
from ..geometry.lifting import VISIBILITIES, FeatureMap, FeatureStack, backproject, \
    lift_window, window_range
from ..io.tables import Column
from ..metrics.similarity import unit_rows
from ..schema import Result
from .kernels import threaded_rows_sum
from .provenance import frames_record
from .progress import progress

SCORES = ("cosine", "relevancy")
CANONICAL_NEGATIVES = ("object", "things", "stuff", "texture")
LERF_TEMPERATURE = 10.0


# --- scores (numpy) ------------------------------------------------------------------------
def cosine_scores(features: np.ndarray, text: np.ndarray) -> np.ndarray:
    """cos(f_j, t_q). features: (M, D) float; text: (Q, D) float. Returns (Q, M) float32."""
    return unit_rows(text) @ unit_rows(features).T


def relevancy_scores(features: np.ndarray, positives: np.ndarray, negatives: np.ndarray,
                     temperature: float = LERF_TEMPERATURE) -> np.ndarray:
    """LERF's relevancy of each point to each positive query.

    features: (M, D) float. positives: (Q, D) float query embeddings. negatives: (K, D) float
    embeddings of the canonical phrases. Returns (Q, M) float32 in (0, 1):
    ``min_k exp(T c_q) / (exp(T c_q) + exp(T c_k))`` with c = cosine similarities, i.e. the
    pairwise softmax of the query against its hardest negative.
    """
    f = unit_rows(features)
    pos = unit_rows(positives) @ f.T  # (Q, M)
    neg = unit_rows(negatives) @ f.T  # (K, M)
    if neg.shape[0] == 0:
        raise ConfigError(where="--score relevancy", expected="at least one negative phrase",
                          found="none", fix="keep the canonical negatives")
    hardest = neg.max(axis=0)  # the softmax against c_k is smallest for the largest c_k
    z = np.float32(temperature) * (hardest[None, :] - pos)
    return (1.0 / (1.0 + np.exp(z))).astype(np.float32)


def slug(text: str) -> str:
    """A file-name-safe form of a query: lower case, runs of other characters as '-'."""
    s = re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")
    return (s or "query")[:60]


def target_class(query: str, classes: Sequence[str] = CLASSES,
                 template: str = DEFAULT_PROMPT) -> int | None:
    """The class a query names: its text is a class name or that class's prompt (case and
    surrounding blanks ignored); None for any other text."""
    q = query.strip().lower()
    for k, name in enumerate(classes):
        if q in (name.lower(), template.replace("[CLASS]", name).lower()):
            return k
    return None


# --- voxels (Open3D) ------------------------------------------------------------------------
def voxelize(points: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """Voxel-downsample with Open3D and trace each input point to its voxel.

    points: (N, 3) float, world frame, metres. voxel: edge length in metres.
    Returns centres (M, 3) float64 (mean of each voxel's points, Open3D's
    ``voxel_down_sample_and_trace``) and index (N,) int64 voxel of each point.
    """
    from .._lazy import open3d

    o3d = open3d()
    pts = np.asarray(points, dtype=np.float64)
    n = pts.shape[0]
    if n == 0:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    lo = pts.min(axis=0) - voxel
    hi = pts.max(axis=0) + voxel
    down, _, trace = cloud.voxel_down_sample_and_trace(float(voxel), lo, hi, False)
    index = np.empty(n, dtype=np.int64)
    for j, members in enumerate(trace):
        index[np.asarray(members)] = j
    return np.asarray(down.points, dtype=np.float64), index


def scatter_sum(index: np.ndarray, values: np.ndarray, m: int) -> np.ndarray:
    """``out[j] = sum of values[i] over i with index[i] == j``.

    index: (N,) int in 0..m-1. values: (N, C) float. Returns (m, C) float64. A sparse
    (m, N) product through scipy (it ships with scikit-image), else one bincount per channel.
    """
    values = np.asarray(values)
    n = index.shape[0]
    try:
        from scipy import sparse
    except ImportError:  # pragma: no cover - scipy ships with scikit-image
        return np.stack([np.bincount(index, weights=values[:, c], minlength=m)
                         for c in range(values.shape[1])], axis=1)
    matrix = sparse.csr_matrix((np.ones(n), (index, np.arange(n))), shape=(m, n))
    return np.asarray(matrix @ values.astype(np.float64))


def majority_labels(index: np.ndarray, labels: np.ndarray, m: int) -> np.ndarray:
    """(M,) uint8 most frequent label of each voxel's points (255 only when all are 255;
    ties go to the lower trainId). index: (N,) int voxel of each point; labels: (N,) int."""
    labels = np.asarray(labels).astype(np.int64)
    slot = np.where(labels == IGNORE, NUM_CLASSES, np.clip(labels, 0, NUM_CLASSES))
    counts = np.bincount(index * (NUM_CLASSES + 1) + slot,
                         minlength=m * (NUM_CLASSES + 1)).reshape(m, NUM_CLASSES + 1)
    best = np.argmax(counts[:, :NUM_CLASSES], axis=1)
    none = counts[:, :NUM_CLASSES].sum(axis=1) == 0
    return np.where(none, IGNORE, best).astype(np.uint8)


# --- configuration --------------------------------------------------------------------------
@dataclass(frozen=True)
class QueryConfig:
    """Settings that decide the scores."""

    queries: tuple[str, ...] = ()
    score: str = "cosine"
    tau: float = 0.5
    voxel: float = 0.1
    window: int = 10
    visibility: str = "bounds"
    depth_ratio: float = 0.25
    stride: int = 1
    frames: str | None = None  # START:STOP, dataset frame indices
    negatives: tuple[str, ...] = CANONICAL_NEGATIVES
    temperature: float = LERF_TEMPERATURE

    def validate(self) -> None:
        from .frame_range import parse_frames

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
                     voxel=0.1, window=10, visibility="bounds", depth_ratio=0.25, stride=1,
                     labels=None, cache=None, device="cpu", out="vlrc-query",
                     no_pictures=False) -> QueryJob:
    """The Job of ``vlrc-eval query`` from its options (plain values)."""
    from .options import as_path, check_choice

    texts = (texts,) if isinstance(texts, str) else tuple(texts)
    config = QueryConfig(queries=texts, score=score, tau=tau, voxel=voxel, window=window,
                         visibility=visibility, depth_ratio=depth_ratio, stride=stride,
                         frames=frames)
    return QueryJob(kitti=Path(kitti), sequence=str(sequence), pred=Path(pred),
                    model=Path(model), out=Path(out), text_embeddings=as_path(text_embeddings),
                    text_encoder=as_path(text_encoder), tokenizer=as_path(tokenizer),
                    labels=as_path(labels), cache=as_path(cache),
                    device=check_choice("--device", device, ("cpu", "cuda")),
                    pictures=not no_pictures, config=config)


# --- text -----------------------------------------------------------------------------------
def _npz_rows(path: Path) -> tuple[list[str], np.ndarray]:
    """All rows of a text-embedding npz: (prompts, (R, D) float32 unit rows)."""
    from ..models.text import load_text_embeddings

    try:
        with np.load(path, allow_pickle=False) as data:
            rows = int(np.asarray(data["embeddings"]).shape[0]) if "embeddings" in data.files \
                and np.asarray(data["embeddings"]).ndim >= 1 else 0
    except Exception:  # unreadable: let the shared reader say why, in its words
        rows = 0
    prompts, emb = load_text_embeddings(path, rows)
    if not prompts:
        raise FileFormatError(where=path, expected="a 'prompts' array naming each row",
                              found="no prompts", fix="save prompts= with the embeddings")
    return prompts, emb


def _pick_rows(prompts: Sequence[str], emb: np.ndarray, wanted: Sequence[str], where: Path,
               what: str) -> np.ndarray:
    """Rows whose prompt is ``w`` or ``"a photo of a w."`` for each ``w`` in ``wanted``."""
    lookup = {p.strip().lower(): i for i, p in enumerate(prompts)}
    out = []
    for w in wanted:
        keys = (w.strip().lower(), DEFAULT_PROMPT.replace("[CLASS]", w.strip()).lower())
        hit = next((lookup[k] for k in keys if k in lookup), None)
        if hit is None:
            shown = ", ".join(repr(p) for p in list(prompts)[:4])
            raise ConfigError(where=where, expected=f"a row for the {what} {w!r} (its prompt "
                              f"{w!r} or {keys[1]!r})", found=f"prompts {shown}"
                              f"{', ...' if len(prompts) > 4 else ''}",
                              fix="add the phrase to the npz, or use --text-encoder and "
                              "--tokenizer to embed any text")
        out.append(emb[hit])
    return np.stack(out) if out else np.zeros((0, emb.shape[1]), np.float32)


def query_texts(job: QueryJob) -> tuple[list[str], np.ndarray, np.ndarray | None, dict]:
    """(queries, (Q, D) unit embeddings, (K, D) negatives or None, inputs info)."""
    from ..models.text import encode_prompts

    config = job.config
    want_neg = config.score == "relevancy"
    if job.text_embeddings is not None:
        prompts, emb = _npz_rows(Path(job.text_embeddings))
        queries = list(config.queries) or list(prompts)
        text = _pick_rows(prompts, emb, queries, Path(job.text_embeddings), "query")
        neg = _pick_rows(prompts, emb, config.negatives, Path(job.text_embeddings),
                         "negative phrase") if want_neg else None
        return queries, text, neg, {"text_embeddings": str(job.text_embeddings)}
    if job.text_encoder is not None and job.tokenizer is not None:
        if not config.queries:
            raise ConfigError(where="query", expected="at least one --text", found="none",
                              fix='pass --text "car" (repeatable)')
        queries = list(config.queries)
        text = encode_prompts(job.text_encoder, job.tokenizer, queries, job.device)
        neg = encode_prompts(job.text_encoder, job.tokenizer, list(config.negatives),
                             job.device) if want_neg else None
        return queries, text, neg, {"text_encoder": str(job.text_encoder),
                                    "tokenizer": str(job.tokenizer)}
    raise ConfigError(where="query", expected="--text-embeddings Q.npz, or --text-encoder "
                      "T.onnx with --tokenizer tokenizer.json", found="neither",
                      fix="pass the text side of the vision-language model")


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


def run(job: QueryJob) -> Result:
    """Lift, fuse, merge, score and write the outputs of ``job``."""
    from ..io.images import read_rgb
    from ..io.kitti_frames import SequenceInputs
    from ..io.labels import ensure_label
    from ..models.cache import OutputCache
    from ..models.onnx_model import DenseModel
    from ..models.scoring import ClassScorer
    from ..models.text import check_text_dimension
    from .cache_dir import default_cache_dir
    from .frame_range import parse_frames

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

    from ..io.dumps import PredictionDump, list_sequences
    from ..io.kitti import sequence_length

    available = list_sequences(job.pred)
    if job.sequence not in available:
        raise FileFormatError(where=job.pred, expected=f"a dump of sequence {job.sequence} "
                              f"({job.sequence}.npz or {job.sequence}/)",
                              found=f"{', '.join(sorted(available)) or 'none'}",
                              fix="pass --pred the folder holding the sequence's dump")
    dump = PredictionDump.open(available[job.sequence], job.sequence)
    n = sequence_length(job.kitti, job.sequence)
    sq = SequenceInputs(Path(job.kitti), job.sequence, dump, n)
    start, stop = parse_frames(config.frames)
    targets = list(range(start or 0, min(stop if stop is not None else n, n)))
    if not targets:
        raise ConfigError(where="--frames", expected=f"frames inside the sequence (0..{n - 1})",
                          found=repr(config.frames), fix="pick frames the sequence has")

    # pass 1: lift every valid pixel of each chosen frame (positions only)
    frames: list[_Frame] = []
    for t in progress(targets, "query: lifting", length=len(targets)):
        view = sq.view(t, with_depth=True)
        uv, cells = _grid_pixels(view, config.stride)
        points, valid = backproject(uv, view)
        rgb = read_rgb(sq.image(t))
        px = np.clip(np.round(uv).astype(np.int64), 0, [sq.image_hw[1] - 1, sq.image_hw[0] - 1])
        labels = None
        if job.labels is not None:
            lab = ensure_label(None, Path(job.labels), job.sequence, t, sq.image(t), sq.image_hw)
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

    # pass 2: fuse each frame's embeddings over its window; average per voxel
    t_lift = time.perf_counter()
    stack = FeatureStack(min(config.window, n))
    views: dict = {}
    sums = None
    need_depth = config.visibility == "depth"
    for f in progress(frames, "query: fusing", length=len(frames)):
        lo, hi = window_range(f.frame, n, config.window)
        for k in list(views):
            if not lo <= k < hi:
                del views[k]
        for k in range(lo, hi):
            has_depth = k in views and views[k].depth is not None
            if k not in views or ((need_depth or k == f.frame) and not has_depth):
                views[k] = sq.view(k, with_depth=need_depth or k == f.frame)
            if k not in stack:
                raw = scorer.raw(sq.image(k))
                h, w, d = raw.shape
                check_text_dimension(d, text, job.model)
                unit = unit_rows(raw.reshape(h * w, d)).reshape(h, w, d)
                stack.put(k, FeatureMap.from_dense(unit, sq.image_hw))
        if len(f.uv) == 0:
            continue
        res = lift_window(f.uv, f.frame - lo, [views[k] for k in range(lo, hi)],
                          stack.window(range(lo, hi)), config.visibility, config.depth_ratio,
                          "mean-logits", rows_sum=threaded_rows_sum)
        if sums is None:
            sums = np.zeros((m, res.scores.shape[1]), dtype=np.float64)
        sums += scatter_sum(f.voxel, res.scores, m)
    seconds_lift = time.perf_counter() - t_lift
    if sums is None:
        raise FileFormatError(where=dump.path, expected="valid depth in the chosen frames",
                              found="no valid pixel", fix="check the dump's depth maps")
    features = sums / np.maximum(counts, 1)[:, None]
    if config.score == "cosine":
        scores = cosine_scores(features, text)
    else:
        scores = relevancy_scores(features, text, negatives, config.temperature)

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
    _write_outputs(job, out, queries, scores, centres, colour, voxel_labels, frames, sq)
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
    from ..io.results import write_result

    write_result(result, out / "query.json")
    return result


def _write_outputs(job: QueryJob, out: Path, queries, scores, centres, colour, voxel_labels,
                   frames: list[_Frame], sq) -> None:
    from ..io.atomic import atomic_path
    from ..io.pointclouds import write_ply
    from ..io.render_png import scalar_colours, value_range
    from ..io.images import read_rgb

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
        from ..io.figures import save_heat_overlay_png, save_query_panel
        from ..io.render_png import render_cloud, save_cloud_png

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
            heat = _frame_heat(f, s, sq, config.stride)
            rgb = read_rgb(sq.image(f.frame))
            save_heat_overlay_png(folder / "frames" / f"{f.frame:06d}.png", rgb, heat,
                                  f'"{q}" in frame {f.frame:06d} (each pixel: its voxel\'s '
                                  f"{config.score}; white outline: above tau)",
                                  vmin=vmin, vmax=vmax, value_label=score_name, tau=config.tau)
        mid = frames[len(frames) // 2]
        rgb = read_rgb(sq.image(mid.frame))
        picture, _, _ = render_cloud(centres, scalar_colours(s, vmin, vmax), camera=camera,
                                     poses=poses, K=Ks, frame_hw=depth_hw)
        save_query_panel(folder / "panel.png", rgb, picture,
                         _frame_heat(mid, s, sq, config.stride),
                         sq.dump.depth(sq.entry(mid.frame)), q, vmin=vmin, vmax=vmax,
                         value_label=score_name, tau=config.tau,
                         frame_label=f"{job.sequence}/{mid.frame:06d}")


def _frame_heat(f: _Frame, scores: np.ndarray, sq, stride: int) -> np.ndarray:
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
