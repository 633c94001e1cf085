"""A headless point-cloud renderer: a virtual pinhole camera, a z-buffer and square-ish splats.

Open3D's offscreen renderer needs a GPU or a software Vulkan stack (and takes over a minute a
frame on a bare machine), so pictures of clouds are made here by projecting the points:

1. every point goes through the virtual camera (``T_world_cam``, ``K``; docs/design.md section 1
   conventions), points with ``z <= near`` are dropped;
2. each point covers the pixels of a disc of ``radius`` pixels around its rounded projection
   (pixel centres at integer coordinates; radius 0 is one pixel);
3. per pixel the nearest point wins (z-buffer on z-depth; ties go to the earlier point).

The result is an index image (which point each pixel shows) and a depth image; colouring and
writing PNGs happen in :mod:`vlrc_eval.vis.render_png`. :func:`auto_camera` places the virtual
camera behind and above a given camera (the first of a sequence), looking along it, with a
focal length that frames the cloud; :func:`frustum_segments` and :func:`project_segments` turn
the sequence's cameras into 2D line segments to draw on top.

Numpy only, no files. Convention: OpenCV axes (+x right, +y down, +z forward), ``T_world_cam``
camera-to-world, K in pixels.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .._checks import check_finite, check_shape
from ..errors import ConfigError, ShapeError
from .transforms import invert_se3

NEAR = 1e-3  # metres: points nearer than this to the virtual camera's plane are not drawn


@dataclass(frozen=True)
class VirtualCamera:
    """The camera a picture is rendered from.

    T_world_cam: (4, 4) float64, SE(3), camera-to-world, OpenCV axes.
    K: (3, 3) float64, pixels; pixel centres at integer coordinates.
    image_hw: (H, W) of the picture in pixels.
    """

    T_world_cam: np.ndarray
    K: np.ndarray
    image_hw: tuple[int, int]

    def __post_init__(self):
        check_shape(np.asarray(self.T_world_cam), (4, 4), "T_world_cam", where="render camera")
        check_shape(np.asarray(self.K), (3, 3), "K", where="render camera")
        check_finite(self.T_world_cam, "T_world_cam", where="render camera")
        check_finite(self.K, "K", where="render camera")
        h, w = (int(x) for x in self.image_hw)
        if h < 1 or w < 1:
            raise ShapeError(where="render camera", expected="an image size of at least 1x1",
                             found=f"{h}x{w}", fix="give a positive height and width")

    def to_camera(self, points_world: np.ndarray) -> np.ndarray:
        """points_world: (N, 3) float, world frame. Returns (N, 3) float64, camera frame."""
        T = invert_se3(self.T_world_cam)
        return np.asarray(points_world, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]

    def project(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """points_world: (N, 3) float. Returns uv (N, 2) float64 pixels (NaN/inf where z = 0)
        and z (N,) float64 metres (points behind the camera get a uv too; test ``z > 0``)."""
        pts = self.to_camera(points_world)
        z = pts[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            hom = pts @ np.asarray(self.K, np.float64).T
            uv = hom[:, :2] / z[:, None]
        return uv, z


@dataclass(frozen=True)
class Render:
    """What each pixel of a picture shows.

    index: (H, W) int64, the point drawn at each pixel (row of the input), -1 = background.
    depth: (H, W) float64, metres, z-depth of that point in the virtual camera; inf = background.
    """

    index: np.ndarray
    depth: np.ndarray

    @property
    def covered(self) -> np.ndarray:
        """(H, W) bool: a point is drawn here."""
        return self.index >= 0

    def colourise(self, colours: np.ndarray, background: Sequence[int] = (255, 255, 255)
                  ) -> np.ndarray:
        """colours: (N, 3) uint8 RGB per input point. Returns (H, W, 3) uint8 RGB."""
        colours = np.asarray(colours)
        if colours.ndim != 2 or colours.shape[1] != 3:
            raise ShapeError(where="render colours", expected="colours of shape (N, 3)",
                             found=f"shape {colours.shape}", fix="give one RGB per point")
        if self.index.size and self.index.max() >= colours.shape[0]:
            raise ShapeError(where="render colours", expected=f"at least "
                             f"{int(self.index.max()) + 1} colours (one per point)",
                             found=f"{colours.shape[0]}", fix="give one RGB per point")
        out = np.empty(self.index.shape + (3,), dtype=np.uint8)
        out[:] = np.asarray(background, dtype=np.uint8)
        hit = self.covered
        out[hit] = colours[self.index[hit]].astype(np.uint8)
        return out


def disc_offsets(radius: int) -> np.ndarray:
    """(K, 2) int64 pixel offsets (du, dv) of a splat: ``du^2 + dv^2 <= radius^2 + radius``.

    radius 0: the pixel itself; 1: the 3x3 square; 2: the 5x5 square less its 4 corners (21).
    """
    r = int(radius)
    if r < 0:
        raise ConfigError(where="--point-size", expected="a splat radius >= 0 pixels",
                          found=str(radius), fix="pass 0 (one pixel), 1 or 2")
    d = np.arange(-r, r + 1)
    du, dv = np.meshgrid(d, d, indexing="xy")
    keep = du * du + dv * dv <= r * r + r
    return np.stack([du[keep], dv[keep]], axis=1).astype(np.int64)


def render_points(points_world: np.ndarray, camera: VirtualCamera, radius: int = 1,
                  near: float = NEAR) -> Render:
    """Z-buffer render of a point cloud.

    points_world: (N, 3) float, world frame, metres (non-finite rows are skipped).
    camera: the virtual camera. radius: splat radius in pixels (:func:`disc_offsets`).
    Returns a :class:`Render`; a point drawn at pixel (u, v) is the nearest (smallest z-depth)
    of those whose splat covers it.
    """
    points_world = np.asarray(points_world, dtype=np.float64)
    check_shape(points_world, ("N", 3), "points_world", where="render")
    H, W = (int(x) for x in camera.image_hw)
    offsets = disc_offsets(radius)
    uv, z = camera.project(points_world)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(uv).all(axis=1) & np.isfinite(z) & (z > near)
    idx = np.flatnonzero(ok)
    # pixel centres at integer coordinates: the pixel of (u, v) is (round(u), round(v))
    r = int(radius)
    with np.errstate(invalid="ignore"):
        col = np.floor(uv[idx, 0] + 0.5)
        row = np.floor(uv[idx, 1] + 0.5)
        near_image = (col >= -r) & (col <= W - 1 + r) & (row >= -r) & (row <= H - 1 + r)
    idx, col, row = idx[near_image], col[near_image].astype(np.int64), \
        row[near_image].astype(np.int64)
    order = np.argsort(z[idx], kind="stable")  # rank 0 = nearest
    idx, col, row = idx[order], col[order], row[order]
    n = idx.size
    rank_buf = np.full(H * W, n, dtype=np.int64)
    rank = np.arange(n, dtype=np.int64)
    for du, dv in offsets:
        c, rr = col + du, row + dv
        inside = (c >= 0) & (c < W) & (rr >= 0) & (rr < H)
        np.minimum.at(rank_buf, rr[inside] * W + c[inside], rank[inside])
    hit = rank_buf < n
    index = np.full(H * W, -1, dtype=np.int64)
    index[hit] = idx[rank_buf[hit]]
    depth = np.full(H * W, np.inf)
    depth[hit] = z[index[hit]]
    return Render(index=index.reshape(H, W), depth=depth.reshape(H, W))


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Camera-to-world pose of a camera at ``eye`` looking at ``target``.

    eye, target: (3,) float64, world frame, metres. up: (3,) float64, the world direction that
    should point up in the picture (the camera's -y axis, OpenCV).
    Returns T_world_cam: (4, 4) float64, SE(3).
    """
    eye, target, up = (np.asarray(a, dtype=np.float64).reshape(3) for a in (eye, target, up))
    forward = target - eye
    if np.linalg.norm(forward) < 1e-12:
        raise ConfigError(where="render viewpoint", expected="eye and target apart",
                          found="the same point", fix="move the eye away from the target")
    z = forward / np.linalg.norm(forward)
    down = -up / max(np.linalg.norm(up), 1e-12)
    x = np.cross(down, z)
    if np.linalg.norm(x) < 1e-9:
        raise ConfigError(where="render viewpoint", expected="an up vector not along the view",
                          found="up parallel to the viewing direction",
                          fix="look at the target from another direction")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


