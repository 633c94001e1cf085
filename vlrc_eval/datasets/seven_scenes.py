"""Microsoft 7-Scenes sequences: ``seq-XX/frame-XXXXXX.{color.png, depth.png, pose.txt}``.

- depth: 16-bit PNG in millimetres; 65535 (and 0) = no depth (the dataset's own marker);
- pose: a 4x4 camera-to-world matrix as text (``T_world_cam``, the toolkit's convention);
- K: the depth camera's, which the dataset page states and no file holds: fx = fy = 585,
  (cx, cy) = (320, 240) pixels for the 640x480 depth images (Shotton et al. 2013, the 7-Scenes
  download page). A depth image of another size is an error (K would not be known).
"""
from __future__ import annotations

import re
from functools import cached_property
from pathlib import Path

import numpy as np

from .._checks import check_finite
from ..errors import FileFormatError, ShapeError
from ..io.depth_files import read_depth
from ..io.numeric_rows import read_numeric_rows

FRAME = re.compile(r"^frame-(\d{6})\.depth\.png$")
DEPTH_MM_INVALID = 65535
K_DEPTH = np.array([[585.0, 0.0, 320.0], [0.0, 585.0, 240.0], [0.0, 0.0, 1.0]])
DEPTH_HW = (480, 640)


def is_seven_scenes(folder: Path) -> bool:
    """Whether ``folder`` holds 7-Scenes ``frame-XXXXXX.depth.png`` files."""
    return folder.is_dir() and any(FRAME.match(p.name) for p in folder.iterdir())


class SevenScenesSequence:
    """One 7-Scenes sequence folder, read one frame at a time.

    frames: (N,) int64 frame numbers. depth(i): (480, 640) float32 metres, 0 = none.
    K(i): (3, 3) float64 pixels. pose(i): (4, 4) float64 T_world_cam.
    """

    def __init__(self, folder: str | Path, name: str | None = None):
        self.path = Path(folder)
        self.name = name or self.path.name
        if not is_seven_scenes(self.path):
            raise FileFormatError(where=self.path, expected="7-Scenes frame-XXXXXX.depth.png "
                                  "files", found="none", fix="pass a seq-XX folder")

    @cached_property
    def frames(self) -> np.ndarray:
        found = sorted(int(m.group(1)) for p in self.path.iterdir() if (m := FRAME.match(p.name)))
        return np.asarray(found, dtype=np.int64)

    def __len__(self) -> int:
        return len(self.frames)

    def depth(self, i: int) -> np.ndarray:
        path = self.path / f"frame-{int(self.frames[i]):06d}.depth.png"
        raw = read_depth(path, png_scale=1.0)  # the uint16 values themselves
        if raw.shape != DEPTH_HW:
            raise ShapeError(where=path, expected="a 640x480 depth image (the K the dataset "
                             "states is for that size)", found=f"{raw.shape[1]}x{raw.shape[0]}",
                             fix="pass the dataset's own depth images")
        depth = raw / np.float32(1000.0)
        depth[raw == DEPTH_MM_INVALID] = 0.0
        return depth.astype(np.float32)

    def K(self, i: int) -> np.ndarray:  # noqa: ARG002 - one camera for every frame
        return K_DEPTH.copy()

    def pose(self, i: int) -> np.ndarray:
        path = self.path / f"frame-{int(self.frames[i]):06d}.pose.txt"
        if not path.is_file():
            raise FileFormatError(where=path, expected="the frame's 4x4 pose", found="no such "
                                  "file", fix="keep each frame's pose.txt beside its depth")
        T = read_numeric_rows(path, "a 4x4 camera-to-world matrix (4 numbers a row)", (4,))
        if T.shape != (4, 4):
            raise FileFormatError(where=path, expected="4 rows of 4 numbers",
                                  found=f"{T.shape[0]} rows", fix="write the 4x4 matrix")
        check_finite(T, "pose", where=str(path), fix="write a finite pose")
        return np.asarray(T, dtype=np.float64)
