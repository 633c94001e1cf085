"""Ray casting a :class:`~vlrc_eval.synth.scene.SceneMesh`: Open3D's RaycastingScene proposes,
float64 arithmetic in a fixed order decides.

:meth:`Renderer.render` gives, for a pinhole camera, the z-depth (OpenCV axes, pixel centres at
integer coordinates, docs/design.md section 1), the trainId of the surface each pixel sees (sky
where the ray hits nothing) and a shaded, textured RGB image. Shading is view-independent
(ambient plus Lambert from a fixed sun, with cast shadows) and the texture is fixed to the
surfaces, so a surface point has the same colour in every frame up to 8-bit rounding.

**The same bits on every CPU** (docs/reproducibility.md, "The synthetic street on another
CPU"). Embree chooses its float32 kernels by CPU, so a ray that passes within round-off of a
triangle's edge can hit one triangle on one machine and its neighbour (or nothing) on another.
Here Embree only proposes: each ray of a grid (image pixels, LiDAR beams x azimuths, shadow
rays) takes as candidates the triangles Embree hit for it and its 8 grid neighbours, and
:meth:`Renderer._intersect` (Moller-Trumbore in float64, edges inclusive, elementwise IEEE
operations only) decides the first hit among them: the smallest t, then the smallest triangle
index. A ray that flips on another CPU lies on an edge between surfaces its neighbours see, so
the alternatives are among its candidates whichever way Embree went. Depth, hit points and
normals are computed from the decided triangle in float64, never taken from Embree.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.transforms import matmul_fixed
from .palette import ID, surface_colours
from .scene import SceneMesh

AMBIENT = 0.42
DIFFUSE = 0.58
SKY = ID["sky"]
# barycentric margin of the float64 hit test: float32 vertices (6e-8 relative, ~1e-5 m at 100 m)
# move an edge by ~1e-6 of a metre-sized triangle; 1e-5 closes such cracks and stays far below
# a pixel's footprint (a ray on the margin of two triangles is decided by t, then index)
EDGE_EPS = 1e-5


@dataclass(frozen=True)
class Hits:
    """First hits of a batch of rays, as decided in float64.

    t64: (N,) float64, ray parameter (metres per unit of the direction's length); inf = no hit.
    labels: (N,) uint8 trainIds (sky = 10 where nothing is hit).
    points64: (N, 3) float64, hit points in the mesh's frame (NaN where nothing is hit).
    normals64: (N, 3) float64, unit face normals turned towards the ray's origin (0 = no hit).
    ``t``, ``points``, ``normals``: the same rounded to float32.
    """

    t64: np.ndarray
    labels: np.ndarray
    points64: np.ndarray
    normals64: np.ndarray

    @property
    def t(self) -> np.ndarray:
        return self.t64.astype(np.float32)

    @property
    def points(self) -> np.ndarray:
        return self.points64.astype(np.float32)

    @property
    def normals(self) -> np.ndarray:
        return self.normals64.astype(np.float32)

    @property
    def hit(self) -> np.ndarray:
        """(N,) bool: the ray hit a surface."""
        return np.isfinite(self.t64)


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
        tri = np.asarray(mesh.vertices, dtype=np.float64)[np.asarray(mesh.triangles, np.int64)]
        self._v0 = tri[:, 0]
        self._e1 = tri[:, 1] - tri[:, 0]
        self._e2 = tri[:, 2] - tri[:, 0]
        n = _cross(self._e1, self._e2)
        with np.errstate(invalid="ignore", divide="ignore"):
            self._normals = n / _norm(n)[:, None]  # (T, 3) float64 unit face normals

    def _tensor(self, array: np.ndarray):
        from .._lazy import open3d

        return open3d().core.Tensor(np.ascontiguousarray(array, dtype=np.float32))

    def _embree(self, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """(N,) int64 index of the triangle Embree hits first (float32 rays), -1 for none."""
        rays = np.empty((len(directions), 6), dtype=np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = directions
        ans = self._scene.cast_rays(self._tensor(rays))
        prim = ans["primitive_ids"].numpy().astype(np.int64)
        prim[~np.isfinite(ans["t_hit"].numpy())] = -1
        return prim

    def _intersect(self, origins: np.ndarray, directions: np.ndarray, prims: np.ndarray,
                   tmin: float = 0.0) -> np.ndarray:
        """Moller-Trumbore in float64 with elementwise IEEE operations only (no BLAS, no
        reductions): the same bits on every CPU. origins: (N, 3) or (1, 3) float64; directions:
        (N, 3) float64; prims: (N,) int64 triangle indices (-1: none). Edges count as inside,
        widened by :data:`EDGE_EPS` in barycentric units, so the cracks that float32 vertices
        leave between neighbouring triangles do not let a ray through.
        Returns (N,) float64 ray parameter of the hit, inf where the ray misses (or t <= tmin)."""
        valid = prims >= 0
        p = np.where(valid, prims, 0)
        e1, e2 = self._e1[p], self._e2[p]
        d = directions
        pv = _cross(d, e2)
        det = _dot(e1, pv)
        tv = origins - self._v0[p]
        qv = _cross(tv, e1)
        with np.errstate(invalid="ignore", divide="ignore"):
            u = _dot(tv, pv) / det
            v = _dot(d, qv) / det
            t = _dot(e2, qv) / det
        eps = EDGE_EPS
        hit = valid & (det != 0) & (u >= -eps) & (v >= -eps) & (u + v <= 1 + eps) & (t > tmin)
        return np.where(hit, t, np.inf)

    def _decide(self, origins: np.ndarray, directions: np.ndarray, proposed: np.ndarray,
                grid: tuple[int, int] | None, wrap_columns: bool, tmin: float = 0.0
                ) -> tuple[np.ndarray, np.ndarray]:
        """The first hit of each ray among the triangles proposed for it and its grid
        neighbours (module docstring). origins: (N, 3) or (1, 3) float64; directions: (N, 3)
        float64; proposed: (N,) int64 from Embree; grid: (rows, cols) with rows * cols = N
        (None: each ray alone). Returns t (N,) float64 (inf: no hit) and prim (N,) int64."""
        cand = _neighbourhood(proposed, grid, wrap_columns)  # (N, 9) or (N, 1)
        t = np.full(len(proposed), np.inf)
        prim = np.full(len(proposed), -1, dtype=np.int64)
        one, t_one, many, tk = self._candidate_hits(origins, directions, cand,
                                                    np.ones(len(cand), bool), tmin)
        t[one] = t_one
        prim[one] = np.where(np.isfinite(t_one), cand[one, 0], -1)
        best = tk.min(axis=1)
        ids = np.where((tk == best[:, None]) & np.isfinite(tk), cand[many],
                       np.iinfo(np.int64).max).min(axis=1)
        t[many] = best
        prim[many] = np.where(np.isfinite(best), ids, -1)
        return t, prim

    def _candidate_hits(self, origins: np.ndarray, directions: np.ndarray, cand: np.ndarray,
                        rays: np.ndarray, tmin: float = 0.0):
        """The float64 test of each ray's candidates, for the rays where ``rays`` (N,) bool.
        cand: (N, k) int64 (:func:`_neighbourhood`). Returns (one, t_one, many, tk): the rays
        whose candidates are all one triangle (not -1) and the ray parameter of it, (M,) and
        (M,) float64; the other rays and the parameter of each candidate, (R,) and (R, k)
        float64 (inf: missed, or no candidate)."""
        agree = (cand == cand[:, :1]).all(axis=1)
        one = np.flatnonzero(rays & agree & (cand[:, 0] >= 0))
        many = np.flatnonzero(rays & ~agree)
        k = cand.shape[1]
        single = len(origins) == 1
        t_one = self._intersect(origins if single else origins[one], directions[one],
                                cand[one, 0], tmin)
        tk = self._intersect(origins if single else np.repeat(origins[many], k, axis=0),
                             np.repeat(directions[many], k, axis=0), cand[many].ravel(),
                             tmin).reshape(-1, k)
        return one, t_one, many, tk

    def cast(self, origins: np.ndarray, directions: np.ndarray,
             grid: tuple[int, int] | None = None, wrap_columns: bool = False) -> Hits:
        """First hits, decided as the module docstring says.

        origins: (N, 3) or (1, 3) float64; directions: (N, 3) float64, the mesh's frame (need
        not be unit; the ray parameter is in units of their length). grid: (rows, cols) when
        the rays are a grid in row-major order (pixels; LiDAR beams x azimuths), so that
        neighbours propose candidates; wrap_columns: the last column neighbours the first
        (a LiDAR's azimuths)."""
        origins = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        directions = np.asarray(directions, dtype=np.float64)
        proposed = self._embree(origins, directions)
        t, prim = self._decide(origins, directions, proposed, grid, wrap_columns)
        hit = prim >= 0
        labels = np.full(len(t), SKY, dtype=np.uint8)
        labels[hit] = self.mesh.labels[prim[hit]]
        normals = np.zeros((len(t), 3), dtype=np.float64)
        normals[hit] = self._normals[prim[hit]]
        facing = _dot(normals, directions) > 0
        normals[facing] *= -1.0
        points = np.full((len(t), 3), np.nan)
        points[hit] = origins[0] + t[hit, None] * directions[hit] if len(origins) == 1 else \
            origins[hit] + t[hit, None] * directions[hit]
        return Hits(t64=np.where(hit, t, np.inf), labels=labels, points64=points,
                    normals64=normals)

    def occluded(self, origins: np.ndarray, direction: np.ndarray, valid: np.ndarray,
                 grid: tuple[int, int] | None, tnear: float = 1e-3) -> np.ndarray:
        """(N,) bool: a surface lies along ``direction`` (3,) beyond ``tnear`` from each origin
        (N, 3) float64 where ``valid`` (N,) bool; decided like :meth:`cast`: any candidate
        triangle of the ray and its grid neighbours that the float64 test hits."""
        d = np.broadcast_to(np.asarray(direction, np.float64), origins.shape)
        start = origins + tnear * d  # Embree's t >= 0 from here is t >= tnear from the origin
        proposed = np.full(len(origins), -1, dtype=np.int64)
        idx = np.flatnonzero(valid)
        if len(idx):
            proposed[idx] = self._embree(start[idx], d[idx])
        cand = _neighbourhood(proposed, grid, False)
        out = np.zeros(len(origins), dtype=bool)
        one, t_one, many, tk = self._candidate_hits(start, d, cand, np.asarray(valid, bool))
        out[one] = np.isfinite(t_one)
        out[many] = np.isfinite(tk).any(axis=1)
        return out

    def radiance(self, hits: Hits, directions: np.ndarray,
                 grid: tuple[int, int] | None = None) -> np.ndarray:
        """(N, 3) float32 linear RGB in [0, 1] of the hit points (sky colour where no hit).

        directions: (N, 3) float64, the rays' directions (only used for the sky's gradient);
        grid: the rays' grid (rows, cols), so that shadow rays are decided like first hits.
        Computed in float64 with elementwise operations, rounded to float32 at the end."""
        out = np.empty((len(hits.t), 3), dtype=np.float64)
        hit = hits.hit
        idx = np.flatnonzero(hit)
        if len(idx):
            p, n, lab = hits.points64[idx], hits.normals64[idx], hits.labels[idx]
            lambert = np.clip(_dot(n, self.sun[None]), 0.0, None)
            lit = np.zeros(len(hits.t), dtype=bool)
            lit[idx[lambert > 0]] = True
            origins = np.zeros((len(hits.t), 3))
            origins[idx] = p + 2e-3 * n
            shadow = self.occluded(origins, self.sun, lit, grid)
            lambert[shadow[idx]] = 0.0
            factor = (AMBIENT + DIFFUSE * lambert) * self.mesh.texture.value(p, lab, np.float64)
            out[idx] = self._colours[lab].astype(np.float64) * factor[:, None]
        sky = np.flatnonzero(~hit)
        if len(sky):
            d = np.asarray(directions, np.float64)[sky]
            elev = _dot(d, self.sky_up[None]) / _norm(d)
            factor = 1.0 - 0.3 * np.clip(elev, 0.0, 1.0)
            out[sky] = self._colours[SKY].astype(np.float64) * factor[:, None]
        return out.astype(np.float32)

    def camera_rays(self, K: np.ndarray, width: int, height: int) -> np.ndarray:
        """(H * W, 3) float64 ray directions in the camera frame with z = 1 (row-major
        pixels; pixel centres at integer coordinates). K: (3, 3) upper triangular, K[2, 2] = 1;
        solved by back-substitution with elementwise operations (no matrix inverse)."""
        key = (tuple(np.asarray(K, np.float64).ravel()), int(width), int(height))
        if self._rays_key != key:
            K = np.asarray(K, dtype=np.float64)
            u, v = np.meshgrid(np.arange(width, dtype=np.float64),
                               np.arange(height, dtype=np.float64))
            y = (v.ravel() - K[1, 2]) / K[1, 1]
            x = (u.ravel() - K[0, 2] - K[0, 1] * y) / K[0, 0]
            self._rays = np.stack([x, y, np.ones(u.size)], axis=1)
            self._rays_key = key
        return self._rays

    def render(self, K: np.ndarray, T_mesh_cam: np.ndarray, width: int, height: int) -> Frame:
        """Render a pinhole camera.

        K: (3, 3) float64, pixels of a (height, width) image; pixel centres at integers.
        T_mesh_cam: (4, 4) float64, camera-to-mesh-frame, OpenCV camera axes.
        """
        T = np.asarray(T_mesh_cam, dtype=np.float64)
        directions = matmul_fixed(self.camera_rays(K, width, height), T[:3, :3].T)
        grid = (int(height), int(width))
        hits = self.cast(T[:3, 3][None], directions, grid)  # z = 1 in the camera: t is z-depth
        depth = np.where(hits.hit, hits.t, np.float32(0.0)).reshape(height, width)
        rgb = self.radiance(hits, directions, grid)
        rgb *= 255.0
        np.rint(rgb, out=rgb)
        np.clip(rgb, 0, 255, out=rgb)
        return Frame(depth=depth.astype(np.float32), labels=hits.labels.reshape(height, width),
                     rgb=rgb.astype(np.uint8).reshape(height, width, 3))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N, 3) float64 arrays, elementwise operations only."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
                     a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product of (N, 3) (or (1, 3)) float64 arrays, summed left to right."""
    return (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]) + a[:, 2] * b[:, 2]


def _norm(a: np.ndarray) -> np.ndarray:
    return np.sqrt(_dot(a, a))


def _neighbourhood(proposed: np.ndarray, grid: tuple[int, int] | None,
                   wrap_columns: bool) -> np.ndarray:
    """(N, 9) int64 candidates of each ray of a (rows, cols) grid: the proposals of the ray and
    its 8 neighbours (-1 beyond the grid's border; columns wrap when ``wrap_columns``), the ray's
    own first. Without a grid, (N, 1): the ray's own proposal."""
    if grid is None:
        return proposed[:, None]
    rows, cols = grid
    g = np.pad(proposed.reshape(rows, cols), 1, constant_values=-1)
    if wrap_columns:
        g[:, 0], g[:, -1] = g[:, -2], g[:, 1]
    shifts = [(0, 0)] + [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]
    return np.stack([g[1 + dr:1 + dr + rows, 1 + dc:1 + dc + cols].ravel() for dr, dc in shifts],
                    axis=1)
