"""KITTI Odometry layout (docs/design.md section 3): the one module that knows its file names.

``ROOT/sequences/SS/{image_2/%06d.png, velodyne/%06d.bin, calib.txt, times.txt}`` and
``ROOT/poses/SS.txt`` (camera 0's ``T_world_cam0`` rows, published for 00-10). The file
formats are read in io/kitti.py (``read_calib``, ``read_times``, ``read_velodyne``,
``project_lidar``) and io/trajectories.py (``read_kitti_poses``); this module decides which
file is which.

``KittiDataset`` / ``KittiSequence`` give the interface of :mod:`.base` (docs/design.md
section 8 "Datasets"): frames, image_2 paths and size, ``gt_poses`` (poses/SS.txt moved to
camera 2 by P2's baseline), ``gt_intrinsics`` (P2's K), and ``frame_points``: a target
frame's scored points from the source chosen at construction (docs/design.md section 5
step 2) -- the LiDAR points with the pseudo label at their pixel (a label folder or a
labeler), with their SemanticKITTI label, or an eval set's points.
"""
from __future__ import annotations

from functools import cached_property
from pathlib import Path
from typing import Callable

import numpy as np

from ..cityscapes import IGNORE
from ..errors import ConfigError, FileFormatError
from ..io.kitti import KittiCalib, project_lidar, read_calib, read_times, read_velodyne
from .base import Dataset, FramePoints, Sequence
from .kitti_names import (CALIB_FILE, CALIB_HINT, IMAGE_DIR, IMAGES_HINT, LAYOUT,  # noqa: F401
                          POSES_DIR, POSES_HINT, SEQUENCES, TIMES_FILE, VELODYNE_DIR)


# --- where each file lies -----------------------------------------------------------------
def sequence_dir(root: str | Path, seq: str) -> Path:
    """``ROOT/sequences/SS``; FileFormatError when it is absent."""
    path = Path(root) / SEQUENCES / seq
    if not path.is_dir():
        raise FileFormatError(where=path, expected=f"a KITTI odometry sequence folder "
                              f"(ROOT/{SEQUENCES}/{seq})", found="no such folder",
                              fix="check --kitti ROOT and --sequences")
    return path


def list_kitti_sequences(root: str | Path) -> list[str]:
    """Names of the sequence folders under ``ROOT/sequences`` (sorted)."""
    folder = Path(root) / SEQUENCES
    if not folder.is_dir():
        raise FileFormatError(where=folder, expected=f"ROOT/{SEQUENCES}/SS folders",
                              found="no such folder", fix="pass the KITTI odometry root")
    return sorted(p.name for p in folder.iterdir() if p.is_dir())


def image_paths(root: str | Path, seq: str, camera: str = IMAGE_DIR) -> dict[int, Path]:
    """Frame index -> ``ROOT/sequences/SS/image_2/%06d.png``."""
    folder = sequence_dir(root, seq) / camera
    if not folder.is_dir():
        raise FileFormatError(where=folder, expected=f"a {camera} folder of %06d.png images",
                              found="no such folder", fix="download the KITTI colour images")
    return {int(p.stem): p for p in sorted(folder.iterdir())
            if p.suffix.lower() in (".png", ".jpg") and p.stem.isdigit()}


def sequence_length(root: str | Path, seq: str) -> int:
    """N frames of a sequence: the lines of ``times.txt``, else the number of image_2 files."""
    times = sequence_dir(root, seq) / TIMES_FILE
    if times.is_file():
        return int(read_times(times).shape[0])
    return len(image_paths(root, seq))


def image_file(root: str | Path, seq: str, frame: int) -> Path:
    """``ROOT/sequences/SS/image_2/%06d.png`` (not checked: writers use it)."""
    return Path(root) / SEQUENCES / seq / IMAGE_DIR / f"{frame:06d}.png"


def velodyne_file(root: str | Path, seq: str, frame: int) -> Path:
    """``ROOT/sequences/SS/velodyne/%06d.bin`` (not checked)."""
    return Path(root) / SEQUENCES / seq / VELODYNE_DIR / f"{frame:06d}.bin"


def calib_file(root: str | Path, seq: str) -> Path:
    """``ROOT/sequences/SS/calib.txt`` (not checked)."""
    return Path(root) / SEQUENCES / seq / CALIB_FILE


