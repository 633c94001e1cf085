"""``vlrc-eval kitti-seg``: the KITTI zero-shot open-vocabulary 3D segmentation protocol.

docs/design.md section 5, per evaluated target frame t of a sequence of N frames (N = lines of
``times.txt``): window ``lo = clamp(t - W // 2, 0, N - W)``; reference points = the LiDAR points
of frame t in image_2 (``p = P2 @ Tr @ [x y z 1]``, z > 0, rounded pixel inside the image) with
the pseudo label at their pixel, 255 dropped; lifting with the dump's depth, K and
``T_world_cam``; visibility (bounds | depth); fusion of the dense model's class logits
(mean-logits by default); label = argmax; one int64 confusion matrix over every point of every
frame and sequence.

``run(KittiSegJob) -> Result``; every number is recomputed from ``state`` by ``finalize``, so
``merge_results`` of shards equals the single run exactly (confusion matrices add).
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from ..cityscapes import CLASSES, DEFAULT_PROMPT, NUM_CLASSES
from ..errors import ConfigError, FileFormatError, IncompatibleStateError
from ..geometry.lifting import (FUSIONS, VISIBILITIES, FeatureMap, FeatureStack, ViewGeometry,
                                window_range)
from ..geometry.pinhole import GridMap
from ..io.kitti_frames import SequenceInputs, reference_points
from ..io.tables import Column
from ..metrics.confusion import add_confusions, per_class_scores, segmentation_scores
from ..schema import Result
from .cache_dir import default_cache_dir, labels_folder
from .frame_range import parse_frames, plan_frames
from .kernels import parallel_lift
from .merging import check_mergeable
from .progress import progress

REGION_MODES = ("none", "slic")
SLIC_PARAMS = {"n_segments": 1000, "compactness": 10.0, "start_label": 0}


@dataclass(frozen=True)
class KittiSegConfig:
    """Protocol settings that decide the numbers (docs/design.md section 5)."""

    window: int = 10
    visibility: str = "bounds"
    depth_ratio: float = 0.25
    fusion: str = "mean-logits"
    regions: str = "none"  # none | slic | a folder of mask PNGs (its path)
    classes: tuple[str, ...] = CLASSES
    prompt: str = DEFAULT_PROMPT
    frames: str | None = None  # START:STOP
    stride: int = 1

    def validate(self) -> None:
        if self.window < 1:
            raise ConfigError(where="--window", expected="at least 1 frame",
                              found=str(self.window), fix="use the protocol's 10")
        if self.visibility not in VISIBILITIES:
            raise ConfigError(where="--visibility", expected=f"one of {', '.join(VISIBILITIES)}",
                              found=repr(self.visibility), fix="pick a listed value")
        if self.fusion not in FUSIONS:
            raise ConfigError(where="--fusion", expected=f"one of {', '.join(FUSIONS)}",
                              found=repr(self.fusion), fix="pick a listed value")
        if not (self.depth_ratio > 0 and np.isfinite(self.depth_ratio)):
            raise ConfigError(where="--depth-ratio", expected="a ratio > 0",
                              found=str(self.depth_ratio), fix="use the protocol's 0.25")
        if self.stride < 1:
            raise ConfigError(where="--frame-stride", expected="a stride >= 1",
                              found=str(self.stride),
                              fix="pass --frame-stride 1 to evaluate every frame")
        if len(self.classes) != NUM_CLASSES:
            raise ConfigError(where="--classes", expected=f"{NUM_CLASSES} class names (the "
                              "trainIds 0..18 of the pseudo labels)",
                              found=f"{len(self.classes)}", fix="list one name per trainId")
        parse_frames(self.frames)


def classes_option(value: str | None) -> tuple[str, ...]:
    """``cityscapes`` or a text file with one class name per line (19 lines, trainId order)."""
    if value in (None, "cityscapes"):
        return CLASSES
    path = Path(value)
    if not path.is_file():
        raise ConfigError(where="--classes", expected="'cityscapes' or a file of 19 names",
                          found=repr(value), fix="pass --classes cityscapes")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise FileFormatError(where=path, expected="UTF-8 text, one class name per line",
                              found="other bytes",
                              fix="save the class list as UTF-8 text") from None
    names = tuple(line.strip() for line in text.splitlines() if line.strip())
    if len(names) != NUM_CLASSES:
        raise ConfigError(where=path, expected=f"{NUM_CLASSES} class names (the trainIds "
                              f"0..{NUM_CLASSES - 1} of the pseudo labels)",
                              found=f"{len(names)}", fix="list one name per trainId, one a line")
    return names


@dataclass(frozen=True)
class KittiSegJob:
    """What to evaluate. Paths and run settings; ``config`` holds the protocol."""

    kitti: Path
    pred: Path
    model: Path
    sequences: tuple[str, ...] | None = None
    labels: Path | None = None
    labeler: Path | None = None
    evalset: Path | None = None
    text_embeddings: Path | None = None
    text_encoder: Path | None = None
    tokenizer: Path | None = None
    cache: Path | None = None
    device: str = "cpu"
    shard: tuple[int, int] = (0, 1)
    save_clouds: Path | None = None
    save_vis: Path | None = None
    config: KittiSegConfig = field(default_factory=KittiSegConfig)


DEVICES = ("cpu", "cuda")


def job_from_options(*, kitti, pred, model, sequences=None, text_embeddings=None,
                     text_encoder=None, tokenizer=None, labels=None, labeler=None, evalset=None,
                     classes="cityscapes", prompt=DEFAULT_PROMPT, window=10,
                     visibility="bounds", depth_ratio=0.25, fusion="mean-logits",
                     regions="none", frames=None, stride=1, cache=None, shard=None,
                     device="cpu", save_clouds=None, save_vis=None) -> KittiSegJob:
    """The Job of ``vlrc-eval kitti-seg`` from its options (plain values: paths, "00,08",
    "START:STOP", "I/N"); the protocol's settings are validated here."""
    from .options import as_path, check_choice, parse_sequences, parse_shard

    if (text_encoder is None) != (tokenizer is None):
        raise ConfigError(where="--text-encoder/--tokenizer", expected="both or neither",
                          found="only one", fix="pass the encoder with its tokenizer.json")
    if regions not in REGION_MODES and not Path(regions).is_dir():
        raise ConfigError(where="--regions", expected="none, slic or a folder of mask PNGs",
                          found=repr(regions), fix="check the folder path")
    config = KittiSegConfig(window=window, visibility=visibility, depth_ratio=depth_ratio,
                            fusion=fusion, regions=str(regions), classes=classes_option(classes),
                            prompt=prompt, frames=frames, stride=stride)
    config.validate()
    return KittiSegJob(kitti=Path(kitti), pred=Path(pred), model=Path(model),
                       sequences=parse_sequences(sequences), labels=as_path(labels),
                       labeler=as_path(labeler), evalset=as_path(evalset),
                       text_embeddings=as_path(text_embeddings),
                       text_encoder=as_path(text_encoder), tokenizer=as_path(tokenizer),
                       cache=as_path(cache), device=check_choice("--device", device, DEVICES),
                       shard=parse_shard(shard), save_clouds=as_path(save_clouds),
                       save_vis=as_path(save_vis), config=config)


