"""Ground-truth meshes and point clouds as one (M, 3) cloud, read with Open3D (imported lazily).

A mesh (``.ply`` with faces, ``.obj``, ``.stl``, ``.off``, ``.gltf``) gives its
vertices; a point cloud (``.ply`` without faces, ``.pcd``, ``.xyz``, ``.xyzn``, ``.pts``) its
points. A file Open3D cannot read, one without points, or one with a NaN / inf point is a
FileFormatError.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import FileFormatError

# not .glb: Open3D 0.20 cannot read back the .glb it writes ("Buffer view ... out of range",
# tests/test_conformance_bench3d.py), so a reading of it is not checked; convert it to .gltf
MESH_SUFFIXES = (".obj", ".stl", ".off", ".gltf")
CLOUD_SUFFIXES = (".pcd", ".xyz", ".xyzn", ".xyzrgb", ".pts")
REFUSED_SUFFIXES = (".glb",)
SUFFIXES = (".ply",) + MESH_SUFFIXES + CLOUD_SUFFIXES + REFUSED_SUFFIXES


def is_cloud_file(path: Path) -> bool:
    return path.is_file() and path.suffix.lower() in SUFFIXES


def read_cloud_file(path: str | Path) -> tuple[np.ndarray, str]:
    """(M, 3) float64 points (the file's unit and frame) and what they are
    (``mesh vertices`` or ``point cloud``)."""
    from .._lazy import open3d

    path = Path(path)
    fix = "pass a mesh or point cloud Open3D reads (.ply, .obj, .pcd, ...)"
    if not path.is_file():
        raise FileFormatError(where=path, expected="a ground-truth mesh or point cloud",
                              found="no such file", fix=fix)
    suffix = path.suffix.lower()
    if suffix in REFUSED_SUFFIXES:
        raise FileFormatError(where=path, expected="a mesh or point cloud whose reading is "
                              "checked (.ply, .obj, .stl, .off, .gltf, .pcd, ...)",
                              found="a .glb file (Open3D cannot read back its own)",
                              fix="convert it to .gltf or .ply")
    if suffix not in SUFFIXES:
        raise FileFormatError(where=path, expected=f"one of {', '.join(SUFFIXES)}",
                              found=f"a {suffix or 'plain'} file", fix=fix)
    if suffix == ".ply" and not path.read_bytes()[:4].startswith(b"ply"):
        raise FileFormatError(where=path, expected="a PLY file", found="no 'ply' header",
                              fix=fix)
    o3d = open3d()
    kind, points = "point cloud", np.zeros((0, 3))
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        if suffix in (".ply",) + MESH_SUFFIXES:
            mesh = o3d.io.read_triangle_mesh(str(path))
            if len(mesh.triangles) > 0:
                kind, points = "mesh vertices", np.asarray(mesh.vertices, dtype=np.float64)
        if kind == "point cloud" and suffix not in MESH_SUFFIXES:
            points = np.asarray(o3d.io.read_point_cloud(str(path)).points, dtype=np.float64)
    if points.shape[0] == 0:
        raise FileFormatError(where=path, expected="a mesh or point cloud with points",
                              found="nothing Open3D could read", fix=fix)
    bad = ~np.all(np.isfinite(points), axis=1)
    if bad.any():
        raise FileFormatError(where=path, expected="finite points",
                              found=f"{int(bad.sum())} of {len(points)} not finite",
                              fix="remove the NaN / inf points from the file")
    return points, kind
