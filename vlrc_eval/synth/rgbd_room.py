"""The synthetic room as an RGB-D scan (docs/scannet-seg.md "Synthetic room"): a triangle mesh
of a box room (floor, four walls, furniture boxes), every face subdivided into a grid so that
a view sees many vertices, a label and an instance per vertex; a walk of cameras inside it;
frames rendered by :class:`~vlrc_eval.synth.raycast.Renderer` (the street's renderer): depth
on the depth camera's grid, colour on the colour camera's, each pixel the palette colour of
the class it sees (times the solid texture's brightness, which keeps its chromaticity), so
that the colour model of :func:`room_model` names the class; and predictions with known
errors (pose noise, depth scale, focal). Numpy and the renderer only (files: the protocol).

Frames: the room's world frame, metres, z up, floor at z = 0, the room spanning
[0, ROOM[0]] x [0, ROOM[1]] x [0, ROOM[2]]. Cameras: OpenCV axes, ``T_world_cam``.
"""
from __future__ import annotations

import colorsys
from dataclasses import dataclass

import numpy as np

from ..geometry.transforms import matmul_fixed
from .scene import SceneMesh, SurfaceTexture
from .trajectory import look_rotation

ROOM = np.array([6.0, 5.0, 3.0])
# the room's classes, named alike in ScanNet20 and ScanNet200 (protocols/seg3d.toml)
CLASSES = ("wall", "floor", "chair", "table", "bed", "cabinet", "desk", "bookshelf", "door")
CELL = 0.1  # metres: the grid every face is cut into (about 16k vertices a room)
# ScanNet's cameras: the depth K of ScanNet's intrinsic_depth.txt (577.870605, 319.5, 239.5 at
# 640x480, the K OpenScene's ScanNet fusion uses for every scene) and a colour K of ScanNet's
# intrinsic_color.txt (1170.187988, 647.75, 483.75 at 1296x968): equal fields of view
SIZES = {"scannet": {"color": (968, 1296), "depth": (480, 640)},
         "small": {"color": (484, 648), "depth": (240, 320)}}
K_COLOR = np.array([[1170.187988, 0.0, 647.75], [0.0, 1170.187988, 483.75], [0.0, 0.0, 1.0]])
K_DEPTH = np.array([[577.870605, 0.0, 319.5], [0.0, 577.870605, 239.5], [0.0, 0.0, 1.0]])
POSE_NOISE = (0.01, 0.03, 0.1)  # metres of translation noise (and 100x degrees of rotation)
DEPTH_SCALE = 1.1
FOCAL_SCALE = 1.1


def palette() -> np.ndarray:
    """(len(CLASSES), 3) float64 RGB in [0, 1]: hues evenly spaced, saturation 0.7, value 0.9
    (chromaticities far apart: the colour model's classes)."""
    return np.array([colorsys.hsv_to_rgb(k / len(CLASSES), 0.7, 0.9)
                     for k in range(len(CLASSES))])


def scaled_K(K: np.ndarray, factor: float) -> np.ndarray:
    """K of the image resized by ``factor`` (docs/design.md section 1: pixel centres at
    integers, ``x' = (x + 0.5) * factor - 0.5``)."""
    out = np.asarray(K, dtype=np.float64).copy()
    out[:2, :2] *= factor
    out[:2, 2] = (out[:2, 2] + 0.5) * factor - 0.5
    return out


def cameras(size: str) -> dict[str, tuple[np.ndarray, tuple[int, int]]]:
    """name ("color", "depth") -> (K (3, 3) float64 pixels, (H, W)) of ``size``."""
    factor = 1.0 if size == "scannet" else 0.5
    return {"color": (scaled_K(K_COLOR, factor), SIZES[size]["color"]),
            "depth": (scaled_K(K_DEPTH, factor), SIZES[size]["depth"])}