# --- the run ---------------------------------------------------------------------------------
class _Timer:
    def __init__(self):
        self.io = 0.0
        self.lifting = 0.0
        self.lifting_cpu = 0.0


def _open_models(job: KittiSegJob, cache):
    from ..models.onnx_model import DenseModel
    from ..models.scoring import ClassScorer, Labeler
    from ..models.text import class_prompts, encode_prompts, load_text_embeddings

    config = job.config
    model = DenseModel.open(job.model, job.device)
    text, text_info = None, {}
    if model.output == "embeddings":
        prompts = class_prompts(config.classes, config.prompt)
        if job.text_embeddings is not None:
            stored, text = load_text_embeddings(job.text_embeddings, len(config.classes))
            text_info = {"text_embeddings": str(job.text_embeddings), "prompts": stored or prompts}
        elif job.text_encoder is not None and job.tokenizer is not None:
            text = encode_prompts(job.text_encoder, job.tokenizer, prompts, job.device)
            text_info = {"text_encoder": str(job.text_encoder), "tokenizer": str(job.tokenizer),
                         "prompts": prompts}
        else:
            raise ConfigError(where="--model", expected="--text-embeddings E.npz, or "
                              "--text-encoder T.onnx with --tokenizer tokenizer.json, for an "
                              "embeddings model", found="neither",
                              fix="pass the text side of the vision-language model")
    scorer = ClassScorer(model, config.classes, cache, text)
    labeler = None
    if job.labeler is not None:
        labeler = Labeler(DenseModel.open(job.labeler, job.device, role="labeler"),
                            CLASSES, None)
    return scorer, labeler, text_info


