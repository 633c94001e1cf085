"""SemanticKITTI labels of KITTI odometry scans (Behley et al., ICCV 2019): layout and map.

``ROOT/sequences/SS/labels/%06d.label`` beside each ``velodyne/%06d.bin`` (the format is read by
io/semantic_kitti.py). Semantic ids map to Cityscapes trainIds by the table shipped as
``presets/semantic_kitti.toml`` (its ``source`` names SemanticKITTI's ``semantic-kitti.yaml``);
:func:`learning_map` reads it, :func:`train_ids` applies it. An id that is not in
SemanticKITTI's list is an error naming the file.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np

from ..cityscapes import CLASSES, IGNORE, NUM_CLASSES
from ..errors import FileFormatError
from ..io.semantic_kitti import read_label_file, semantic_ids
from .kitti_names import SEQUENCES

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

TABLE = "semantic_kitti.toml"
LABELS_DIR = "labels"


def labels_folder(root: str | Path, seq: str) -> Path:
    """``ROOT/sequences/SS/labels``."""
    return Path(root) / SEQUENCES / seq / LABELS_DIR


def label_file(root: str | Path, seq: str, frame: int) -> Path:
    """``ROOT/sequences/SS/labels/%06d.label``."""
    return labels_folder(root, seq) / f"{frame:06d}.label"


@dataclass(frozen=True)
class LearningMap:
    """SemanticKITTI semantic id -> Cityscapes trainId.

    lut: (65536,) int16, the trainId (0..18, 255 not scored) of each semantic id, -1 for ids
        the table does not list. names: id -> SemanticKITTI name. source: where it comes from.
    """

    lut: np.ndarray
    names: dict
    source: str
    description: str

    @property
    def scored_classes(self) -> tuple[int, ...]:
        """TrainIds that some SemanticKITTI id maps to (the others are undefined on LiDAR)."""
        ids = np.unique(self.lut[(self.lut >= 0) & (self.lut != IGNORE)])
        return tuple(int(i) for i in ids)

    def sources_of(self, train_id: int) -> list[int]:
        """SemanticKITTI ids mapped to ``train_id`` (sorted)."""
        return [int(i) for i in np.flatnonzero(self.lut == train_id)]


@lru_cache(maxsize=None)
def learning_map(text: str | None = None) -> LearningMap:
    """The shipped table (``protocols/semantic_kitti.toml``), or the TOML ``text`` given."""
    where = f"vlrc_eval.presets/{TABLE}"
    if text is None:
        text = resources.files("vlrc_eval.presets").joinpath(TABLE).read_text(encoding="utf-8")
    table = tomllib.loads(text)
    lut = np.full(1 << 16, -1, dtype=np.int16)
    names = {}
    for key, entry in table.get("ids", {}).items():
        sid, train_id = int(key), int(entry["train_id"])
        if not (0 <= sid < 1 << 16) or not (0 <= train_id < NUM_CLASSES or train_id == IGNORE):
            raise FileFormatError(where=where, expected="ids 0..65535 mapped to trainIds "
                                  f"0..{NUM_CLASSES - 1} or {IGNORE}",
                                  found=f"{key} -> {train_id}", fix="repair the table")
        lut[sid] = train_id
        names[sid] = str(entry["name"])
    return LearningMap(lut=lut, names=names, source=str(table.get("source", "")),
                       description=str(table.get("description", "")))


def train_ids(raw: np.ndarray, where, mapping: LearningMap | None = None) -> np.ndarray:
    """(N,) uint32 raw labels -> (N,) int64 Cityscapes trainIds (255 = not scored).

    An id the table does not list is a FileFormatError naming ``where`` (the .label file).
    """
    mapping = mapping or learning_map()
    sem = semantic_ids(raw)
    out = mapping.lut[sem].astype(np.int64)
    bad = out < 0
    if bad.any():
        values = np.unique(sem[bad])
        raise FileFormatError(where=where, expected="SemanticKITTI semantic ids (lower 16 "
                              "bits) of its label list (0, 1, 10 .. 99, 252 .. 259)",
                              found=f"id(s) {', '.join(map(str, values[:5].tolist()))}",
                              fix="use SemanticKITTI's .label files (semantic id in the lower "
                              "16 bits, instance id in the upper 16)")
    return out


def unscored_class_names(mapping: LearningMap | None = None) -> list[str]:
    """Cityscapes classes that no SemanticKITTI id maps to (undefined on LiDAR labels)."""
    scored = set((mapping or learning_map()).scored_classes)
    return [name for k, name in enumerate(CLASSES) if k not in scored]


def lidar_train_ids(root: str | Path, seq: str, frame: int, n_points: int) -> np.ndarray:
    """(n_points,) int64 Cityscapes trainIds (255 not scored) of one scan's SemanticKITTI
    labels under ``root``: what ``kitti-seg --lidar-labels`` and ``label-agreement`` read."""
    path = label_file(root, seq, frame)
    return train_ids(read_label_file(path, n_points), path)
