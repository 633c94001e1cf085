"""Rigid transforms. Numpy only.

Convention: ``T_a_b`` (4, 4) maps points from frame b into frame a (``X_a = T_a_b @ X_b``);
``T_world_cam`` is camera-to-world.
"""
from __future__ import annotations

import numpy as np

# The one tolerance every command applies to a pose's rotation block: max |R^T R - I|
# (KITTI files carry 6-7 digits, ~1e-7; float32 dumps ~1e-7). pose, kitti-seg, consistency,
# query, check and convert refuse (or flag) the same matrices.
ROTATION_TOL = 1e-4


def matmul_fixed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for a small inner dimension k, summed in one fixed order of IEEE float64
    operations (``((a0 b0 + a1 b1) + a2 b2) + ...``, no BLAS, no FMA): the same bits on every CPU.

    BLAS kernels are chosen by CPU (OpenBLAS's Haswell / SkylakeX / Zen / Sandybridge kernels
    use FMA or not, and sum in other orders), so ``@`` can differ in the last bit from one
    machine to another. Geometry whose *decisions* must not depend on the machine (the
    synthetic street's ground truth, docs/reproducibility.md) multiplies with this.

    a: (..., n, k) float. b: (..., k, m) float, broadcastable. Returns (..., n, m) float64.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    out = a[..., :, 0:1] * b[..., 0:1, :]
    for j in range(1, a.shape[-1]):
        out = out + a[..., :, j:j + 1] * b[..., j:j + 1, :]
    return out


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
    out[..., :3, 3] = -matmul_fixed(Rt, t[..., :, None])[..., 0]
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


def is_rotation(R: np.ndarray, tol: float = ROTATION_TOL) -> np.ndarray:
    """(...) bool: orthonormal with determinant +1 to within ``tol``."""
    return rotation_defect(R) <= tol


def quat_xyzw_to_matrix(q_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrices from unit quaternions in TUM order.

    q_xyzw: (..., 4) float, ``qx qy qz qw`` (scalar last, as TUM files write them); each is
    normalised first (like evo's ``quaternion_matrix``).
    Returns (..., 3, 3) float64 rotations.

    Convention: scalar LAST. A wxyz quaternion read as xyzw gives a wrong rotation silently.
    """
    q = np.asarray(q_xyzw, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - z * w)
    R[..., 0, 2] = 2 * (x * z + y * w)
    R[..., 1, 0] = 2 * (x * y + z * w)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - x * w)
    R[..., 2, 0] = 2 * (x * z - y * w)
    R[..., 2, 1] = 2 * (y * z + x * w)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_to_quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (scalar last, ``qw >= 0``) of rotation matrices.

    R: (..., 3, 3) float, rotations (assumed orthonormal; use :func:`nearest_rotation` first
    otherwise). Returns (..., 4) float64 ``qx qy qz qw``. Markley's method: the largest of
    the four diagonal-based candidates is used, so it is stable near 180 degrees.
    """
    R = np.asarray(R, dtype=np.float64)
    trace = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    decision = np.stack([R[..., 0, 0], R[..., 1, 1], R[..., 2, 2], trace], axis=-1)
    choice = np.argmax(decision, axis=-1)
    q = np.empty(R.shape[:-2] + (4,))
    cands = [
        (1 - trace + 2 * R[..., 0, 0], R[..., 1, 0] + R[..., 0, 1], R[..., 2, 0] + R[..., 0, 2],
         R[..., 2, 1] - R[..., 1, 2]),
        (R[..., 1, 0] + R[..., 0, 1], 1 - trace + 2 * R[..., 1, 1], R[..., 2, 1] + R[..., 1, 2],
         R[..., 0, 2] - R[..., 2, 0]),
        (R[..., 2, 0] + R[..., 0, 2], R[..., 2, 1] + R[..., 1, 2], 1 - trace + 2 * R[..., 2, 2],
         R[..., 1, 0] - R[..., 0, 1]),
        (R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1],
         1 + trace),
    ]
    for k, cand in enumerate(cands):
        sel = choice == k
        q[sel] = np.stack(cand, axis=-1)[sel]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0, -q, q)


def nearest_rotation(M: np.ndarray) -> np.ndarray:
    """The orthonormal matrix nearest to each of ``M`` (Frobenius; polar factor ``U V^T``).

    M: (..., 3, 3) float with det > 0. Returns (..., 3, 3) float64. Matrices already
    orthonormal to 1e-12 are returned unchanged (scipy's ``Rotation.from_matrix`` rule, which
    evo uses for rotation angles).
    """
    M = np.asarray(M, dtype=np.float64)
    gram = np.einsum("...ij,...kj->...ik", M, M)
    ok = np.all(np.isclose(gram, np.eye(3), atol=1e-12, rtol=1e-5), axis=(-1, -2))
    out = M.copy()
    if not np.all(ok):
        U, _, Vt = np.linalg.svd(M[~ok])
        out[~ok] = U @ Vt
    return out


def so3_angle(R: np.ndarray, degrees: bool = False) -> np.ndarray:
    """Rotation angle of the SO(3) logarithm, evo's ``so3_log_angle``.

    R: (..., 3, 3) float, rotations (a slightly non-orthonormal matrix is first projected to
    the nearest rotation, as scipy does for evo). Returns (...) float64 in [0, pi] radians
    (or degrees). Computed as ``2 atan2(|q_xyz|, q_w)``, accurate for small angles (unlike
    ``arccos((trace - 1) / 2)``).
    """
    q = matrix_to_quat_xyzw(nearest_rotation(R))
    angle = 2.0 * np.arctan2(np.linalg.norm(q[..., :3], axis=-1), q[..., 3])
    return np.rad2deg(angle) if degrees else angle


def so3_angle_trace(R: np.ndarray) -> np.ndarray:
    """Rotation angle from the trace, ``arccos(clip((trace - 1) / 2, -1, 1))`` in radians.

    R: (..., 3, 3) float. Returns (...) float64. The KITTI odometry devkit's (and
    kitti-odom-eval's) ``rotationError``; loses precision below ~1e-4 rad.
    """
    R = np.asarray(R, dtype=np.float64)
    d = 0.5 * (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1.0)
    return np.arccos(np.clip(d, -1.0, 1.0))


def poses_from_3x4(M: np.ndarray) -> np.ndarray:
    """(N, 3, 4) float ``[R | t]`` rows -> (N, 4, 4) float64 with the bottom row [0 0 0 1]
    (the frame convention of the input is kept)."""
    M = np.asarray(M)
    T = np.tile(np.eye(4), (M.shape[0], 1, 1))
    T[:, :3] = M
    return T


def poses_from_tum(xyz: np.ndarray, q_xyzw: np.ndarray) -> np.ndarray:
    """T_world_cam poses from TUM columns.

    xyz: (T, 3) float, metres, camera position in the world. q_xyzw: (T, 4) float, scalar
    last. Returns (T, 4, 4) float64 camera-to-world.
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    T = np.tile(np.eye(4), (xyz.shape[0], 1, 1))
    T[:, :3, :3] = quat_xyzw_to_matrix(q_xyzw)
    T[:, :3, 3] = xyz
    return T
