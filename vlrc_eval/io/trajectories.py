"""Trajectory text files. KITTI: 12 values a row, the 3x4 row-major top of T_world_cam."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .._checks import check_finite
from ..errors import ConfigError, ConventionError, FileFormatError, ShapeError
from ..geometry.transforms import poses_from_3x4, poses_from_tum
from .dumps import PredictionDump, is_sequence_folder
from .npz_members import load_npy
from .numeric_rows import (check_rigid_poses, read_kitti_poses,  # noqa: F401 (re-exported)
                           read_numeric_rows, read_rows_with_lines, rows_to_poses,
                           write_kitti_poses)


# --- trajectories for `vlrc-eval pose` ------------------------------------------------------
# Formats (recognised from the content; docs/design.md section 3):
#   tum            t tx ty tz qx qy qz qw        (8 values a row; timestamps in seconds)
#   kitti          12 values a row               (3x4 row-major top of T_world_cam, frame = row)
#   kitti-indexed  frame_idx + 12 values a row   (kitti-odom-eval's form; may skip frames)
#   npy            (T, 4, 4) or (T, 3, 4) array  (T_world_cam, frame = entry)
#   dump           a prediction dump (docs/design.md section 2): poses + frames, camera of image_2
#   co3d           CO3D-style R / T per frame (PyTorch3D convention; io/co3d.py), .npz or .json

TRAJECTORY_FORMATS = ("tum", "kitti", "kitti-indexed", "npy", "dump", "co3d")
# quaternion order of 8-value rows: TUM's qx qy qz qw (xyzw), or MonST3R / CUT3R's
# pred_traj.txt, t x y z qw qx qy qz (wxyz: c2w_to_tumpose puts the scalar first)
QUAT_ORDERS = ("xyzw", "wxyz")
MONST3R_TRAJ = "pred_traj.txt"


class Trajectory:
    """One trajectory read from a file.

    poses: (T, 4, 4) float64 T_world_cam (camera-to-world), metres for ground truth.
    stamps: (T,) float64 seconds (TUM), else None.
    frames: (T,) int64 dataset frame index of each row (KITTI rows, kitti-indexed first
    column, dump ``frames``), else None.
    fmt: one of TRAJECTORY_FORMATS. path: where it came from. lines: (T,) int, the text line
    of each row (for error messages), else None.
    """

    def __init__(self, poses, stamps, frames, fmt, path, lines=None):
        self.poses = poses
        self.stamps = stamps
        self.frames = frames
        self.fmt = fmt
        self.path = Path(path)
        self.lines = lines

    def __len__(self) -> int:
        return len(self.poses)

    def subset(self, index: np.ndarray) -> "Trajectory":
        index = np.asarray(index, dtype=np.int64)
        pick = (lambda a: None if a is None else a[index])
        return Trajectory(self.poses[index], pick(self.stamps), pick(self.frames), self.fmt,
                          self.path, pick(self.lines))


def detect_trajectory_format(path: str | Path) -> str:
    """The format of ``path`` from its content (suffix for binary files, width of the first
    data row for text): tum (8), kitti (12), kitti-indexed (13), npy, dump."""
    from .co3d import is_co3d_npz

    path = Path(path)
    if path.suffix == ".json" or is_co3d_npz(path):
        return "co3d"
    if path.is_dir() or path.suffix == ".npz":
        return "dump"
    if path.suffix == ".npy":
        return "npy"
    if not path.is_file():
        raise FileFormatError(where=path, expected="a trajectory file", found="no such file",
                              fix="check the path")
    with open(path, "rb") as handle:
        head = handle.read(1 << 16)
    try:
        text = head.decode("utf-8", errors="strict" if len(head) < (1 << 16) else "ignore")
    except UnicodeDecodeError:
        raise FileFormatError(where=path, expected="a trajectory text file (TUM or KITTI)",
                              found="binary data",
                              fix="pass a text file, an .npy (N, 4, 4) or a dump") from None
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip().replace(",", " ")
        if not line:
            continue
        width = len(line.split())
        kinds = {8: "tum", 12: "kitti", 13: "kitti-indexed"}
        if width not in kinds:
            raise FileFormatError(where=path, line=lineno, expected="8 values a row (TUM: t tx "
                                  "ty tz qx qy qz qw), 12 (KITTI 3x4) or 13 (frame index + "
                                  "KITTI 3x4)", found=f"{width} values",
                                  fix="write TUM or KITTI rows, or pass --gt-format/"
                                  "--pred-format")
        return kinds[width]
    raise FileFormatError(where=path, expected="trajectory rows", found="an empty file",
                          fix="write one row per pose")


def _check_stamps(stamps: np.ndarray, path: Path, lines: np.ndarray,
                  allow_duplicates: bool) -> None:
    step = np.diff(stamps)
    bad_steps = step < 0 if allow_duplicates else step <= 0
    if np.any(bad_steps):
        k = int(np.argmax(bad_steps)) + 1
        what = "a duplicated" if step[k - 1] == 0 else "a decreasing"
        raise FileFormatError(where=path, line=int(lines[k]), expected="strictly increasing "
                              "timestamps", found=f"{what} timestamp {float(stamps[k])!r} after "
                              f"{float(stamps[k - 1])!r}", fix="sort the rows by time and drop "
                              "repeated stamps")


def read_trajectory(path: str | Path, fmt: str | None = None,
                    allow_duplicate_stamps: bool = False, quat_order: str = "xyzw"
                    ) -> Trajectory:
    """Read a trajectory in any TRAJECTORY_FORMATS (``fmt`` None: detected from the content).

    quat_order: of 8-value rows, ``xyzw`` (TUM: t tx ty tz qx qy qz qw) or ``wxyz``
    (MonST3R / CUT3R ``pred_traj.txt``: t x y z qw qx qy qz).

    Checks every pose: finite, rotation orthonormal with det +1 (ConventionError otherwise),
    TUM timestamps strictly increasing (non-decreasing with ``allow_duplicate_stamps``: the
    TUM benchmark's own ground truth repeats a stamp now and then, and evo accepts it),
    kitti-indexed frame indices integer and increasing.
    """
    path = Path(path)
    fmt = fmt or detect_trajectory_format(path)
    if fmt not in TRAJECTORY_FORMATS:
        raise ConfigError(where="--gt-format/--pred-format", expected=f"one of "
                          f"{', '.join(TRAJECTORY_FORMATS)}", found=repr(fmt),
                          fix="pick a listed format")
    stamps = frames = lines = None
    if fmt == "dump":
        dump = PredictionDump.open(path)
        poses = np.asarray(dump.poses, dtype=np.float64)
        frames = np.asarray(dump.frames, dtype=np.int64)
        if len(frames) != len(poses):
            raise FileFormatError(where=path, expected=f"as many frames as poses "
                                  f"({len(poses)})", found=f"{len(frames)} frames",
                                  fix="write one frame index per pose")
    elif fmt == "co3d":
        from .co3d import read_co3d_extrinsics

        poses, frames = read_co3d_extrinsics(path)
    elif fmt == "npy":
        raw = load_npy(path, "an .npy of (N, 4, 4) poses")
        arr = poses_from_3x4(raw) if raw.ndim == 3 and raw.shape[1:] == (3, 4) else raw
        if arr.ndim != 3 or arr.shape[1:] != (4, 4) or raw.dtype.kind not in "iuf":
            raise ShapeError(where=path, expected="poses of shape (N, 4, 4) (or (N, 3, 4))",
                             found=f"shape {tuple(raw.shape)}, dtype {raw.dtype}",
                             fix="save T_world_cam as an (N, 4, 4) float array")
        poses = arr.astype(np.float64)
        frames = np.arange(len(poses), dtype=np.int64)
    else:
        widths = {"tum": 8, "kitti": 12, "kitti-indexed": 13}
        rows, lines = read_rows_with_lines(path, f"{fmt} trajectory")
        if rows.shape[1] != widths[fmt]:
            raise FileFormatError(where=path, line=int(lines[0]), expected=f"{widths[fmt]} "
                                  f"values a row ({fmt})", found=f"{rows.shape[1]} values",
                                  fix="check the file, or the --gt-format/--pred-format given")
        if fmt == "tum":
            if not np.isfinite(rows).all():
                bad = int(np.argmax(~np.isfinite(rows).all(axis=1)))
                check_finite(rows, "TUM values", where=f"{path}:{lines[bad]}",
                             fix="remove or repair the NaN/inf row")
            if quat_order not in QUAT_ORDERS:
                raise ConfigError(where="--quat-order", expected="xyzw (TUM) or wxyz "
                                  "(MonST3R / CUT3R pred_traj.txt)", found=repr(quat_order),
                                  fix="pick one")
            if quat_order == "wxyz":
                rows = np.concatenate([rows[:, :4], rows[:, 5:8], rows[:, 4:5]], axis=1)
            norms = np.linalg.norm(rows[:, 4:8], axis=1)
            if np.any(np.abs(norms - 1.0) > 1e-2):
                bad = int(np.argmax(np.abs(norms - 1.0) > 1e-2))
                order = "qx qy qz qw" if quat_order == "xyzw" else "qw qx qy qz"
                raise ConventionError(where=path, line=int(lines[bad]), expected="a unit "
                                      f"quaternion {order} (|q| = 1)",
                                      found=f"|q| = {norms[bad]:.4g}",
                                      fix="write normalised quaternions (--quat-order says "
                                      "where the scalar is)")
            stamps = rows[:, 0].copy()
            _check_stamps(stamps, path, lines, allow_duplicate_stamps)
            poses = poses_from_tum(rows[:, 1:4], rows[:, 4:8])
        else:
            if fmt == "kitti-indexed":
                idx = rows[:, 0]
                if not np.all(np.isfinite(idx) & (idx == np.round(idx)) & (idx >= 0)):
                    bad = int(np.argmax(~(np.isfinite(idx) & (idx == np.round(idx)) & (idx >= 0))))
                    raise FileFormatError(where=path, line=int(lines[bad]), expected="a "
                                          "non-negative integer frame index in the first column"
                                          " of a 13-value row", found=repr(float(idx[bad])),
                                          fix="write 'frame r11 r12 ... t3' rows, or 12 values")
                frames = idx.astype(np.int64)
                if np.any(np.diff(frames) <= 0):
                    k = int(np.argmax(np.diff(frames) <= 0)) + 1
                    raise FileFormatError(where=path, line=int(lines[k]), expected="strictly "
                                          "increasing frame indices", found=f"frame {frames[k]}"
                                          f" after {frames[k - 1]}",
                                          fix="sort the rows and write each frame once")
                rows = rows[:, 1:]
            else:
                frames = np.arange(len(rows), dtype=np.int64)
            poses = rows_to_poses(rows)
    check_rigid_poses(poses, path, lines)
    return Trajectory(poses, stamps, frames, fmt, path, lines)


TRAJECTORY_SUFFIXES = (".txt", ".npy", ".npz", ".csv", ".tum", ".json")


def list_trajectories(root: str | Path) -> tuple[dict[str, Path], bool]:
    """Sequence name -> trajectory path under ``root``; and whether ``root`` is one sequence.

    ``root`` may be one file (name = its stem), one dump folder, or a folder of trajectory
    files / dumps named by sequence (a KITTI odometry ROOT's poses folder: datasets/kitti.py
    ``poses_folder_of_root`` finds it).
    """
    from .dumps import resolve_dump_path

    root = resolve_dump_path(Path(root))
    if not root.exists():
        raise FileFormatError(where=root, expected="a trajectory file or folder",
                              found="no such path", fix="check the path")
    if root.is_file():
        return {root.stem: root}, True
    if is_sequence_folder(root):
        return {root.name: root}, True
    out: dict[str, Path] = {}
    for child in sorted(root.iterdir()):
        if child.name.startswith("."):
            continue
        if child.is_file() and child.suffix in TRAJECTORY_SUFFIXES:
            if child.stem in out:
                raise FileFormatError(where=child, expected="one trajectory per sequence name",
                                      found=f"{out[child.stem].name} and {child.name}",
                                      fix="keep one file per sequence")
            out[child.stem] = child
        elif child.is_dir() and is_sequence_folder(child):
            out[child.name] = child
    if not out:
        raise FileFormatError(where=root, expected="trajectory files (<seq>.txt, .npy, .npz) "
                              "or dump folders", found="none",
                              fix="pass a trajectory file or a folder of them")
    return out, False


def associate_stamps(stamps_gt: np.ndarray, stamps_pred: np.ndarray,
                     max_diff: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """evo's ``associate_trajectories`` (nearest stamp within ``max_diff`` seconds).

    stamps_gt: (A,) float64 seconds, strictly increasing. stamps_pred: (B,) float64 seconds,
    strictly increasing. evo starts from the trajectory with fewer poses (the prediction on a
    tie), finds for each of its stamps the nearest stamp of the other (the earlier one on an
    exact tie, evo's ``diff_lb <= diff_ub`` rule), and drops stamps without a match.
    Returns index arrays (M,) int64 into gt and pred, in time order.
    """
    second_longer = len(stamps_pred) > len(stamps_gt)
    short, long_ = (stamps_gt, stamps_pred) if second_longer else (stamps_pred, stamps_gt)
    inside = (short >= long_[0] - max_diff) & (short <= long_[-1] + max_diff)
    k = np.searchsorted(long_, short, side="right")
    k = np.minimum(k, len(long_) - 1)
    diff_ub = long_[k] - short
    diff_lb = np.where(k > 0, short - long_[np.maximum(k - 1, 0)], np.inf)
    take_ub = (diff_ub <= max_diff) & (diff_ub < diff_lb)
    take_lb = ~take_ub & (diff_lb <= max_diff) & (diff_lb <= diff_ub)
    ok = inside & (take_ub | take_lb)
    idx_short = np.nonzero(ok)[0].astype(np.int64)
    idx_long = np.where(take_ub, k, k - 1)[ok].astype(np.int64)
    return (idx_short, idx_long) if second_longer else (idx_long, idx_short)
