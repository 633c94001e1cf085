"""Image files: RGB pixels and image sizes (one reader for every command).

``png_size`` reads a PNG's IHDR header only (no decoding), ``image_hw`` gives (H, W) of any
image (the header for a PNG, else the decoded image), ``read_rgb`` decodes to RGB.
"""
from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from ..errors import FileFormatError

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_size(path: str | Path) -> tuple[int, int] | None:
    """(W, H) pixels from a PNG's IHDR header; None when the file is not a readable PNG."""
    try:
        with open(path, "rb") as handle:
            head = handle.read(24)
    except OSError:
        return None
    if len(head) < 24 or head[:8] != PNG_SIGNATURE or head[12:16] != b"IHDR":
        return None
    return struct.unpack(">II", head[16:24])


def read_rgb(path: str | Path) -> np.ndarray:
    """(H, W, 3) uint8 RGB of an image file."""
    import cv2

    path = Path(path)
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise FileFormatError(where=path, expected="a readable image (PNG/JPEG)",
                              found="no such file" if not path.is_file() else "unreadable data",
                              fix="check the image folder (KITTI: the colour images of camera 2)")
    return np.ascontiguousarray(image[:, :, ::-1])


def image_hw(path: str | Path) -> tuple[int, int]:
    """(H, W) pixels of an image file (PNG header, else decoded)."""
    size = png_size(path)
    if size is not None:
        return size[1], size[0]
    return read_rgb(path).shape[:2]