@dataclass(frozen=True)
class RgbdRoom:
    """The room's mesh and parts.

    vertices: (V, 3) float64 metres, world. triangles: (T, 3) int64. vertex_class: (V,) int64
    index into CLASSES. vertex_part: (V,) int64 the part (box) each vertex belongs to.
    boxes: (P, 2, 3) float64 each part's [lo, hi] (walls and floor are flat boxes).
    part_class: (P,) int64 index into CLASSES.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    vertex_class: np.ndarray
    vertex_part: np.ndarray
    boxes: np.ndarray
    part_class: np.ndarray

    def mesh(self, seed: int = 0) -> SceneMesh:
        """The renderer's mesh: one class index per triangle (as its 'trainId')."""
        tri_class = self.vertex_class[self.triangles[:, 0]].astype(np.uint8)
        return SceneMesh(self.vertices.astype(np.float32), self.triangles.astype(np.int32),
                         tri_class, SurfaceTexture.from_seed(seed))


def _grid_face(origin, u, v, nu: int, nv: int) -> tuple[np.ndarray, np.ndarray]:
    """A rectangle origin + a u + b v (a, b in [0, 1]) cut into nu x nv cells."""
    a, b = np.meshgrid(np.linspace(0, 1, nu + 1), np.linspace(0, 1, nv + 1))
    pts = (np.asarray(origin, float)[None] + a.ravel()[:, None] * np.asarray(u, float)[None]
           + b.ravel()[:, None] * np.asarray(v, float)[None])
    i = np.arange(nv)[:, None] * (nu + 1) + np.arange(nu)[None]
    i = i.ravel()
    tris = np.concatenate([np.stack([i, i + 1, i + nu + 2], 1),
                           np.stack([i, i + nu + 2, i + nu + 1], 1)])
    return pts, tris


