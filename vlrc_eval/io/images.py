"""Image files: RGB pixels and image sizes (one reader for every command).

``png_size`` reads a PNG's IHDR header only (no decoding), ``jpeg_size`` a JPEG's
start-of-frame marker, ``image_hw`` gives (H, W) of any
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


def jpeg_size(path: str | Path) -> tuple[int, int] | None:
    """(W, H) pixels from a JPEG's start-of-frame marker (no decoding); None when the file is
    not a readable JPEG."""
    try:
        with open(path, "rb") as handle:
            if handle.read(2) != b"\xff\xd8":
                return None
            while True:
                byte = handle.read(1)
                while byte == b"\xff":  # fill bytes before a marker
                    byte = handle.read(1)
                if not byte:
                    return None
                marker = byte[0]
                if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
                    continue  # markers without a length
                head = handle.read(2)
                if len(head) < 2:
                    return None
                length = struct.unpack(">H", head)[0]
                if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
                    body = handle.read(5)
                    if len(body) < 5:
                        return None
                    h, w = struct.unpack(">HH", body[1:5])
                    return w, h
                handle.seek(length - 2, 1)
    except OSError:
        return None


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
    size = png_size(path) or jpeg_size(path)
    if size is not None:
        return size[1], size[0]
    return read_rgb(path).shape[:2]
