"""A 64-beam spinning LiDAR (Velodyne HDL-64E, as on the KITTI car) by ray casting.

Beam elevations follow the HDL-64E's nominal layout: an upper block of 32 beams from +2.0 deg
down in steps of 1/3 deg, a lower block of 32 from -8.83 deg down in steps of 1/2 deg (to
-24.33 deg); ``n_azimuth`` columns over 360 deg (2048 by default; the real sensor gives about
4000 at 10 Hz, KITTI scans hold about 120,000 points). Ranges are exact (no noise, no motion
distortion: the scene is static and the scan instantaneous), capped at ``max_range``.

Velodyne frame: x forward, y left, z up (metres), as KITTI's ``velodyne/*.bin``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.transforms import matmul_fixed
from .palette import surface_colours
from .raycast import Renderer

MAX_RANGE = 120.0


def hdl64_elevations_deg() -> np.ndarray:
    """(64,) float64 beam elevations in degrees, top beam first."""
    upper = 2.0 - np.arange(32) / 3.0
    lower = -8.83 - 0.5 * np.arange(32)
    return np.concatenate([upper, lower])


def beam_directions(n_azimuth: int = 2048) -> np.ndarray:
    """(64 * n_azimuth, 3) float64 unit ray directions in the Velodyne frame, beam-major,
    azimuth from +180 deg (behind, turning left) clockwise like the sensor's spin."""
    elev = np.deg2rad(hdl64_elevations_deg())[:, None]
    azim = np.deg2rad(180.0 - 360.0 * (np.arange(n_azimuth) + 0.5) / n_azimuth)[None, :]
    d = np.stack(np.broadcast_arrays(np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim),
                                     np.sin(elev)), axis=-1)
    return d.reshape(-1, 3)


@dataclass(frozen=True)
class LidarScan:
    """One scan.

    points: (N, 3) float32, metres, Velodyne frame (x forward, y left, z up).
    intensity: (N,) float32 reflectance in [0, 1].
    labels: (N,) uint8 trainId of the surface each point lies on.
    """

    points: np.ndarray
    intensity: np.ndarray
    labels: np.ndarray

    def to_semantic_kitti_label(self) -> bytes:
        """SemanticKITTI ``labels/%06d.label`` bytes: uint32 per point, semantic id in the
        lower 16 bits (see :func:`semantic_kitti_ids`), instance id (trainId + 1) above."""
        sem = semantic_kitti_ids(self.labels).astype(np.uint32)
        inst = (self.labels.astype(np.uint32) + 1) & 0xFFFF
        return np.ascontiguousarray(sem | (inst << 16), dtype="<u4").tobytes()

    def to_kitti_bin(self) -> bytes:
        """KITTI ``velodyne/%06d.bin`` bytes: float32 (x, y, z, reflectance) per point."""
        out = np.concatenate([self.points, self.intensity[:, None]], axis=1)
        return np.ascontiguousarray(out, dtype="<f4").tobytes()


# SemanticKITTI semantic ids written for each trainId, cycled over the points of a class in
# scan order, so that the mapping table of ``protocols/semantic_kitti.toml`` is exercised:
# several ids per Cityscapes class (lane-marking is road, trunk is vegetation), moving ids,
# and ids that are not scored (wall -> other-structure, traffic light -> other-object, bus,
# on-rails, sky and ignore -> unlabeled). Every 97th point of a scan is an outlier (id 1).
SEMANTIC_KITTI_IDS = {
    0: (40, 40, 40, 60), 1: (48,), 2: (50,), 3: (52,), 4: (51,), 5: (80,), 6: (99,), 7: (81,),
    8: (70, 70, 71), 9: (72,), 10: (0,), 11: (30, 254), 12: (31, 32, 253, 255), 13: (10, 252),
    14: (18, 258), 15: (13, 257), 16: (16, 256), 17: (15,), 18: (11,), 255: (0,)}
OUTLIER_EVERY = 97


def semantic_kitti_ids(labels: np.ndarray) -> np.ndarray:
    """(N,) uint8 trainIds of a scan's points -> (N,) uint16 SemanticKITTI semantic ids
    (:data:`SEMANTIC_KITTI_IDS`, cycled per class in scan order; every 97th point 1)."""
    labels = np.asarray(labels)
    out = np.zeros(labels.shape, dtype=np.uint16)
    for k, ids in SEMANTIC_KITTI_IDS.items():
        idx = np.flatnonzero(labels == k)
        out[idx] = np.asarray(ids, dtype=np.uint16)[np.arange(idx.size) % len(ids)]
    out[::OUTLIER_EVERY] = 1
    return out


def scan(renderer: Renderer, T_mesh_velo: np.ndarray, n_azimuth: int = 2048,
         max_range: float = MAX_RANGE) -> LidarScan:
    """Ray-cast one scan from the Velodyne pose ``T_mesh_velo`` (4, 4) float64 (Velodyne
    frame to the mesh's frame; an affine map, applied as given)."""
    T = np.asarray(T_mesh_velo, dtype=np.float64)
    d_velo = beam_directions(n_azimuth)
    d_mesh = matmul_fixed(d_velo, T[:3, :3].T)
    hits = renderer.cast(T[:3, 3][None], d_mesh, grid=(len(hdl64_elevations_deg()), n_azimuth),
                         wrap_columns=True)
    d_len = _length(d_mesh)  # 1 for a rigid T
    keep = hits.hit & (hits.t64 * d_len <= max_range)
    t = hits.t64[keep]
    points = (t[:, None] * d_velo[keep]).astype(np.float32)
    n = hits.normals64[keep]
    d_unit = d_mesh[keep] / d_len[keep, None]
    incidence = np.abs((n[:, 0] * d_unit[:, 0] + n[:, 1] * d_unit[:, 1]) + n[:, 2] * d_unit[:, 2])
    labels = hits.labels[keep]
    albedo = (surface_colours()[labels].mean(axis=1)
              * renderer.mesh.texture.value(hits.points64[keep], labels, np.float64))
    intensity = np.clip(0.1 + 0.8 * incidence * albedo, 0.0, 1.0).astype(np.float32)
    return LidarScan(points=points, intensity=intensity, labels=labels)


def _length(d: np.ndarray) -> np.ndarray:
    """(N,) float64 lengths of (N, 3) vectors, summed left to right (the same bits on every
    CPU)."""
    return np.sqrt((d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) + d[:, 2] * d[:, 2])
