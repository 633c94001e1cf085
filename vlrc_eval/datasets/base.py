"""The one interface every dataset layout gives the protocols (docs/design.md section 8
"Datasets").

A *dataset* is a root folder holding sequences (KITTI) or scenes (ScanNet, Replica, 7-Scenes);
a *sequence* is an ordered set of frames, each with an image, and, where the dataset has them,
its ground-truth geometry and the labelled reference points a protocol scores on. The
protocols ask these questions only through this interface; the file names and folder layouts
live in the dataset's module (``datasets/kitti.py``, ``datasets/scannet.py``, ...), nowhere
else.

Conventions (docs/design.md section 1): poses are ``T_world_cam`` (camera-to-world, OpenCV
camera axes x right, y down, z forward), float64, metres; intrinsics are 3x3 float64 pixels of
the grid they are stated for; depth is z-depth in metres, float32, 0 where there is no value.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class DepthFrame:
    """One frame's ground-truth depth on its own grid.

    depth: (h, w) float32 metres, z-depth in the frame's camera; 0 = no value.
    K: (3, 3) float64 pixels of the depth grid (ScanNet's depth camera differs from its colour
        camera in size and K; KITTI's LiDAR depth uses image_2's K).
    """

    depth: np.ndarray
    K: np.ndarray


@dataclass(frozen=True)
class FramePoints:
    """A target frame's labelled reference points, in row-major pixel order.

    uv: (M, 2) int64 pixels of the frame's image (u = column, v = row).
    labels: (M,) int64 class ids of the benchmark (ignored points already dropped).
    z: (M,) float64 metres, each point's depth in the frame's camera.
    xyz: (M, 3) float64 metres, the points in the sensor frame they were measured in (KITTI:
        the Velodyne frame), or None where the source keeps pixels only (an eval set).
    label_map: (H, W) uint8 dense labels of the frame, or None.
    """

    uv: np.ndarray
    labels: np.ndarray
    z: np.ndarray
    xyz: np.ndarray | None
    label_map: np.ndarray | None


@dataclass(frozen=True)
class ScenePoints:
    """A scene's labelled reference points (ScanNet / Replica mesh vertices).

    xyz: (N, 3) float64 metres in the sequence's ground-truth world frame.
    labels: (N,) int64 class ids of the benchmark; the benchmark's unlabelled id where none.
    instances: (N,) int64 ``label * 1000 + k`` instance ids (0 = none), or None.
    """

    xyz: np.ndarray
    labels: np.ndarray
    instances: np.ndarray | None


class Sequence(ABC):
    """One sequence or scene of a dataset. ``name`` is its id (``00``, ``scene0000_00``);
    ``folder`` the folder errors name; ``image_hw`` the (H, W) of its images (one size a
    sequence, checked)."""

    dataset: str
    name: str
    folder: Path
    image_hw: tuple[int, int]

    @abstractmethod
    def frames(self) -> np.ndarray:
        """(N,) int64 the frame ids that exist, ascending."""

    @abstractmethod
    def image_path(self, frame: int) -> Path:
        """The frame's image file; a missing frame or one of another size is an error."""

    def gt_poses(self) -> np.ndarray | None:
        """(N, 4, 4) float64 ``T_world_cam`` of the image's camera, one per ``frames()`` entry;
        a frame whose ground-truth pose is invalid (ScanNet's ``-inf``) holds NaN. None when the
        dataset has no poses for this sequence."""
        return None

    def gt_intrinsics(self, frame: int) -> np.ndarray | None:
        """(3, 3) float64 pixels of the frame's image, or None."""
        return None

    def gt_depth(self, frame: int) -> DepthFrame | None:
        """The frame's ground-truth depth on its own grid, or None."""
        return None

    def frame_points(self, frame: int) -> FramePoints:
        """The labelled reference points of a target frame (KITTI: LiDAR with pseudo or
        SemanticKITTI labels, or an eval set); a dataset without them raises ConfigError."""
        from ..errors import ConfigError

        raise ConfigError(where=self.folder, expected="per-frame labelled points",
                          found=f"a {self.dataset} sequence (its labels are per scene)",
                          fix="score this dataset with its scene points")

    def scene_points(self) -> ScenePoints:
        """The labelled reference points of the whole scene; a dataset without them raises
        ConfigError."""
        from ..errors import ConfigError

        raise ConfigError(where=self.folder, expected="labelled scene points",
                          found=f"a {self.dataset} sequence (its labels are per frame)",
                          fix="score this dataset with its frame points")


class Dataset(ABC):
    """A dataset root. ``name`` is the layout's name (``kitti``, ``scannet``, ``replica``)."""

    name: str
    root: Path

    @abstractmethod
    def sequences(self) -> list[str]:
        """The sequence / scene names under the root, sorted."""

    @abstractmethod
    def sequence(self, name: str) -> Sequence:
        """One sequence; an unknown name is a FileFormatError naming the root."""

    @abstractmethod
    def fingerprint(self, sequences: list[str]) -> str:
        """A content digest of everything these sequences' scores depend on (for merges and
        caches: never a name or a frame number alone)."""
