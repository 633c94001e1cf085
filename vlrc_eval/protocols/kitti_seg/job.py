"""``vlrc-eval kitti-seg``'s settings: the config (docs/design.md section 5), the Job the CLI and
the API build (``job_from_options``), the class and batch options, and the config a Job resolves
to (``_resolve``: the label oracle, the prompt)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...cityscapes import CLASSES, NUM_CLASSES
from ...errors import ConfigError, FileFormatError
from ...geometry.lifting import FUSIONS, VISIBILITIES
from ..common.frame_range import parse_frames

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
    # the prompt template applied (embeddings models); None when no prompt applies (a logits
    # model's prompts are baked in at export: its sidecar classes go to inputs)
    prompt: str | None = None
    frames: str | None = None  # START:STOP
    cache_dtype: str = "float16"  # how the dense model's logits are cached (docs/kitti-seg.md)
    frame_stride: int = 1  # --frame-stride: every k-th target frame
    geometry: str = "pred"  # pred | gt-poses | lidar (docs/kitti-seg.md, the geometry ladder)
    ladder: bool = False  # every rung in one run
    exclude_target: bool = False  # the other views alone
    unseen: str | None = None  # wrong | ignore; None: wrong (ignore for the label oracle)

    def validate(self) -> None:
        from .ladder import RUNGS
        from .scoring import UNSEEN

        if self.geometry not in RUNGS:
            raise ConfigError(where="--geometry", expected=f"one of {', '.join(RUNGS)}",
                              found=repr(self.geometry), fix="pick a listed value (pred is "
                              "the protocol)")
        if self.unseen is not None and self.unseen not in UNSEEN:
            raise ConfigError(where="--unseen", expected=f"one of {', '.join(UNSEEN)}",
                              found=repr(self.unseen), fix="pick a listed value")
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
        if self.frame_stride < 1:
            raise ConfigError(where="--frame-stride", expected="a stride >= 1",
                              found=str(self.frame_stride),
                              fix="pass --frame-stride 1 to evaluate every frame")
        if len(self.classes) != NUM_CLASSES:
            raise ConfigError(where="--classes", expected=f"{NUM_CLASSES} class names (the "
                              "trainIds 0..18 of the pseudo labels)",
                              found=f"{len(self.classes)}", fix="list one name per trainId")
        parse_frames(self.frames)


def classes_option(value: str | None) -> tuple[str, ...]:
    """``cityscapes`` or a text file with one class a line (19 lines, trainId order); a line
    may give several comma-separated names (synonyms, ``person,pedestrian``: the class logit is
    the maximum over its names). Returns one entry per class, names joined by ","."""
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
    from ...models.scoring import class_synonyms

    lines = [line.strip() for line in text.splitlines() if line.strip()]
    try:
        names = tuple(",".join(g) for g in class_synonyms(lines))
    except ConfigError as exc:
        raise ConfigError(where=path, expected=exc.expected, found=exc.found,
                          fix=exc.fix) from None
    if len(names) != NUM_CLASSES:
        raise ConfigError(where=path, expected=f"{NUM_CLASSES} class names (the trainIds "
                              f"0..{NUM_CLASSES - 1} of the pseudo labels)",
                              found=f"{len(names)}", fix="list one name per trainId, one a line")
    return order_by_name(names, path)


def order_by_name(names: tuple[str, ...], where) -> tuple[str, ...]:
    """A class list in trainId order, matched by name where the names say which class a line
    is: a line naming a Cityscapes class (any of its synonyms, case-insensitive) belongs to
    that class's trainId. All 19 lines named so: the list is reordered to trainId order (the
    file's order does not matter). Lines without a Cityscapes name (free prompts such as
    "asphalt") keep their position, and then every named line must sit at its own trainId,
    else the file is refused: never a silent relabel."""
    known = {name: i for i, name in enumerate(CLASSES)}
    owner: list[int | None] = []
    for pos, line in enumerate(names):
        ids = {known[n.strip().lower()] for n in line.split(",") if n.strip().lower() in known}
        if len(ids) > 1:
            raise ConfigError(where=where, expected="one Cityscapes class per line",
                              found=f"line {pos + 1} names "
                              f"{' and '.join(CLASSES[i] for i in sorted(ids))}",
                              fix="keep one class per line (synonyms of that class only)")
        owner.append(next(iter(ids)) if ids else None)
    if all(o is None for o in owner):
        return names
    if sorted(o for o in owner if o is not None) != sorted(set(o for o in owner
                                                                if o is not None)):
        dup = next(o for o in owner if o is not None and owner.count(o) > 1)
        raise ConfigError(where=where, expected="each Cityscapes class on one line",
                          found=f"{CLASSES[dup]!r} on {owner.count(dup)} lines",
                          fix="name each class once")
    if all(o is not None for o in owner):
        ordered = [""] * NUM_CLASSES
        for line, o in zip(names, owner):
            ordered[o] = line
        return tuple(ordered)
    misplaced = [(pos, o) for pos, o in enumerate(owner) if o is not None and o != pos]
    if misplaced:
        pos, o = misplaced[0]
        raise ConfigError(where=where, expected="class lines in trainId order (a line that "
                          "names a Cityscapes class sits at that class's trainId)",
                          found=f"line {pos + 1} names {CLASSES[o]!r} (trainId {o}) but line "
                          f"{pos + 1} is trainId {pos} ({CLASSES[pos]!r})",
                          fix="put the lines in trainId order, or name all 19 classes (then "
                          "they are matched by name)")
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
    batch: int = 1
    shard: tuple[int, int] = (0, 1)
    save_clouds: Path | None = None
    save_vis: Path | None = None
    vis_frames: int | tuple[int, ...] | str = 5  # protocols/common/pictures.py: which frames to draw
    lidar_labels: Path | None = None  # a SemanticKITTI root: score on its per-point labels
    config: KittiSegConfig = field(default_factory=KittiSegConfig)


LABEL_ORACLE = "labels"  # --model labels: each view's pseudo labels as one-hot logits


def is_label_oracle(model) -> bool:
    return str(model) == LABEL_ORACLE


DEVICES = ("cpu", "cuda")


def job_from_options(*, kitti, pred, model, sequences=None, text_embeddings=None,
                     text_encoder=None, tokenizer=None, labels=None, labeler=None, evalset=None,
                     classes="cityscapes", prompt=None, window=10,
                     visibility="bounds", depth_ratio=0.25, fusion="mean-logits",
                     regions="none", frames=None, frame_stride=1, cache=None, shard=None,
                     device="cpu", batch=1, save_clouds=None, save_vis=None, vis_frames=None,
                     lidar_labels=None, geometry="pred", ladder=False, exclude_target=False,
                     unseen=None, cache_dtype="float16") -> KittiSegJob:
    """The Job of ``vlrc-eval kitti-seg`` from its options (plain values: paths, "00,08",
    "START:STOP", "I/N"); the protocol's settings are validated here."""
    from ...models.cache import CACHE_DTYPES
    from ..common.options import as_path, check_choice, parse_sequences, parse_shard
    from ..common.pictures import parse_vis_frames

    if (text_encoder is None) != (tokenizer is None):
        raise ConfigError(where="--text-encoder/--tokenizer", expected="both or neither",
                          found="only one", fix="pass the encoder with its tokenizer.json")
    if regions not in REGION_MODES and not Path(regions).is_dir():
        raise ConfigError(where="--regions", expected="none, slic or a folder of mask PNGs",
                          found=repr(regions), fix="check the folder path")
    config = KittiSegConfig(window=window, visibility=visibility, depth_ratio=depth_ratio,
                            fusion=fusion, regions=str(regions), classes=classes_option(classes),
                            prompt=prompt, frames=frames, frame_stride=frame_stride,
                            geometry=geometry,
                            ladder=bool(ladder), exclude_target=bool(exclude_target),
                            unseen=unseen,
                            cache_dtype=check_choice("--cache-dtype", cache_dtype, CACHE_DTYPES))
    config.validate()
    return KittiSegJob(kitti=Path(kitti), pred=Path(pred), model=Path(model),
                       sequences=parse_sequences(sequences), labels=as_path(labels),
                       labeler=as_path(labeler), evalset=as_path(evalset),
                       text_embeddings=as_path(text_embeddings),
                       text_encoder=as_path(text_encoder), tokenizer=as_path(tokenizer),
                       cache=as_path(cache), device=check_choice("--device", device, DEVICES),
                       batch=check_batch(batch), shard=parse_shard(shard),
                       save_clouds=as_path(save_clouds),
                       save_vis=as_path(save_vis), vis_frames=parse_vis_frames(vis_frames),
                       lidar_labels=as_path(lidar_labels), config=config)


def check_batch(batch) -> int:
    """--batch as an int >= 1 (ConfigError otherwise)."""
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise ConfigError(where="--batch", expected="a batch of at least 1 image",
                          found=repr(batch), fix="pass --batch 1 (one image at a time)")
    return batch


def _resolve(job: KittiSegJob) -> KittiSegConfig:
    """The configuration as run: the label oracle always leaves the target out and leaves
    points no other view labels out of the confusion; ``unseen`` defaults to wrong."""
    from dataclasses import replace

    config = job.config
    config.validate()
    if is_label_oracle(job.model):
        if config.unseen == "wrong":
            raise ConfigError(where="--unseen", expected="ignore with --model labels (the "
                              "oracle leaves points no other view labels out of the "
                              "confusion)", found="wrong", fix="drop --unseen")
        if job.labels is None and job.labeler is None:
            raise ConfigError(where="--model labels", expected="--labels LABELS or --labeler "
                              "SEG.onnx (each view's pseudo labels are the oracle's logits)",
                              found="neither", fix="pass the pseudo labels")
        return replace(config, exclude_target=True, unseen="ignore")
    return replace(config, unseen=config.unseen or "wrong")