def times_file(root: str | Path, seq: str) -> Path:
    """``ROOT/sequences/SS/times.txt`` (not checked)."""
    return Path(root) / SEQUENCES / seq / TIMES_FILE


def poses_file(root: str | Path, seq: str) -> Path:
    """``ROOT/poses/SS.txt`` (not checked)."""
    return Path(root) / POSES_DIR / f"{seq}.txt"


def poses_folder_of_root(path: str | Path) -> Path:
    """A KITTI odometry ROOT (``poses/`` beside ``sequences/``) -> its poses folder; any other
    path as it is."""
    path = Path(path)
    if (path / POSES_DIR).is_dir() and (path / SEQUENCES).is_dir():
        return path / POSES_DIR
    return path


def poses_hint(seq: str) -> str:
    """``ROOT/poses/SS.txt`` in words, for messages."""
    return f"ROOT/{POSES_DIR}/{seq}.txt"


def read_sequence_calib(root: str | Path, seq: str) -> KittiCalib:
    """The sequence's ``calib.txt``; a missing file is an error naming the layout."""
    path = calib_file(root, seq)
    if not path.is_file():
        raise FileFormatError(where=path, expected=f"a KITTI {CALIB_FILE}", found="no such file",
                              fix="check --kitti ROOT and the sequence")
    return read_calib(path)


def calib_for_poses(poses_path: str | Path, name: str) -> Path | None:
    """The ``calib.txt`` of a KITTI odometry ROOT layout next to ``ROOT/poses/<name>.txt``
    (``ROOT/sequences/<name>/calib.txt``), or one beside the poses file; None if absent."""
    p = Path(poses_path)
    for cand in (calib_file(p.parent.parent, name), p.parent / CALIB_FILE,
                 p.parent / f"{name}_{CALIB_FILE}"):
        if cand.is_file():
            return cand
    return None


def calib_of_root(path: str | Path, name: str) -> Path:
    """``pose --calib``: a calib file as given, or a KITTI ROOT's ``sequences/<name>/calib.txt``."""
    path = Path(path)
    return calib_file(path, name) if path.is_dir() else path


def calib_in_folder(folder: str | Path) -> Path:
    """A KITTI sequence folder's ``calib.txt`` (not checked)."""
    return Path(folder) / CALIB_FILE


def is_calib_file(path: str | Path) -> bool:
    """Whether ``path`` is named like a sequence's calibration (``calib.txt``)."""
    return Path(path).name == CALIB_FILE


def sequences_dir_of(root: str | Path) -> Path:
    """``ROOT/sequences`` (not checked)."""
    return Path(root) / SEQUENCES


def sequences_folder(root: str | Path) -> Path | None:
    """``ROOT/sequences`` when ``root`` is a KITTI odometry root, else None."""
    path = Path(root) / SEQUENCES
    return path if path.is_dir() else None


def calib_image_size(calib_path: str | Path) -> tuple[int, int] | None:
    """(W, H) of the first image_2 PNG beside a sequence's ``calib.txt``, or None."""
    from ..io.images import png_size

    folder = Path(calib_path).parent / IMAGE_DIR
    if folder.is_dir():
        for f in sorted(folder.iterdir()):
            if f.suffix.lower() == ".png":
                return png_size(f)
    return None


def dataset_fingerprint(root: str | Path, sequences, evalset: str | Path | None = None) -> str:
    """Fingerprint (io/fingerprints.py) of the KITTI sequences an evaluation reads: per
    sequence its calib.txt and times.txt, the first and last image_2 frames and Velodyne
    scans, and the evalset's manifest when one is given. Every shard computes the same."""
    from ..io.fingerprints import files_fingerprint
    from .evalset import manifest_path

    paths: list = []
    for seq in sequences:
        folder = Path(root) / SEQUENCES / seq
        paths += [folder / CALIB_FILE, folder / TIMES_FILE]
        for sub, suffix in ((IMAGE_DIR, ".png"), (VELODYNE_DIR, ".bin")):
            files = sorted((folder / sub).glob(f"*{suffix}")) if (folder / sub).is_dir() else []
            paths += [files[0], files[-1]] if files else [None]
    if evalset is not None:
        paths.append(manifest_path(evalset))
    return files_fingerprint(paths)


