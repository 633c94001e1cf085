"""Pseudo-label PNGs (docs/design.md section 3): one uint8 Cityscapes trainId a pixel.

Values 0..18 are classes, 255 is ignore; anything else is an error (a colour PNG or labelIds
instead of trainIds is the usual mistake). Where a frame's PNG lies is the dataset's business
(datasets/pseudo_labels.py).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..cityscapes import IGNORE, NUM_CLASSES
from ..errors import FileFormatError
from .atomic import atomic_path


def check_labels(labels: np.ndarray, where, num_classes: int = NUM_CLASSES) -> np.ndarray:
    """Raise FileFormatError unless every value is in 0..num_classes-1 or 255."""
    labels = np.asarray(labels)
    bad = (labels >= num_classes) & (labels != IGNORE)
    if bad.any():
        values = np.unique(labels[bad])
        raise FileFormatError(where=where, expected=f"trainIds 0..{num_classes - 1} and "
                              f"{IGNORE} (ignore)",
                              found=f"value(s) {', '.join(map(str, values[:5].tolist()))}",
                              fix="write Cityscapes trainIds, not labelIds or colours "
                              "(vlrc-eval make-labels does)")
    return labels


def read_label_png(path: str | Path, image_hw: tuple[int, int] | None = None) -> np.ndarray:
    """(H, W) uint8 trainIds of a single-channel 8-bit PNG."""
    import cv2

    path = Path(path)
    if not path.is_file():
        raise FileFormatError(where=path, expected="a pseudo-label PNG (trainIds)",
                              found="no such file",
                              fix="make the label folder with 'vlrc-eval make-labels' or pass "
                              "--labeler")
    labels = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if labels is None or labels.ndim != 2 or labels.dtype != np.uint8:
        found = "unreadable data" if labels is None else f"shape {labels.shape}, {labels.dtype}"
        raise FileFormatError(where=path, expected="a single-channel 8-bit PNG of trainIds",
                              found=found, fix="write one uint8 trainId per pixel")
    if image_hw is not None and labels.shape != tuple(image_hw):
        raise FileFormatError(where=path, expected=f"labels of the image's size "
                              f"{image_hw[1]}x{image_hw[0]}",
                              found=f"{labels.shape[1]}x{labels.shape[0]}",
                              fix="make labels at the image's resolution")
    return check_labels(labels, path)


def write_label_png(path: str | Path, labels: np.ndarray) -> Path:
    """Atomically write (H, W) uint8 trainIds as a PNG."""
    import cv2

    labels = check_labels(np.asarray(labels, dtype=np.uint8), path)
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), labels):
            raise FileFormatError(where=path, expected="a writable PNG", found="a write error",
                                  fix="check the output folder")
    return Path(path)