def _region_ids(regions: str, seq: str, frame: int, image_path: Path, rgb_hw, cache):
    """(H, W) int64 region id of each image pixel (SLIC superpixels or mask PNGs)."""
    import cv2

    if regions == "slic":
        from ..io.images import read_rgb
        from ..models.cache import cache_key, image_digest

        def compute():
            from skimage.segmentation import slic

            return slic(read_rgb(image_path), **SLIC_PARAMS).astype(np.int32)

        if cache is None:
            return compute().astype(np.int64)
        key = cache_key({"product": "slic", "params": SLIC_PARAMS}, image_digest(image_path))
        ids, _ = cache.get_or_compute(key, compute, dtype=np.int32)
        return ids.astype(np.int64)
    path = Path(regions) / seq / f"{frame:06d}.png"
    ids = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if ids is None or ids.ndim != 2 or ids.shape != tuple(rgb_hw):
        raise FileFormatError(where=path, expected=f"a single-channel integer mask PNG of "
                              f"{rgb_hw[1]}x{rgb_hw[0]} (region ids)",
                              found="no such file" if ids is None else f"shape {ids.shape}",
                              fix="save one id image per frame (SAM masks as 16-bit PNG)")
    return ids.astype(np.int64)


def pool_regions(scores: np.ndarray, ids: np.ndarray, image_hw) -> FeatureMap:
    """Average class logits inside regions (before lifting).

    scores: (h, w, C) float32 logits at the model grid. ids: (H, W) int region ids at the image.
    Every image pixel reads the logits bilinearly (docs/design.md section 1); a region's score is
    the
    mean over its pixels. Returns a FeatureMap at the image grid whose cells read their region.
    """
    H, W = image_hw
    dense = FeatureMap.from_dense(scores, image_hw)
    v, u = np.mgrid[0:H, 0:W]
    per_pixel = dense.sample(u.ravel().astype(np.float64), v.ravel().astype(np.float64))
    flat = ids.ravel()
    uniq, rows = np.unique(flat, return_inverse=True)
    counts = np.bincount(rows, minlength=len(uniq)).astype(np.float64)
    table = np.stack([np.bincount(rows, weights=per_pixel[:, c], minlength=len(uniq))
                      for c in range(per_pixel.shape[1])], axis=1) / counts[:, None]
    return FeatureMap(table=table.astype(np.float32), grid_hw=(H, W),
                      to_grid=GridMap.between(image_hw, image_hw), rows=rows.astype(np.intp))


def plan_targets(job: KittiSegJob, lengths: dict[str, int]) -> dict[str, list[int]]:
    """Target frames per sequence after --frames, --frame-stride and --shard."""
    return plan_frames(lengths, job.config.frames, job.config.stride, job.shard)