def auto_camera(points_world: np.ndarray, T_world_cam0: np.ndarray,
                image_hw: Sequence[int] = (540, 960), back: float = 0.35, above: float = 0.45,
                ahead: float = 0.45, margin_px: float = 12.0,
                extra_points: np.ndarray | None = None) -> VirtualCamera:
    """A viewpoint behind and above a camera (the first of a sequence), framing the cloud.

    points_world: (N, 3) float, the cloud, world frame, metres (non-finite rows ignored).
    T_world_cam0: (4, 4) float64, camera-to-world pose of the camera to stand behind.
    image_hw: (H, W) of the picture.
    back, above, ahead: fractions of L, the 90th percentile of how far the cloud reaches along
        camera 0's optical axis: the eye sits ``back * L`` behind camera 0 and ``above * L``
        above it (camera 0's -y), and looks at the point ``ahead * L`` in front of camera 0.
    extra_points: (M, 3) float, more points the picture must hold (camera centres), or None.
    Returns a :class:`VirtualCamera` whose focal length fits the 1st..99th percentile of the
    points (and every extra point) inside the picture with ``margin_px`` to spare; principal
    point at the picture's centre.
    """
    pts = np.asarray(points_world, dtype=np.float64)
    check_shape(pts, ("N", 3), "points_world", where="auto viewpoint")
    T0 = np.asarray(T_world_cam0, dtype=np.float64)
    check_shape(T0, (4, 4), "T_world_cam0", where="auto viewpoint")
    pts = pts[np.isfinite(pts).all(axis=1)]
    if pts.shape[0] == 0:
        raise ShapeError(where="auto viewpoint", expected="at least one finite point",
                         found="none", fix="render a cloud with points in it")
    centre, right, down, forward = T0[:3, 3], T0[:3, 0], T0[:3, 1], T0[:3, 2]
    along = (pts - centre) @ forward
    in_front = along[along > 0]
    reach = float(np.percentile(in_front, 90)) if in_front.size else \
        float(np.percentile(np.linalg.norm(pts - centre, axis=1), 90))
    reach = max(reach, 1.0)
    eye = centre - back * reach * forward - above * reach * down
    target = centre + ahead * reach * forward
    T = look_at(eye, target, -down)
    H, W = (int(x) for x in image_hw)
    # focal length: fit the cloud's spread (robust) and every extra point
    cam = invert_se3(T)
    frame_pts = pts @ cam[:3, :3].T + cam[:3, 3]
    front = frame_pts[frame_pts[:, 2] > NEAR]
    need_x, need_y = [], []
    if front.size:
        ax = np.abs(front[:, 0] / front[:, 2])
        ay = np.abs(front[:, 1] / front[:, 2])
        need_x.append(np.percentile(ax, 99))
        need_y.append(np.percentile(ay, 99))
    if extra_points is not None:
        extra = np.asarray(extra_points, dtype=np.float64).reshape(-1, 3)
        extra = extra[np.isfinite(extra).all(axis=1)] @ cam[:3, :3].T + cam[:3, 3]
        extra = extra[extra[:, 2] > NEAR]
        if extra.size:
            need_x.append(np.abs(extra[:, 0] / extra[:, 2]).max())
            need_y.append(np.abs(extra[:, 1] / extra[:, 2]).max())
    half_w, half_h = max(W / 2 - margin_px, 1.0), max(H / 2 - margin_px, 1.0)
    fx = half_w / max(max(need_x, default=1.0), 1e-6)
    fy = half_h / max(max(need_y, default=1.0), 1e-6)
    f = float(min(fx, fy, 50.0 * max(W, H)))
    K = np.array([[f, 0.0, (W - 1) / 2], [0.0, f, (H - 1) / 2], [0.0, 0.0, 1.0]])
    return VirtualCamera(T_world_cam=T, K=K, image_hw=(H, W))


