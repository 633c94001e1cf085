"""Rigid transforms. Numpy only.

Convention: ``T_a_b`` (4, 4) maps points from frame b into frame a (``X_a = T_a_b @ X_b``);
``T_world_cam`` is camera-to-world.
"""
from __future__ import annotations

import numpy as np


def invert_se3(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms.

    T: (..., 4, 4) float64, SE(3). Returns (..., 4, 4) float64 with R^T and -R^T t (exact for
    rotations, unlike a general matrix inverse).
    """
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    out[..., 3, 3] = 1.0
    return out


def transform_points(T_a_b: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """Apply a rigid transform.

    T_a_b: (4, 4) float64. points_b: (N, 3) float in frame b. Returns (N, 3) float64 in frame a.
    """
    T_a_b = np.asarray(T_a_b, dtype=np.float64)
    return np.asarray(points_b, dtype=np.float64) @ T_a_b[:3, :3].T + T_a_b[:3, 3]


def rotation_defect(R: np.ndarray) -> np.ndarray:
    """How far matrices are from rotations: max |R^T R - I| (and +inf where det(R) <= 0).

    R: (..., 3, 3). Returns (...) float64; a rotation gives ~1e-15.
    """
    R = np.asarray(R, dtype=np.float64)
    gram = np.einsum("...ji,...jk->...ik", R, R) - np.eye(3)
    defect = np.abs(gram).max(axis=(-1, -2))
    return np.where(np.linalg.det(R) > 0, defect, np.inf)


def is_rotation(R: np.ndarray, tol: float = 1e-4) -> np.ndarray:
    """(...) bool: orthonormal with determinant +1 to within ``tol``."""
    return rotation_defect(R) <= tol