def _box_faces(lo, hi, skip_bottom: bool) -> tuple[np.ndarray, np.ndarray]:
    """The faces of the box [lo, hi], each cut into cells of about CELL (no shared vertices
    between faces); flat axes give one face."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    size = hi - lo
    verts, tris, n = [], [], 0
    for axis in range(3):
        a1, a2 = [k for k in range(3) if k != axis]
        for side in ((0, 1) if size[axis] > 0 else (0,)):
            if skip_bottom and axis == 2 and side == 0:
                continue
            origin = lo.copy()
            origin[axis] = lo[axis] if side == 0 else hi[axis]
            u, v = np.zeros(3), np.zeros(3)
            u[a1], v[a2] = size[a1], size[a2]
            if size[a1] == 0 or size[a2] == 0:
                continue
            p, t = _grid_face(origin, u, v, max(1, int(round(size[a1] / CELL))),
                              max(1, int(round(size[a2] / CELL))))
            verts.append(p)
            tris.append(t + n)
            n += len(p)
    return np.concatenate(verts), np.concatenate(tris)


def make_rgbd_room(rng: np.random.Generator, n_furniture: int = 6) -> RgbdRoom:
    """Floor, four walls and ``n_furniture`` boxes against the walls (each of a random
    furniture class, 0.4 .. 1.2 m, on the 0.1 m grid, footprints more than 0.1 m apart),
    leaving the middle (where the cameras walk) free. Only surfaces a camera in the room can
    see are meshed, as a scan holds only scanned surfaces: no box's bottom or the face against
    its wall, no floor under a box, no wall behind one (:func:`_drop_hidden`)."""
    idx = {c: k for k, c in enumerate(CLASSES)}
    X, Y, Z = ROOM
    parts = [((0, 0, 0), (X, Y, 0), idx["floor"]),
             ((0, 0, 0), (X, 0, Z), idx["wall"]), ((0, Y, 0), (X, Y, Z), idx["wall"]),
             ((0, 0, 0), (0, Y, Z), idx["wall"]), ((X, 0, 0), (X, Y, Z), idx["wall"])]
    things = [idx[c] for c in CLASSES[2:]]
    placed: list[tuple[np.ndarray, np.ndarray]] = []
    for j in range(n_furniture):
        for _ in range(100):  # a footprint apart from the others (no touching, coplanar faces)
            size = np.round(0.4 + rng.random(3) * 0.8, 1)
            side = j % 4  # along the walls in turn
            if side in (0, 1):  # against the y = 0 / y = Y walls
                x = 0.3 + rng.random() * (X - size[0] - 0.6)
                y = 0.0 if side == 0 else Y - size[1]
            else:
                y = 0.3 + rng.random() * (Y - size[1] - 0.6)
                x = 0.0 if side == 2 else X - size[0]
            lo = np.round(np.array([x, y, 0.0]), 1)  # on the walls' and the floor's grid
            hi = lo + size
            if all((lo[:2] > h[:2] + 0.1).any() or (hi[:2] < q[:2] - 0.1).any()
                   for q, h in placed):
                break
        else:
            continue  # no room left for it
        placed.append((lo, hi))
        parts.append((tuple(lo), tuple(hi), things[int(rng.integers(len(things)))]))
    verts, tris, vclass, vpart, n = [], [], [], [], 0
    for p, (lo, hi, cls) in enumerate(parts):
        v, t = _box_faces(lo, hi, skip_bottom=p >= 5)
        verts.append(v)
        tris.append(t + n)
        vclass.append(np.full(len(v), cls))
        vpart.append(np.full(len(v), p))
        n += len(v)
    boxes = np.array([[lo, hi] for lo, hi, _ in parts], dtype=np.float64)
    vpart = np.concatenate(vpart).astype(np.int64)
    tris, kept = _drop_hidden(np.concatenate(verts), np.concatenate(tris), vpart, boxes)
    return RgbdRoom(vertices=np.concatenate(verts)[kept], triangles=tris,
                    vertex_class=np.concatenate(vclass).astype(np.int64)[kept],
                    vertex_part=vpart[kept], boxes=boxes,
                    part_class=np.array([c for _, _, c in parts], dtype=np.int64))


def _drop_hidden(vertices: np.ndarray, triangles: np.ndarray, vertex_part: np.ndarray,
                 boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mesh without the triangles whose centroid lies in another part's closed box (the
    floor under a box, the wall behind it, a box's face against the wall or on the floor) and
    without the vertices no triangle is left on.

    vertices: (V, 3) float64 metres. triangles: (T, 3) int64. vertex_part: (V,) int64.
    boxes: (P, 2, 3) float64 [lo, hi] of each part. Returns (T', 3) int64 the kept triangles
    renumbered onto the kept vertices (in their order) and (V,) bool the kept vertices.
    """
    centroid = vertices[triangles].mean(axis=1)
    part = vertex_part[triangles[:, 0]]
    tol = 1e-9
    hidden = np.zeros(len(triangles), bool)
    for p, (lo, hi) in enumerate(boxes):
        inside = ((centroid >= lo - tol) & (centroid <= hi + tol)).all(axis=1)
        hidden |= inside & (part != p)
    triangles = triangles[~hidden]
    used = np.zeros(len(vertices), bool)
    used[triangles.ravel()] = True
    renumber = np.cumsum(used) - 1
    return renumber[triangles].astype(np.int64), used


WALK_PITCH = (-0.5, -0.15, 0.0)  # radians, frame i looks at pitch WALK_PITCH[i % 3]


def walk(n_frames: int, rng: np.random.Generator) -> np.ndarray:
    """(n_frames, 4, 4) float64 ``T_world_cam``: a loop around the room's middle (2.0 x 1.6 m
    half-axes) at about 1.5 m, turning once around while looking inwards across the room,
    frame i pitched by ``WALK_PITCH[i % 3]`` (down at the floor, at the walls' middle, level
    with the walls' top): with ScanNet's 45 degree vertical field of view a single pitch sees
    about half the height of a 3 m wall across the room, three pitches see it all (stride 2
    keeps the three: 2 and 3 are coprime). The loop's far side is 4 to 5 m away, so a view
    crosses the room and the floor in its middle is seen."""
    out = np.tile(np.eye(4), (n_frames, 1, 1))
    phase = rng.random() * 2 * np.pi
    for i in range(n_frames):
        a = phase + 2 * np.pi * i / n_frames
        centre = np.array([ROOM[0] / 2 + 2.0 * np.cos(a), ROOM[1] / 2 + 1.6 * np.sin(a),
                           1.5 + 0.1 * np.sin(3 * a)])
        yaw, pitch = a + np.pi, WALK_PITCH[i % len(WALK_PITCH)]
        forward = np.array([np.cos(yaw) * np.cos(pitch), np.sin(yaw) * np.cos(pitch),
                            np.sin(pitch)])
        out[i, :3, :3] = look_rotation(forward)
        out[i, :3, 3] = centre
    return out