def _open_dumps(job: KittiSegJob) -> tuple[dict, dict]:
    from ..io.dumps import PredictionDump, list_sequences
    from ..io.kitti import list_kitti_sequences, sequence_length

    available = list_sequences(job.pred)
    names = list(job.sequences) if job.sequences else [s for s in list_kitti_sequences(job.kitti)
                                                       if s in available]
    if not names:
        raise FileFormatError(where=job.pred, expected="dumps named like the KITTI sequences "
                              "(e.g. 00.npz)", found=f"{', '.join(sorted(available))}",
                              fix="name each dump after its sequence, or pass --sequences")
    dumps, lengths = {}, {}
    for seq in names:
        if seq not in available:
            raise FileFormatError(where=job.pred, expected=f"a dump of sequence {seq} "
                                  f"({seq}.npz or {seq}/)",
                                  found=f"{', '.join(sorted(available)) or 'none'}",
                                  fix="dump every evaluated sequence")
        n = sequence_length(job.kitti, seq)
        dump = PredictionDump.open(available[seq], seq)
        if job.config.frames is None and len(dump) < n:
            raise FileFormatError(where=dump.path, expected=f"{n} frames (sequence {seq} has "
                                  f"{n})", found=f"{len(dump)} frames",
                                  fix="dump the whole sequence, or restrict --frames to what "
                                  "the dump covers")
        dumps[seq], lengths[seq] = dump, n
    return dumps, lengths


def run(job: KittiSegJob) -> Result:
    """Evaluate ``job`` (docs/design.md section 5); raises InputError subclasses on bad input."""
    from ..models.cache import OutputCache

    t_start = time.perf_counter()
    config = job.config
    config.validate()
    if job.evalset is None and job.labels is None and job.labeler is None:
        raise ConfigError(where="kitti-seg", expected="--labels LABELS, --labeler SEG.onnx or "
                          "--evalset DIR", found="none", fix="pass the pseudo labels")
    cache_root = Path(job.cache) if job.cache is not None else default_cache_dir()
    cache = OutputCache(cache_root / "outputs")
    scorer, labeler, text_info = _open_models(job, cache)
    timer = _Timer()
    t0 = time.perf_counter()
    dumps, lengths = _open_dumps(job)
    plan = plan_targets(job, lengths)
    labels_dir = None
    if job.evalset is None:
        labels_dir = labels_folder(job.labels, labeler, cache_root)
    else:
        from ..io.evalset import read_manifest

        read_manifest(job.evalset)
    timer.io += time.perf_counter() - t0

    C = len(config.classes)
    state = {"confusion": np.zeros((C, C), np.int64), "per_sequence": {}, "frames": {}}
    total = sum(len(v) for v in plan.values())
    bar = iter(progress(range(total), "kitti-seg", length=total))
    n_points = 0
    for seq, targets in plan.items():
        cm = np.zeros((C, C), np.int64)
        state["frames"][seq] = targets
        if not targets:
            state["per_sequence"][seq] = cm
            continue
        t0 = time.perf_counter()
        sq = SequenceInputs(job.kitti, seq, dumps[seq], lengths[seq],
                            calib=job.evalset is None)
        timer.io += time.perf_counter() - t0
        stack = FeatureStack(min(config.window, sq.n))
        views: dict[int, ViewGeometry] = {}
        for t in targets:
            next(bar, None)
            lo, hi = window_range(t, sq.n, config.window)
            t0 = time.perf_counter()
            uv, gt, label_map = reference_points(sq, t, labels_dir, labeler, job.evalset, True)
            need_depth = config.visibility == "depth"
            for f in list(views):
                if not lo <= f < hi:
                    del views[f]
            for f in range(lo, hi):
                has_depth = f in views and views[f].depth is not None
                if f not in views or ((need_depth or f == t) and not has_depth):
                    views[f] = sq.view(f, with_depth=need_depth or f == t)
            net0 = scorer.seconds_network
            for f in range(lo, hi):
                if f not in stack:
                    stack.put(f, _feature_map(scorer, config, sq, f, cache))
            timer.io += time.perf_counter() - t0 - (scorer.seconds_network - net0)
            t0, c0 = time.perf_counter(), time.process_time()
            window_views = [views[f] for f in range(lo, hi)]
            res = parallel_lift(uv, t - lo, window_views, stack.window(range(lo, hi)),
                                config.visibility, config.depth_ratio, config.fusion)
            pred = res.labels
            cm += np.bincount(gt * C + pred, minlength=C * C).reshape(C, C)
            timer.lifting += time.perf_counter() - t0
            timer.lifting_cpu += time.process_time() - c0
            n_points += len(gt)
            if job.save_clouds is not None:
                _save_cloud(job.save_clouds, sq, t, window_views, t - lo,
                            stack.window(range(lo, hi)), config)
            if job.save_vis is not None:
                from ..io.figures import save_seg_vis
                from ..io.images import read_rgb

                save_seg_vis(job.save_vis, seq, t, read_rgb(sq.image(t)), label_map, uv, gt,
                             pred, views[t].depth, config.classes)
        state["per_sequence"][seq] = cm
        state["confusion"] += cm
    for _ in bar:
        pass
    if job.save_vis is not None:
        from ..io.figures import save_seg_confusion

        save_seg_confusion(job.save_vis, state["confusion"], config.classes,
                           f"kitti-seg confusion ({sum(len(v) for v in plan.values())} frames, "
                           f"{n_points} points)")
    model_runs = scorer.model_runs + (labeler.model_runs if labeler else 0)
    seconds_network = scorer.seconds_network + (labeler.seconds_network if labeler else 0.0)
    stats = {"n_points": n_points, "n_frames": total, "model_runs": model_runs,
             "seconds_network": round(seconds_network, 4),
             "seconds_lifting": round(timer.lifting, 4),
             "cpu_seconds_lifting": round(timer.lifting_cpu, 4), "seconds_io": round(timer.io, 4),
             "seconds_total": round(time.perf_counter() - t_start, 4),
             "cache_hits": cache.hits, "cache_misses": cache.misses,
             "cache_corrupt": cache.corrupt}
    from dataclasses import replace

    from .provenance import frames_record

    inputs = {"kitti": str(job.kitti), "pred": str(job.pred), "model": str(job.model),
              "model_sha256": scorer.model.sha256, "model_output": scorer.model.output,
              "labels": (str(job.evalset) if job.evalset else str(labels_dir)),
              "labels_from": ("evalset" if job.evalset else
                              "labeler" if job.labeler else "folder"),
              "labeler_sha256": labeler.model.sha256 if labeler else None,
              "sequences": list(plan), "device": job.device,
              **frames_record(plan_targets(replace(job, shard=(0, 1)), lengths)),
              **text_info}
    return finalize(config_dict(config, job.shard), inputs, _jsonable_state(state), stats)