# --- the interface ------------------------------------------------------------------------
def lidar_points(scan: np.ndarray, P2: np.ndarray, Tr: np.ndarray, hw: tuple[int, int],
                 point_labels: Callable[[np.ndarray, np.ndarray], np.ndarray]):
    """The one rule (docs/design.md section 3): project (z > 0, rounded pixel inside the
    image), label, drop 255. point_labels(uv (M, 2), index (M,)) -> (M,) labels of the
    projected points. Returns uv (K, 2) int64, labels (K,), z (K,) float64 metres (camera 2),
    index (K,) int64 into scan, in scan order."""
    uv, z, index = project_lidar(scan, P2, Tr, hw)
    lab = point_labels(uv, index)
    keep = lab != IGNORE
    return uv[keep], lab[keep], z[keep], index[keep]


class KittiSequence(Sequence):
    """One KITTI odometry sequence. Everything is read on first use and kept.

    points: the dataset's source of scored points (``KittiDataset``), or None (frame_points
    then raises ConfigError).
    """

    dataset = "kitti"

    def __init__(self, root: str | Path, name: str, points: "KittiDataset | None" = None):
        self.root, self.name = Path(root), name
        self.folder = sequence_dir(self.root, name)
        self._source = points

    @cached_property
    def images(self) -> dict[int, Path]:
        """Frame -> its image_2 file, for the files that exist."""
        return image_paths(self.root, self.name)

    @cached_property
    def n_frames(self) -> int:
        """The sequence's length: the lines of times.txt, else its image_2 files."""
        return sequence_length(self.root, self.name)

    @cached_property
    def image_hw(self) -> tuple[int, int]:
        from ..io.images import image_hw

        if not self.images:
            raise FileFormatError(where=self.folder / IMAGE_DIR, expected="%06d.png images",
                                  found="none", fix="download the KITTI colour images")
        return image_hw(self.images[0 if 0 in self.images else min(self.images)])

    @cached_property
    def calib(self) -> KittiCalib:
        """The sequence's calibration (P0..P3, Tr)."""
        return read_sequence_calib(self.root, self.name)

    def frames(self) -> np.ndarray:
        return np.arange(self.n_frames, dtype=np.int64)

    def image_path(self, frame: int) -> Path:
        from ..io.images import image_hw

        if frame not in self.images:
            raise FileFormatError(where=self.folder / IMAGE_DIR, expected=f"{frame:06d}.png",
                                  found="no such file", fix="download the full sequence")
        path = self.images[frame]
        hw = image_hw(path)
        if hw != self.image_hw:
            raise FileFormatError(where=path, expected=f"the sequence's image size "
                                  f"{self.image_hw[1]}x{self.image_hw[0]}",
                                  found=f"{hw[1]}x{hw[0]}",
                                  fix=f"give every {IMAGE_DIR} frame of a sequence one size")
        return path

    def gt_poses(self) -> np.ndarray | None:
        """(N, 4, 4) float64 T_world_cam2 from ``ROOT/poses/SS.txt`` (T_world_cam0 rows,
        moved to camera 2 by P2's baseline), or None when the sequence has none."""
        from ..geometry.transforms import invert_se3
        from ..io.trajectories import read_kitti_poses

        path = poses_file(self.root, self.name)
        if not path.is_file():
            return None
        n = self.n_frames
        T_world_cam0 = read_kitti_poses(path)
        if len(T_world_cam0) != n:
            raise FileFormatError(where=path, expected=f"{n} poses (sequence {self.name} has "
                                  f"{n} frames)", found=f"{len(T_world_cam0)}",
                                  fix="use the KITTI odometry ground-truth poses of this "
                                  "sequence")
        return T_world_cam0 @ invert_se3(self.calib.T_cam_cam0("P2"))

    def gt_intrinsics(self, frame: int) -> np.ndarray:  # noqa: ARG002 - one camera
        """(3, 3) float64 pixels: P2's K (the image_2 camera)."""
        return self.calib.K("P2")

    def scan(self, frame: int) -> np.ndarray:
        """(N, 4) float32 the frame's Velodyne points (x, y, z metres, reflectance)."""
        return read_velodyne(velodyne_file(self.root, self.name, frame))

    def project(self, scan: np.ndarray):
        """``project_lidar`` of ``scan`` into image_2: uv (M, 2) int64, z (M,) float64 metres,
        index (M,) int64 of the kept points, in scan order."""
        return project_lidar(scan, self.calib.projection("P2"), self.calib.velo_to_cam0(),
                             self.image_hw)

    def labelled_scan(self, frame: int, point_labels, image_hw: tuple[int, int] | None = None):
        """The frame's LiDAR points in image_2 with a label, 255 dropped, in scan order:
        uv (K, 2) int64, labels (K,), z (K,) float64 metres, index (K,) int64 into the scan,
        and the scan itself. point_labels(uv, index) -> labels of the projected points;
        image_hw: the (H, W) to project into (None: the sequence's)."""
        scan = self.scan(frame)
        P2, Tr = self.calib.projection("P2"), self.calib.velo_to_cam0()
        hw = self.image_hw if image_hw is None else tuple(image_hw)
        return (*lidar_points(scan, P2, Tr, hw, point_labels), scan)

    def frame_points(self, frame: int, *, with_label_map: bool = False) -> FramePoints:
        """The scored points of a target frame (docs/design.md section 5 step 2): the eval
        set's, else the LiDAR points with their pseudo label (the label at their pixel) or,
        with SemanticKITTI labels, each point's own label mapped to trainIds; 255 dropped.
        ``with_label_map``: also read the frame's pseudo labels when scoring on LiDAR labels.
        Points in row-major pixel order."""
        src = self._source
        if src is None:
            raise ConfigError(where=self.folder, expected="a source of scored points (pseudo "
                              "labels, SemanticKITTI labels or an eval set)", found="none",
                              fix="open the dataset with one")
        label_map = None
        if src.evalset is not None:
            pts = src.evalset.points(self.name, frame, self.image_hw)
            uv, lab, z, velo = pts.uv, pts.labels.astype(np.int64), pts.z.astype(np.float64), None
        else:
            scan = self.scan(frame)
            if src.lidar_labels is None or with_label_map:
                if src.pseudo is None:
                    raise ConfigError(where=self.folder, expected="pseudo labels (--labels or "
                                      "--labeler)", found="none", fix="pass the pseudo labels")
                label_map = src.pseudo.labels(self.name, frame, self.image_path(frame),
                                              self.image_hw)
            if src.lidar_labels is None:
                def point_labels(uv, index):
                    return label_map[uv[:, 1], uv[:, 0]].astype(np.int64)
            else:
                from .semantic_kitti import lidar_train_ids

                def point_labels(uv, index):
                    return lidar_train_ids(src.lidar_labels, self.name, frame, len(scan))[index]
            P2, Tr = self.calib.projection("P2"), self.calib.velo_to_cam0()
            uv, lab, z, index = lidar_points(scan, P2, Tr, self.image_hw, point_labels)
            velo = scan[index, :3].astype(np.float64)
        # row-major pixel order keeps the lifting's gathers in cache (the score does not depend
        # on the order of the points)
        order = np.argsort(uv[:, 1] * self.image_hw[1] + uv[:, 0], kind="stable")
        return FramePoints(uv=uv[order], labels=lab[order], z=np.asarray(z, np.float64)[order],
                           xyz=None if velo is None else velo[order], label_map=label_map)


class KittiDataset(Dataset):
    """A KITTI odometry root and the source of its scored points, chosen here once.

    pseudo: the pseudo labels (datasets/pseudo_labels.py PseudoLabels: a folder or a labeler),
    or None. lidar_labels: a SemanticKITTI root (``sequences/SS/labels``): score each LiDAR
    point's own label. evalset: an eval set folder (``make-evalset``): score its points.
    """

    name = "kitti"

    def __init__(self, root: str | Path, *, pseudo=None, lidar_labels: str | Path | None = None,
                 evalset: str | Path | None = None):
        from .evalset import EvalSet

        self.root = Path(root)
        self.pseudo = pseudo
        self.lidar_labels = None if lidar_labels is None else Path(lidar_labels)
        self.evalset = None if evalset is None else EvalSet(evalset)

    def sequences(self) -> list[str]:
        return list_kitti_sequences(self.root)

    def sequence(self, name: str) -> KittiSequence:
        return KittiSequence(self.root, name, self)

    def fingerprint(self, sequences: list[str]) -> str:
        return dataset_fingerprint(self.root, sequences,
                                   None if self.evalset is None else self.evalset.root)