def frustum_segments(T_world_cam: np.ndarray, K: np.ndarray, image_hw: Sequence[int],
                     size: float = 1.0) -> np.ndarray:
    """The pyramid of a camera as 3D line segments, its apex at the camera centre.

    T_world_cam: (4, 4) float64, camera-to-world. K: (3, 3) float64, pixels of an (H, W) =
    ``image_hw`` image. size: metres, the z-depth of the pyramid's base.
    Returns (8, 2, 3) float64 world-frame segments: 4 edges from the centre to the image
    corners' rays at z = size, then the 4 sides of the base (top, right, bottom, left).
    """
    H, W = (int(x) for x in image_hw)
    corners = np.array([[-0.5, -0.5], [W - 0.5, -0.5], [W - 0.5, H - 0.5], [-0.5, H - 0.5]])
    Kinv = np.linalg.inv(np.asarray(K, dtype=np.float64))
    rays = np.concatenate([corners, np.ones((4, 1))], axis=1) @ Kinv.T
    base_cam = rays / rays[:, 2:3] * size
    T = np.asarray(T_world_cam, dtype=np.float64)
    base = base_cam @ T[:3, :3].T + T[:3, 3]
    apex = T[:3, 3]
    segs = [(apex, base[i]) for i in range(4)] + [(base[i], base[(i + 1) % 4]) for i in range(4)]
    return np.array(segs, dtype=np.float64)


