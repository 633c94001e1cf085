"""The street's centre line and the camera path along it.

Map frame of the generator: metres, z up, the street starts at the origin heading +x. The
centre line turns smoothly by ``turn_rad`` between arc lengths ``turn_start`` and
``turn_end`` and is straight elsewhere. The car drives in the right-hand lane
(``lane_offset`` metres to the right of the centre line) with camera 0 ``camera_height``
metres above the road, looking along the lane with a small steering lead and bumps.

Camera axes are OpenCV (+x right, +y down, +z forward). Poses returned here are
``T_map_cam0``; the writer expresses them in KITTI's world (camera 0 of the first frame).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..geometry.transforms import matmul_fixed

CAMERA_HEIGHT = 1.65  # metres above the road, KITTI's camera 0
LANE_OFFSET = -1.75  # metres, right-hand lane (negative = right of the centre line)


@dataclass(frozen=True)
class Centreline:
    """A planar curve by arc length s (metres), heading 0 (along +x) at s <= turn_start.

    turn_rad: total heading change (positive = left turn). turn_start, turn_end: metres.
    s_min, s_max: the extent of the street that is built (metres, s_min <= 0).
    """

    turn_rad: float
    turn_start: float
    turn_end: float
    s_min: float
    s_max: float
    step: float = 0.25

    def heading(self, s: np.ndarray) -> np.ndarray:
        """(...) float64 heading in radians at arc lengths ``s`` (...) metres."""
        s = np.asarray(s, dtype=np.float64)
        x = np.clip((s - self.turn_start) / (self.turn_end - self.turn_start), 0.0, 1.0)
        return self.turn_rad * x * x * (3.0 - 2.0 * x)  # smoothstep

    @cached_property
    def _table(self) -> tuple[np.ndarray, np.ndarray]:
        s = np.arange(self.s_min, self.s_max + self.step, self.step, dtype=np.float64)
        th = self.heading(s)
        d = np.stack([np.cos(th), np.sin(th)], axis=1)
        mid = 0.5 * (d[1:] + d[:-1]) * self.step
        xy = np.concatenate([[[0.0, 0.0]], np.cumsum(mid, axis=0)])
        i0 = int(np.argmin(np.abs(s)))
        return s, xy - xy[i0]

    def position(self, s: np.ndarray) -> np.ndarray:
        """(..., 3) float64 map points of the centre line at arc lengths ``s`` (z = 0)."""
        s = np.asarray(s, dtype=np.float64)
        ts, xy = self._table
        x = np.interp(s, ts, xy[:, 0])
        y = np.interp(s, ts, xy[:, 1])
        return np.stack([x, y, np.zeros_like(x)], axis=-1)

    def frame(self, s: np.ndarray, offset: np.ndarray, z: np.ndarray = 0.0) -> np.ndarray:
        """Map points at arc length s, ``offset`` metres left of the centre line, height z.

        s, offset, z: broadcastable float arrays (metres). Returns (..., 3) float64.
        """
        s, offset, z = np.broadcast_arrays(np.asarray(s, np.float64),
                                           np.asarray(offset, np.float64),
                                           np.asarray(z, np.float64))
        p = self.position(s)
        th = self.heading(s)
        left = np.stack([-np.sin(th), np.cos(th), np.zeros_like(th)], axis=-1)
        return p + offset[..., None] * left + np.stack(
            [np.zeros_like(z), np.zeros_like(z), z], axis=-1)


def make_centreline(n_frames: int, step: float, rng: np.random.Generator,
                    behind: float = 25.0, ahead: float = 110.0) -> Centreline:
    """A street for ``n_frames`` camera positions ``step`` metres apart with one smooth turn
    of 20..35 degrees, left or right (drawn from ``rng``)."""
    length = max(n_frames - 1, 1) * step
    turn = np.deg2rad(rng.uniform(20.0, 35.0)) * (1.0 if rng.random() < 0.5 else -1.0)
    start = 0.2 * length + 3.0
    end = start + max(0.6 * length, 12.0)
    return Centreline(turn_rad=float(turn), turn_start=float(start), turn_end=float(end),
                      s_min=-behind, s_max=length + ahead)


def look_rotation(forward: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """R_map_cam (3, 3) float64 of an OpenCV camera looking along ``forward`` (3,) with the
    image's up direction as close to ``up`` (3,) as possible (columns: x right, y down, z fwd)."""
    z = np.asarray(forward, dtype=np.float64)
    z = z / _length(z)
    up = np.asarray(up, dtype=np.float64)
    x = _cross(z, up)  # right = forward x up (z-up map)
    x = x / _length(x)
    y = _cross(z, x)
    return np.stack([x, y, z], axis=1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3,) float64 cross product, elementwise operations (the same bits on every CPU)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _length(a: np.ndarray) -> float:
    """Euclidean length of a (3,) float64 vector, summed left to right (no BLAS dot)."""
    return float(np.sqrt((a[0] * a[0] + a[1] * a[1]) + a[2] * a[2]))


def camera_path(line: Centreline, n_frames: int, step: float, rng: np.random.Generator,
                lane_offset: float = LANE_OFFSET,
                height: float = CAMERA_HEIGHT) -> np.ndarray:
    """Camera-0 poses along the right-hand lane.

    Returns T_map_cam0: (n_frames, 4, 4) float64, SE(3), OpenCV camera axes, map frame (z up).
    The camera looks 6 m ahead along the lane (so it steers into the turn) and rides small
    bumps (pitch and roll of a few tenths of a degree, height +-2 cm) drawn from ``rng``.
    """
    s = np.arange(n_frames, dtype=np.float64) * step
    pitch_phase, roll_phase = rng.uniform(0, 2 * np.pi, size=2)
    poses = np.tile(np.eye(4), (n_frames, 1, 1))
    for i, si in enumerate(s):
        bump = 0.02 * np.sin(0.9 * si + pitch_phase)
        eye = line.frame(si, lane_offset, height + bump)
        target = line.frame(si + 6.0, lane_offset, height)
        R = look_rotation(target - eye)
        pitch = np.deg2rad(0.3) * np.sin(0.7 * si + pitch_phase)
        roll = np.deg2rad(0.3) * np.sin(0.5 * si + roll_phase)
        cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
        R_pitch = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])  # about camera x
        R_roll = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])  # about camera z
        poses[i, :3, :3] = matmul_fixed(matmul_fixed(R, R_pitch), R_roll)
        poses[i, :3, 3] = eye
    return poses
