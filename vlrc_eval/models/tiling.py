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


def resize_map(out: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    """(C, h, w) float32 -> (C, H, W) float32, bilinear, half-pixel centres (cv2.INTER_LINEAR,
    which is torch's ``interpolate(mode="bilinear", align_corners=False)``)."""
    import cv2

    H, W = int(hw[0]), int(hw[1])
    if out.shape[1:] == (H, W):
        return out
    chunks = []
    for c0 in range(0, out.shape[0], 256):  # OpenCV resizes at most 512 channels at once
        part = np.ascontiguousarray(out[c0:c0 + 256].transpose(1, 2, 0))
        r = cv2.resize(part, (W, H), interpolation=cv2.INTER_LINEAR)
        chunks.append(r.reshape(H, W, -1).transpose(2, 0, 1))
    return np.concatenate(chunks, axis=0)


def stitch(outputs: Sequence[np.ndarray], boxes: Sequence[Box],
           image_hw: tuple[int, int]) -> np.ndarray:
    """outputs: one (C, h_i, w_i) float32 map per window; boxes: the windows. Returns the
    (C, H, W) float32 mean of the window outputs resized to their windows."""
    H, W = int(image_hw[0]), int(image_hw[1])
    C = outputs[0].shape[0]
    total = np.zeros((C, H, W), np.float32)
    count = np.zeros((H, W), np.float32)
    for out, (y1, y2, x1, x2) in zip(outputs, boxes):
        total[:, y1:y2, x1:x2] += resize_map(np.asarray(out, np.float32), (y2 - y1, x2 - x1))
        count[y1:y2, x1:x2] += 1
    # every pixel is covered by construction (the windows tile the image)
    total /= count[None]
    return total