def _feature_map(scorer, config: KittiSegConfig, sq: SequenceInputs, frame: int, cache) -> FeatureMap:
    image = sq.image(frame)
    scores = scorer.scores(image)
    if config.regions == "none":
        return FeatureMap.from_dense(scores, sq.image_hw)
    ids = _region_ids(config.regions, sq.seq, frame, image, sq.image_hw, cache)
    return pool_regions(scores, ids, sq.image_hw)


def _save_cloud(folder: Path, sq: SequenceInputs, t: int, views, target: int, features,
                config: KittiSegConfig) -> None:
    """Lift every valid pixel of the target's depth grid and write a palette-coloured PLY."""
    from ..io.pointclouds import write_ply

    view = views[target]
    hd, wd = view.depth.shape
    yv, xv = np.mgrid[0:hd, 0:wd]
    u, v = view.to_depth.to_image(xv.ravel().astype(np.float64), yv.ravel().astype(np.float64))
    H, W = sq.image_hw
    keep = (u >= 0) & (u <= W - 1) & (v >= 0) & (v <= H - 1)
    depth_px = np.stack([xv.ravel(), yv.ravel()], 1)[keep]
    d = view.depth[depth_px[:, 1], depth_px[:, 0]]
    ok = np.isfinite(d) & (d > 0)
    uv = np.stack([u[keep][ok], v[keep][ok]], axis=1)
    res = parallel_lift(uv, target, views, features, config.visibility, config.depth_ratio,
                        config.fusion)
    write_ply(Path(folder) / sq.seq / f"{t:06d}.ply", res.points_world, labels=res.labels)


def _jsonable_state(state: dict) -> dict:
    return {"confusion": np.asarray(state["confusion"]).tolist(),
            "per_sequence": {k: np.asarray(v).tolist() for k, v in state["per_sequence"].items()},
            "frames": {k: [int(f) for f in v] for k, v in state["frames"].items()}}


