"""mmseg's sliding-window inference, numpy only (docs/design.md section 4).

``slide_windows`` lists the windows of mmseg's ``slide_inference`` (``EncoderDecoder.
slide_inference``): ``h_grids = max(H - h + sh - 1, 0) // sh + 1`` (same for w); window
``y1 = i * sh, y2 = min(y1 + h, H), y1 = max(y2 - h, 0)`` (same for x), so the last windows are
shifted back inside the image and a window is never larger than the image. ``stitch`` resizes
each window's output bilinearly with half-pixel centres (align_corners=False) to the window,
sums them and divides by the per-pixel count.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

Box = tuple[int, int, int, int]  # (y1, y2, x1, x2), pixels of the resized image, end exclusive


def slide_windows(image_hw: tuple[int, int], crop: tuple[int, int],
                  stride: tuple[int, int]) -> list[Box]:
    """Windows (y1, y2, x1, x2) of an (H, W) image, row by row as mmseg visits them."""
    H, W = int(image_hw[0]), int(image_hw[1])
    h, w = int(crop[0]), int(crop[1])
    sh, sw = int(stride[0]), int(stride[1])
    h_grids = max(H - h + sh - 1, 0) // sh + 1
    w_grids = max(W - w + sw - 1, 0) // sw + 1
    boxes = []
    for i in range(h_grids):
        for j in range(w_grids):
            y1, x1 = i * sh, j * sw
            y2, x2 = min(y1 + h, H), min(x1 + w, W)
            y1, x1 = max(y2 - h, 0), max(x2 - w, 0)
            boxes.append((y1, y2, x1, x2))
    return boxes


def resize_hwc(hwc: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    """(h, w, C) float32 -> (H, W, C) float32 C-contiguous, bilinear, half-pixel centres
    (cv2.INTER_LINEAR, which is torch's ``interpolate(mode="bilinear", align_corners=False)``).
    Channels go to OpenCV 256 at a time (it resizes at most 512 at once); each channel's
    arithmetic does not depend on how many travel together."""
    import cv2

    H, W = int(hw[0]), int(hw[1])
    hwc = np.ascontiguousarray(hwc, dtype=np.float32)
    if hwc.shape[:2] == (H, W):
        return hwc
    C = hwc.shape[2]
    if C <= 256:
        return cv2.resize(hwc, (W, H), interpolation=cv2.INTER_LINEAR).reshape(H, W, C)
    out = np.empty((H, W, C), np.float32)
    for c0 in range(0, C, 256):
        part = np.ascontiguousarray(hwc[:, :, c0:c0 + 256])
        out[:, :, c0:c0 + 256] = cv2.resize(part, (W, H),
                                            interpolation=cv2.INTER_LINEAR).reshape(H, W, -1)
    return out


def resize_map(out: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    """(C, h, w) float32 -> (C, H, W) float32, bilinear, half-pixel centres (as
    :func:`resize_hwc`). The result is a channel-first view of a cell-major (H, W, C) array;
    an input that is such a view is read without a copy."""
    return resize_hwc(np.asarray(out, np.float32).transpose(1, 2, 0), hw).transpose(2, 0, 1)


def stitch(outputs: Sequence[np.ndarray], boxes: Sequence[Box],
           image_hw: tuple[int, int]) -> np.ndarray:
    """outputs: one (C, h_i, w_i) float32 map per window; boxes: the windows. Returns the
    (C, H, W) float32 mean of the window outputs resized to their windows: a channel-first
    view of a cell-major (H, W, C) array, summed row-contiguously (the same float32 additions,
    window by window, as a channel-first sum)."""
    H, W = int(image_hw[0]), int(image_hw[1])
    C = outputs[0].shape[0]
    total = np.zeros((H, W, C), np.float32)
    count = np.zeros((H, W, 1), np.float32)
    for out, (y1, y2, x1, x2) in zip(outputs, boxes):
        window = np.asarray(out, np.float32).transpose(1, 2, 0)
        total[y1:y2, x1:x2] += resize_hwc(window, (y2 - y1, x2 - x1))
        count[y1:y2, x1:x2] += 1
    # every pixel is covered by construction (the windows tile the image)
    total /= count
    return total.transpose(2, 0, 1)
