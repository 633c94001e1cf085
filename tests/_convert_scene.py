"""A small seeded camera sequence for the converter tests: the truth a model's files encode.

T_world_cam: (N, 4, 4) float64 camera-to-world (random rotations and positions).
K: (N, 3, 3) float64 pixels of the grid. depth: (N, H, W) float32 z-depth on the grid.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def scene(n=4, width=64, height=48, seed=0):
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.from_rotvec(rng.normal(scale=0.4, size=(n, 3))).as_matrix()
    T[:, :3, 3] = rng.normal(scale=2.0, size=(n, 3))
    K = np.zeros((n, 3, 3))
    K[:, 0, 0] = rng.uniform(50, 70, n)
    K[:, 1, 1] = K[:, 0, 0] * 1.01
    K[:, 0, 2], K[:, 1, 2], K[:, 2, 2] = width / 2, height / 2, 1.0
    depth = rng.uniform(0.5, 20.0, (n, height, width)).astype(np.float32)
    return T, K, depth


def world_to_camera(T_world_cam):
    """Plain inverse of rigid transforms (the convention a world-to-camera file holds)."""
    out = np.linalg.inv(T_world_cam)
    out[:, 3] = [0, 0, 0, 1]
    return out


def tum_rows(T_world_cam, scalar_first=True):
    """``t x y z q..`` rows as MonST3R writes them (scalar first) or as TUM does (last)."""
    q_xyzw = Rotation.from_matrix(T_world_cam[:, :3, :3]).as_quat()
    q = q_xyzw[:, [3, 0, 1, 2]] if scalar_first else q_xyzw
    t = np.arange(len(T_world_cam), dtype=np.float64)[:, None]
    return np.hstack([t, T_world_cam[:, :3, 3], q])