def project_segments(segments_world: np.ndarray, camera: VirtualCamera,
                     near: float = NEAR) -> np.ndarray:
    """Project 3D segments into the picture, cut at the near plane and at the picture's border.

    segments_world: (M, 2, 3) float, world frame. Returns (K, 2, 2) float64 pixel segments
    ((u0, v0), (u1, v1)), K <= M: a segment wholly behind the near plane or outside the
    picture is dropped.
    """
    segs = np.asarray(segments_world, dtype=np.float64)
    if segs.ndim != 3 or segs.shape[1:] != (2, 3):
        raise ShapeError(where="render segments", expected="segments of shape (M, 2, 3)",
                         found=f"shape {segs.shape}", fix="give pairs of 3D points")
    m = segs.shape[0]
    a = camera.to_camera(segs[:, 0])
    b = camera.to_camera(segs[:, 1])
    za, zb = a[:, 2], b[:, 2]
    keep = (za > near) | (zb > near)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (near - za) / (zb - za)  # where the segment crosses the near plane
    cut = np.where(za <= near, s, 0.0)[:, None]
    a2 = np.where(za[:, None] <= near, a + cut * (b - a), a)
    cut_b = np.where(zb <= near, s, 1.0)[:, None]
    b2 = np.where(zb[:, None] <= near, a + cut_b * (b - a), b)
    K = np.asarray(camera.K, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        pa = (a2 @ K.T)[:, :2] / a2[:, 2:3]
        pb = (b2 @ K.T)[:, :2] / b2[:, 2:3]
    keep &= np.isfinite(pa).all(axis=1) & np.isfinite(pb).all(axis=1)
    H, W = (int(x) for x in camera.image_hw)
    out = []
    for i in np.flatnonzero(keep) if m else []:
        clipped = _clip_to_box(pa[i], pb[i], -0.5, -0.5, W - 0.5, H - 0.5)
        if clipped is not None:
            out.append(clipped)
    return np.array(out, dtype=np.float64).reshape(-1, 2, 2)


def _clip_to_box(p0: np.ndarray, p1: np.ndarray, xmin: float, ymin: float, xmax: float,
                 ymax: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Liang-Barsky clipping of the 2D segment p0-p1 to a box; None when it misses the box."""
    d = p1 - p0
    t0, t1 = 0.0, 1.0
    for p, q in ((-d[0], p0[0] - xmin), (d[0], xmax - p0[0]),
                 (-d[1], p0[1] - ymin), (d[1], ymax - p0[1])):
        if p == 0:
            if q < 0:
                return None
            continue
        t = q / p
        if p < 0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
        if t0 > t1:
            return None
    return p0 + t0 * d, p0 + t1 * d