def render_view(renderer, K: np.ndarray, hw: tuple[int, int], T_world_cam: np.ndarray,
                colours: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(depth (H, W) float32 metres z-depth, 0 = no surface; class (H, W) int64 index, -1 =
    none; rgb (H, W, 3) uint8: the class's palette colour times the texture's brightness)."""
    h, w = hw
    T = np.asarray(T_world_cam, dtype=np.float64)
    directions = matmul_fixed(renderer.camera_rays(K, w, h), T[:3, :3].T)
    hits = renderer.cast(T[:3, 3][None], directions, (h, w))
    hit = hits.hit
    depth = np.where(hit, hits.t, np.float32(0.0)).reshape(h, w).astype(np.float32)
    cls = np.where(hit, hits.labels.astype(np.int64), -1)
    rgb = np.zeros((h * w, 3))
    idx = np.flatnonzero(hit)
    bright = renderer.mesh.texture.value(hits.points64[idx], cls[idx], np.float64)
    rgb[idx] = colours[cls[idx]] * bright[:, None]
    rgb = np.clip(np.rint(rgb * 255.0), 0, 255).astype(np.uint8).reshape(h, w, 3)
    return depth, cls.reshape(h, w), rgb


def noisy_poses(rng: np.random.Generator, poses: np.ndarray, sigma_m: float) -> np.ndarray:
    """Each pose moved by N(0, sigma_m) metres a coordinate and turned about a random axis by
    N(0, 100 sigma_m) degrees (right-multiplied: in the camera frame)."""
    out = poses.copy()
    for k in range(len(out)):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = np.deg2rad(rng.normal() * 100.0 * sigma_m)
        Kx = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        R = np.eye(3) + np.sin(angle) * Kx + (1 - np.cos(angle)) * (Kx @ Kx)
        out[k, :3, :3] = poses[k, :3, :3] @ R
        out[k, :3, 3] = poses[k, :3, 3] + rng.normal(scale=sigma_m, size=3)
    return out


EMBED_DIM = 32
MODEL_NOTE = ("vlrc-eval synth --scene room colour model: recognises the synthetic room's class "
              "colours by their chromaticity, not language; for testing the toolkit only")


def room_basis() -> np.ndarray:
    """(EMBED_DIM, len(CLASSES)) float64 orthonormal columns (QR of a seeded Gaussian): the
    room classes' embeddings."""
    Q, R = np.linalg.qr(np.random.default_rng(2026).standard_normal((EMBED_DIM, len(CLASSES))))
    return Q * np.sign(np.diag(R))[None, :]


def room_text_embeddings(class_names) -> np.ndarray:
    """(C, EMBED_DIM) float32 unit rows for a benchmark's classes: a room class its basis
    column, any other class a seeded unit vector orthogonal to every room class (cosine 0
    with every feature the model outputs), so the model's class wins wherever it is best."""
    Q = room_basis()
    rng = np.random.default_rng(2027)
    out = np.empty((len(class_names), EMBED_DIM))
    room = {c: k for k, c in enumerate(CLASSES)}
    for j, name in enumerate(class_names):
        if name in room:
            out[j] = Q[:, room[name]]
        else:
            v = rng.standard_normal(EMBED_DIM)
            v -= Q @ (Q.T @ v)
            out[j] = v / np.linalg.norm(v)
    return out.astype(np.float32)


def room_model(output: str = "embeddings"):
    """The ONNX model of :mod:`vlrc_eval.synth.model` for the room's palette: ``embeddings``
    ``Q softmax(-d / sigma^2)`` over the room classes' chromaticities (Q = :func:`room_basis`),
    or ``logits`` ``-d / sigma^2`` (1, len(CLASSES), h, w) in CLASSES order."""
    from .model import build_model

    p = palette()
    return build_model(output, proto=p / p.sum(axis=1, keepdims=True), basis=room_basis())
