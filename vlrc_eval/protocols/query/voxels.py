"""One cloud from many frames' points: voxels (Open3D), per-voxel sums and majority labels.

Used by ``vlrc-eval query``; numpy and Open3D (imported lazily).
"""
from __future__ import annotations

import numpy as np

from ...cityscapes import IGNORE, NUM_CLASSES


def voxelize(points: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """Voxel-downsample with Open3D and trace each input point to its voxel.

    points: (N, 3) float, world frame, metres. voxel: edge length in metres.
    Returns centres (M, 3) float64 (mean of each voxel's points, Open3D's
    ``voxel_down_sample_and_trace``, in its order) and index (N,) int64 voxel of each point.

    The trace is not walked voxel by voxel in Python: each point's voxel cell is computed as
    Open3D computes it (``floor((p - min_bound) / voxel)``, the same float64 operations), one
    member of each voxel is read from Open3D's ``cubic_id`` to name the voxel's cell, and the
    points find their voxel by a sorted search over those cells.
    """
    from ..._lazy import open3d

    o3d = open3d()
    pts = np.ascontiguousarray(points, dtype=np.float64)
    n = pts.shape[0]
    if n == 0:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    lo = pts.min(axis=0) - voxel
    hi = pts.max(axis=0) + voxel
    down, cubic_id, _ = cloud.voxel_down_sample_and_trace(float(voxel), lo, hi, False)
    cells = np.floor((pts - lo) / float(voxel)).astype(np.int64)  # Open3D's voxel_index
    span = cells.max(axis=0) + 1
    key = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
    member = np.asarray(cubic_id).max(axis=1)  # an input point of each voxel (-1 = none)
    voxel_key = key[member]
    order = np.argsort(voxel_key, kind="stable")
    pos = np.searchsorted(voxel_key[order], key)
    index = order[np.minimum(pos, len(order) - 1)].astype(np.int64)
    if (member < 0).any() or not np.array_equal(voxel_key[index], key):
        raise RuntimeError("Open3D's voxels do not match floor((p - min_bound) / voxel)")
    return np.asarray(down.points, dtype=np.float64), index


def scatter_sum(index: np.ndarray, values: np.ndarray, m: int,
                out: np.ndarray | None = None) -> np.ndarray:
    """``out[j] = sum of values[i] over i with index[i] == j``.

    index: (N,) int in 0..m-1. values: (N, C) float. Returns (m, C) float64: a sparse
    (m, N) product through scipy. With ``out`` ((m, C) float64), the sums are added to it
    in place (only the rows of the voxels present are touched; the chunks of a frame then
    add up to its sum up to float64 rounding, ~1e-16 relative) and ``out`` is returned.
    """
    from scipy import sparse

    values = np.asarray(values)
    n = index.shape[0]
    if out is None:
        matrix = sparse.csr_matrix((np.ones(n), (index, np.arange(n))), shape=(m, n))
        return np.asarray(matrix @ values.astype(np.float64))
    rows, inverse = np.unique(index, return_inverse=True)
    matrix = sparse.csr_matrix((np.ones(n), (inverse.ravel(), np.arange(n))),
                               shape=(rows.size, n))
    out[rows] += np.asarray(matrix @ values.astype(np.float64))
    return out


def majority_labels(index: np.ndarray, labels: np.ndarray, m: int) -> np.ndarray:
    """(M,) uint8 most frequent label of each voxel's points (255 only when all are 255;
    ties go to the lower trainId). index: (N,) int voxel of each point; labels: (N,) int."""
    labels = np.asarray(labels).astype(np.int64)
    slot = np.where(labels == IGNORE, NUM_CLASSES, np.clip(labels, 0, NUM_CLASSES))
    counts = np.bincount(index * (NUM_CLASSES + 1) + slot,
                         minlength=m * (NUM_CLASSES + 1)).reshape(m, NUM_CLASSES + 1)
    best = np.argmax(counts[:, :NUM_CLASSES], axis=1)
    none = counts[:, :NUM_CLASSES].sum(axis=1) == 0
    return np.where(none, IGNORE, best).astype(np.uint8)
