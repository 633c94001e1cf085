"""One KITTI sequence's frames as the commands read them (docs/design.md section 5 step 2).

``SequenceInputs``: image_2 paths and size, calibration, and one prediction dump's depth grid,
poses and K, checked once per sequence and read per frame as ``ViewGeometry``.
``lidar_label_points``: the LiDAR points of a frame in image_2 with the pseudo label at their
pixel (``p = P2 @ Tr @ [x y z 1]``, z > 0, rounded pixel inside the image, label 255 dropped),
the one rule kitti-seg and make-evalset share. ``scored_points``: a target frame's scored
points, from an evalset or from LiDAR and labels.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..cityscapes import IGNORE
from ..errors import ConventionError, FileFormatError
from ..geometry.lifting import ViewGeometry
from ..geometry.pinhole import GridMap
from ..geometry.transforms import ROTATION_TOL, rotation_defect
from .images import image_hw
from .kitti import image_paths, project_lidar, read_calib, read_velodyne, sequence_dir
from .labels import frame_labels


class SequenceInputs:
    """One sequence's inputs, read per frame.

    kitti: the KITTI root; seq: the sequence name; dump: its ``PredictionDump``; n_frames: the
    sequence's length; calib: read ``calib.txt`` (P2, Tr) for LiDAR projection.
    """

    def __init__(self, kitti: Path, seq: str, dump, n_frames: int, calib: bool = True):
        self.kitti, self.seq, self.dump, self.n = Path(kitti), seq, dump, n_frames
        self.dir = sequence_dir(self.kitti, seq)
        self.images = image_paths(self.kitti, seq)
        self.calib = read_calib(self.dir / "calib.txt") if calib else None
        self.P2 = self.calib.projection("P2") if self.calib else None
        self.Tr = self.calib.velo_to_cam0() if self.calib else None
        if not self.images:
            raise FileFormatError(where=self.dir / "image_2", expected="%06d.png images",
                                  found="none", fix="download the KITTI colour images")
        self.image_hw = None
        self.image_hw = image_hw(self.image(0 if 0 in self.images else min(self.images)))
        dump.check_counts()
        self.depth_hw = dump.depth_shape
        self.to_depth = dump.grid_map(self.image_hw)  # meta.json crop/resize, as every command
        self.poses = dump.poses
        self.K = dump.intrinsics

    def image(self, frame: int) -> Path:
        if frame not in self.images:
            raise FileFormatError(where=self.dir / "image_2", expected=f"{frame:06d}.png",
                                  found="no such file", fix="download the full sequence")
        path = self.images[frame]
        if self.image_hw is not None and image_hw(path) != self.image_hw:
            H, W = image_hw(path)
            raise FileFormatError(where=path, expected=f"the sequence's image size "
                                  f"{self.image_hw[1]}x{self.image_hw[0]}", found=f"{W}x{H}",
                                  fix="give every image_2 frame of a sequence one size")
        return path

    def entry(self, frame: int) -> int:
        return self.dump.index_of(frame)

    def view(self, frame: int, with_depth: bool) -> ViewGeometry:
        i = self.entry(frame)
        T = self.poses[i]
        defect = rotation_defect(T[:3, :3])
        if not defect <= ROTATION_TOL or not np.allclose(T[3], [0, 0, 0, 1]):
            raise ConventionError(where=self.dump.path, expected=f"a rigid camera-to-world pose "
                                  f"for frame {frame} (max |R^T R - I| <= {ROTATION_TOL:g}, "
                                  "det +1)", found="a non-rotation or a non-SE(3) matrix"
                                  + (f" (max |R^T R - I| = {defect:.2g})"
                                     if np.isfinite(defect) else ""),
                                  fix="write T_world_cam as [R t; 0 0 0 1]")
        depth = self.dump.checked_depth(i) if with_depth else None
        return ViewGeometry(T_world_cam=T, K=self.K[i], depth=depth, image_hw=self.image_hw,
                            to_depth=self.to_depth)


def _lidar_points(scan: np.ndarray, P2: np.ndarray, Tr: np.ndarray, hw: tuple[int, int],
                  point_labels: Callable[[np.ndarray, np.ndarray], np.ndarray]):
    """The one rule: project (z > 0, rounded pixel inside the image), label, drop 255.
    point_labels(uv (M, 2), index (M,)) -> (M,) labels of the projected points.
    Returns uv (K, 2) int64, labels (K,), z (K,) float64 metres, index (K,) int64 into scan."""
    uv, z, index = project_lidar(scan, P2, Tr, hw)
    lab = point_labels(uv, index)
    keep = lab != IGNORE
    return uv[keep], lab[keep], z[keep], index[keep]


def lidar_label_points(scan_path: Path, P2: np.ndarray, Tr: np.ndarray, hw: tuple[int, int],
                       read_labels: Callable[[], np.ndarray]):
    """The LiDAR points of one frame that carry a pseudo label.

    scan_path: the frame's ``velodyne/%06d.bin``; P2: (3, 4) camera-2 projection; Tr: (4, 4)
    velodyne -> camera 0; hw: (H, W) of image_2; read_labels: returns the frame's (H, W) uint8
    trainIds (called after the scan is read).
    Returns uv (M, 2) int64 image pixels (col, row), their labels (M,) uint8 (255 dropped),
    z (M,) camera depth in metres, in the scan's point order, and the (H, W) label image.
    """
    scan = read_velodyne(scan_path)
    held = {}

    def at_pixels(uv, index):
        held["labels"] = read_labels()
        return held["labels"][uv[:, 1], uv[:, 0]]

    uv, lab, z, _ = _lidar_points(scan, P2, Tr, hw, at_pixels)
    return uv, lab, z, held["labels"]


@dataclass(frozen=True)
class ScoredPoints:
    """A target frame's scored points, in row-major pixel order.

    uv: (M, 2) int64 image_2 pixels (u = column, v = row). labels: (M,) int64 trainIds 0..18.
    z: (M,) float64 metres, the LiDAR point's depth in camera 2.
    points_velo: (M, 3) float64 metres, Velodyne frame: the LiDAR points themselves (None
        from an evalset, which keeps pixels only).
    label_map: (H, W) uint8 pseudo labels of the frame, or None (evalset; LiDAR labels
        without ``with_label_map``).
    """

    uv: np.ndarray
    labels: np.ndarray
    z: np.ndarray
    points_velo: np.ndarray | None
    label_map: np.ndarray | None


def scored_points(seq: SequenceInputs, frame: int, labels_dir: Path | None, labeler,
                  evalset: Path | None = None, lidar_labels: Path | None = None,
                  with_label_map: bool = False) -> ScoredPoints:
    """The points of a target frame (docs/design.md section 5 step 2): the evalset's, else the
    LiDAR points with their pseudo label (the label at their pixel) or, with ``lidar_labels``
    (a SemanticKITTI root), each point's own label mapped to trainIds; 255 dropped."""
    label_map = None
    if evalset is not None:
        from .evalset import check_points, frame_path, read_frame

        pts = check_points(read_frame(evalset, seq.seq, frame), seq.image_hw,
                           frame_path(evalset, seq.seq, frame))
        uv, lab, z, velo = pts.uv, pts.labels.astype(np.int64), pts.z.astype(np.float64), None
    else:
        scan = read_velodyne(seq.dir / "velodyne" / f"{frame:06d}.bin")
        if lidar_labels is None or with_label_map:
            label_map = frame_labels(labeler, labels_dir, seq.seq, frame, seq.image(frame),
                                     seq.image_hw)
        if lidar_labels is None:
            def point_labels(uv, index):
                return label_map[uv[:, 1], uv[:, 0]].astype(np.int64)
        else:
            from .semantic_kitti import lidar_train_ids

            def point_labels(uv, index):
                return lidar_train_ids(lidar_labels, seq.seq, frame, len(scan))[index]
        uv, lab, z, index = _lidar_points(scan, seq.P2, seq.Tr, seq.image_hw, point_labels)
        velo = scan[index, :3].astype(np.float64)
    # row-major pixel order keeps the lifting's gathers in cache (the score does not depend
    # on the order of the points)
    order = np.argsort(uv[:, 1] * seq.image_hw[1] + uv[:, 0], kind="stable")
    return ScoredPoints(uv=uv[order], labels=lab[order], z=np.asarray(z, np.float64)[order],
                        points_velo=None if velo is None else velo[order], label_map=label_map)
