"""Pseudo labels of KITTI frames (docs/design.md section 3): a folder ``LABELS/SS/%06d.png`` of
Cityscapes trainIds, or a labeler whose outputs the model output cache keeps.

The PNG format (single-channel uint8 trainIds, 255 ignore) is read and written by io/labels.py;
this module decides where a frame's labels lie and which source gives them.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import FileFormatError
from ..io.labels import check_labels, read_label_png


def label_path(root: str | Path, seq: str, frame: int) -> Path:
    """``LABELS/SS/%06d.png``."""
    return Path(root) / seq / f"{frame:06d}.png"


def frame_labels(labeler, folder: Path | None, seq: str, frame: int, image_path: Path,
                 image_hw) -> np.ndarray:
    """(H, W) uint8 trainIds of a frame.

    labeler: an object with ``labels(image_path) -> (H, W) uint8`` whose outputs are cached
    by content (models.scoring.Labeler with an OutputCache: the labeler's sha256, its
    preprocessing and the image's bytes, never a sequence name or frame number), or None:
    then ``folder`` is the user's label folder ``LABELS/SS/%06d.png``, read, never written.
    """
    if labeler is not None:
        labels = np.asarray(labeler.labels(image_path))
        if labels.shape != tuple(image_hw):
            raise FileFormatError(where=image_path, expected=f"labels of the image's size "
                                  f"{image_hw[1]}x{image_hw[0]}",
                                  found=f"{labels.shape[1]}x{labels.shape[0]}",
                                  fix="check the labeler's output")
        return check_labels(labels, image_path)
    return read_label_png(label_path(folder, seq, frame), image_hw)


@dataclass(frozen=True)
class PseudoLabels:
    """One source of pseudo labels: a labeler (its labels cached by content) or, without
    one, the label folder ``folder``."""

    folder: Path | None = None
    labeler: object | None = None

    def labels(self, seq: str, frame: int, image_path: Path, image_hw) -> np.ndarray:
        """(H, W) uint8 trainIds of one frame (see :func:`frame_labels`)."""
        return frame_labels(self.labeler, self.folder, seq, frame, image_path, image_hw)

    def written(self, seq: str, frame: int) -> bool:
        """Whether the label folder already holds the frame's PNG."""
        return self.folder is not None and label_path(self.folder, seq, frame).is_file()