def config_dict(config: KittiSegConfig, shard: tuple[int, int] = (0, 1)) -> dict:
    out = asdict(config)
    out["classes"] = list(config.classes)
    out["shard"] = f"{shard[0]}/{shard[1]}"
    return out


def finalize(config: dict, inputs: dict, state: dict, stats: dict) -> Result:
    """Every metric from ``state`` alone (merge == single run)."""
    names = list(config.get("classes") or CLASSES)
    cm = np.asarray(state["confusion"], dtype=np.int64)
    iou, acc, support = per_class_scores(cm)
    scores = segmentation_scores(cm)
    n_frames = sum(len(v) for v in state.get("frames", {}).values())
    metrics = {**scores, "n_frames": n_frames}
    per_class = [{"name": n, "iou": i, "acc": a, "support": int(s)}
                 for n, i, a, s in zip(names, iou, acc, support)]
    per_sequence = {}
    for seq in sorted(state.get("per_sequence", {})):
        s = segmentation_scores(np.asarray(state["per_sequence"][seq], dtype=np.int64))
        per_sequence[seq] = {**s, "n_frames": len(state.get("frames", {}).get(seq, []))}
    return Result(command="kitti-seg", config=config, inputs=inputs, metrics=metrics,
                  per_sequence=per_sequence, per_class=per_class, state=state, stats=stats)


def merge_results(results: Sequence[Result]) -> Result:
    """Combine shard results: confusion matrices add (exact); shards must be disjoint."""
    check_mergeable(results, "kitti-seg")
    frames: dict[str, set] = {}
    per_seq: dict[str, list] = {}
    for r in results:
        for seq, fs in r.state.get("frames", {}).items():
            seen = frames.setdefault(seq, set())
            overlap = seen & set(fs)
            if overlap:
                raise IncompatibleStateError(expected="disjoint shards",
                                             found=f"frame {min(overlap)} of {seq} twice",
                                             fix="merge each shard once")
            seen.update(fs)
        for seq, m in r.state.get("per_sequence", {}).items():
            per_seq.setdefault(seq, []).append(m)
    state = {"confusion": add_confusions([r.state["confusion"] for r in results]).tolist(),
             "per_sequence": {s: add_confusions(ms).tolist() for s, ms in per_seq.items()},
             "frames": {s: sorted(fs) for s, fs in frames.items()}}
    stats = {"merged_from": len(results)}
    for key in ("n_points", "n_frames", "model_runs", "seconds_network", "seconds_lifting",
                "seconds_io", "seconds_total"):
        stats[key] = sum(r.stats.get(key, 0) for r in results)
    config = dict(results[0].config, shard="merged")
    return finalize(config, results[0].inputs, state, stats)


COLUMNS = [Column("name", "class", "str"), Column("iou", "IoU", "pct", 3),
           Column("acc", "Acc", "pct", 3), Column("support", "points", "int")]


def summary_table(result: Result) -> tuple[list[dict], list[Column], str]:
    """Per-class IoU / Acc, then the means and one row per sequence (mIoU as IoU, mAcc as
    Acc, points as points)."""
    rows = [dict(r) for r in result.per_class]
    m = result.metrics
    rows.append({"name": "mean (mIoU / mAcc)", "iou": m.get("miou"), "acc": m.get("macc"),
                 "support": m.get("n_points")})
    if len(result.per_sequence) > 1:
        for seq, s in result.per_sequence.items():
            rows.append({"name": f"sequence {seq}", "iou": s.get("miou"), "acc": s.get("macc"),
                         "support": s.get("n_points")})
    c = result.config
    oa = m.get("overall_acc")
    title = (f"kitti-seg (window {c.get('window')}, visibility {c.get('visibility')}, "
             f"fusion {c.get('fusion')}, regions {c.get('regions')}): "
             f"{m.get('n_frames')} frames, overall acc "
             f"{'-' if oa is None else f'{100 * oa:.1f}'} %")
    return rows, COLUMNS, title
