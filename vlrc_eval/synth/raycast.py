"""Ray casting a :class:`~vlrc_eval.synth.scene.SceneMesh` with Open3D's RaycastingScene.

:meth:`Renderer.render` gives, for a pinhole camera, the z-depth (OpenCV axes, pixel centres at
integer coordinates, docs/design.md section 1), the trainId of the surface each pixel sees (sky
where
the ray hits nothing) and a shaded, textured RGB image. Shading is view-independent (ambient
plus Lambert from a fixed sun, with cast shadows) and the texture is fixed to the surfaces, so a
surface point has the same colour in every frame up to 8-bit rounding.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .palette import ID, surface_colours
from .scene import SceneMesh

AMBIENT = 0.42
DIFFUSE = 0.58
SKY = ID["sky"]


@dataclass(frozen=True)
class Hits:
    """First hits of a batch of rays.

    t: (N,) float32, ray parameter (metres per unit of the direction's length); inf = no hit.
    labels: (N,) uint8 trainIds (sky = 10 where nothing is hit).
    points: (N, 3) float32, hit points in the mesh's frame (NaN where nothing is hit).
    normals: (N, 3) float32, unit face normals turned towards the ray's origin (0 = no hit).
    """

    t: np.ndarray
    labels: np.ndarray
    points: np.ndarray
    normals: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        """(N,) bool: the ray hit a surface."""
        return np.isfinite(self.t)


@dataclass(frozen=True)
class Frame:
    """One rendered view.

    depth: (H, W) float32, metres, z-depth in the camera frame (OpenCV); 0 = sky (invalid).
    labels: (H, W) uint8 Cityscapes trainIds (10 = sky).
    rgb: (H, W, 3) uint8, RGB order.
    """

    depth: np.ndarray
    labels: np.ndarray
    rgb: np.ndarray


class Renderer:
    """Holds the Open3D scene of one mesh (frame of the mesh's vertices).

    sun: (3,) direction towards the sun in the mesh's frame (normalised here).
    sky_up: (3,) the world's up direction in the mesh's frame (for the sky's gradient).
    """

    def __init__(self, mesh: SceneMesh, sun=(0.45, 0.25, 0.86), sky_up=(0.0, 0.0, 1.0)):
        from .._lazy import open3d

        o3d = open3d()
        self.mesh = mesh
        self.sun = np.asarray(sun, dtype=np.float64) / np.linalg.norm(sun)
        self.sky_up = np.asarray(sky_up, dtype=np.float64) / np.linalg.norm(sky_up)
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(mesh.vertices, np.float32)),
                                  o3d.core.Tensor(np.ascontiguousarray(mesh.triangles, np.uint32)))
        self._colours = surface_colours().astype(np.float32)
        self._rays_key, self._rays = None, None

    def _tensor(self, array: np.ndarray):
        from .._lazy import open3d

        return open3d().core.Tensor(np.ascontiguousarray(array, dtype=np.float32))

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> Hits:
        """origins: (N, 3) or (1, 3), directions: (N, 3) float, the mesh's frame (directions
        need not be unit; the ray parameter is in units of their length)."""
        directions = np.asarray(directions, dtype=np.float32)
        rays = np.empty((len(directions), 6), dtype=np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = directions
        ans = self._scene.cast_rays(self._tensor(rays))
        t = ans["t_hit"].numpy()
        hit = np.isfinite(t)
        labels = np.full(len(t), SKY, dtype=np.uint8)
        labels[hit] = self.mesh.labels[ans["primitive_ids"].numpy()[hit]]
        normals = ans["primitive_normals"].numpy()
        normals[~hit] = 0.0
        facing = np.einsum("ij,ij->i", normals, directions) > 0
        normals[facing] *= -1.0
        with np.errstate(invalid="ignore"):
            points = rays[:, :3] + t[:, None] * directions
        points[~hit] = np.nan
        return Hits(t=t, labels=labels, points=points, normals=normals)

    def radiance(self, hits: Hits, directions: np.ndarray) -> np.ndarray:
        """(N, 3) float32 linear RGB in [0, 1] of the hit points (sky colour where no hit).

        directions: (N, 3) the rays' directions (only used for the sky's gradient)."""
        out = np.empty((len(hits.t), 3), dtype=np.float32)
        hit = hits.hit
        idx = np.flatnonzero(hit)
        if len(idx):
            p, n, lab = hits.points[idx], hits.normals[idx], hits.labels[idx]
            lambert = np.clip(n @ self.sun.astype(np.float32), 0.0, None)
            lit = np.flatnonzero(lambert > 0)
            if len(lit):
                rays = np.empty((len(lit), 6), dtype=np.float32)
                rays[:, :3] = p[lit] + 2e-3 * n[lit]
                rays[:, 3:] = self.sun
                occluded = self._scene.test_occlusions(self._tensor(rays), tnear=1e-3).numpy()
                lambert[lit[occluded.astype(bool)]] = 0.0
            factor = (AMBIENT + DIFFUSE * lambert) * self.mesh.texture.value(p, lab)
            out[idx] = self._colours[lab] * factor[:, None]
        sky = np.flatnonzero(~hit)
        if len(sky):
            d = np.asarray(directions, np.float32)[sky]
            elev = (d @ self.sky_up.astype(np.float32)) / np.linalg.norm(d, axis=1)
            factor = 1.0 - 0.3 * np.clip(elev, 0.0, 1.0)
            out[sky] = self._colours[SKY] * factor[:, None]
        return out

    def camera_rays(self, K: np.ndarray, width: int, height: int) -> np.ndarray:
        """(H * W, 3) float64 ray directions in the camera frame with z = 1 (row-major
        pixels; pixel centres at integer coordinates)."""
        key = (tuple(np.asarray(K, np.float64).ravel()), int(width), int(height))
        if self._rays_key != key:
            K = np.asarray(K, dtype=np.float64)
            u, v = np.meshgrid(np.arange(width, dtype=np.float64),
                               np.arange(height, dtype=np.float64))
            d = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], axis=1) @ np.linalg.inv(K).T
            self._rays = d / d[:, 2:3]
            self._rays_key = key
        return self._rays

    def render(self, K: np.ndarray, T_mesh_cam: np.ndarray, width: int, height: int) -> Frame:
        """Render a pinhole camera.

        K: (3, 3) float64, pixels of a (height, width) image; pixel centres at integers.
        T_mesh_cam: (4, 4) float64, camera-to-mesh-frame, OpenCV camera axes.
        """
        T = np.asarray(T_mesh_cam, dtype=np.float64)
        directions = (self.camera_rays(K, width, height) @ T[:3, :3].T).astype(np.float32)
        hits = self.cast(T[:3, 3][None], directions)  # z = 1 in the camera: t is the z-depth
        depth = np.where(hits.hit, hits.t, np.float32(0.0)).reshape(height, width)
        rgb = self.radiance(hits, directions)
        rgb *= 255.0
        np.rint(rgb, out=rgb)
        np.clip(rgb, 0, 255, out=rgb)
        return Frame(depth=depth.astype(np.float32), labels=hits.labels.reshape(height, width),
                     rgb=rgb.astype(np.uint8).reshape(height, width, 3))
