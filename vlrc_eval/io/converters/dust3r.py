"""DUSt3R / MASt3R global alignment: the arrays of the aligned scene, saved as one ``.npz``
(or a folder of ``<name>.npy``) under the names of the aligner's own attributes and getters.

Neither project writes a file of its own (their demos export a GLB), so the layout is the
aligner's state, named as in its code (docs/convert.md):
- poses: ``cams2world`` | ``cam2w`` | ``im_poses`` (N, 4, 4): ``scene.get_im_poses()``
  (DUSt3R ``PointCloudOptimizer``) or ``scene.cam2w`` (MASt3R ``SparseGA``), camera-to-world.
- intrinsics: ``intrinsics`` (N, 3, 3) (``scene.get_intrinsics()`` / ``scene.intrinsics``), or
  ``focals`` (N,) / (N, 1) (``scene.get_focals()``) with ``pp`` | ``principal_points`` (N, 2)
  (``scene.get_principal_points()``); without them the aligner's default, (W/2, H/2).
- depth: ``depthmaps`` | ``depths`` (N, H, W) (``scene.get_depthmaps()``), or (N, H*W) (MASt3R
  ``get_dense_pts3d`` returns flattened maps) with the grid from ``imgs`` (N, H, W, 3) or
  ``true_shape`` (N, 2) = (H, W).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...errors import FileFormatError, ShapeError
from .common import (ArrayStore, Converted, as_float, as_intrinsics, as_poses, depth_stack,
                     frame_indices, strip_batch)

DESCRIPTION = "DUSt3R / MASt3R global-alignment arrays (cams2world, focals or intrinsics, depthmaps)"
DEFAULT_RECIPE = "dust3r-512"
POSE_KEYS = ("cams2world", "cam2w", "im_poses", "poses")
DEPTH_KEYS = ("depthmaps", "depths", "depth")


def _grid_shape(store: ArrayStore) -> tuple[int, int] | None:
    if store.has("imgs"):
        imgs = strip_batch(store.load("imgs"), 4)
        return int(imgs.shape[1]), int(imgs.shape[2])
    if store.has("true_shape"):
        shapes = np.asarray(store.load("true_shape")).reshape(-1, 2)
        if len(np.unique(shapes, axis=0)) != 1:
            raise ShapeError(where=store.where("true_shape"), expected="one image size",
                             found=f"{len(np.unique(shapes, axis=0))} sizes",
                             fix="convert images of one size together")
        return int(shapes[0, 0]), int(shapes[0, 1])
    return None


def read(src: Path, frame_start: int = 0, frame_step: int = 1, **_) -> Converted:
    store = ArrayStore(Path(src), "an .npz (or folder of .npy) of the aligned scene's arrays")
    pose_key, depth_key = store.first(*POSE_KEYS), store.first(*DEPTH_KEYS)
    has_k = store.has("intrinsics") or store.has("focals")
    if pose_key is None or depth_key is None or not has_k:
        lacking = [what for what, ok in (("cams2world", pose_key), ("depthmaps", depth_key),
                                         ("focals or intrinsics", has_k)) if not ok]
        raise FileFormatError(where=src, expected="the aligned scene's cams2world, focals (or "
                              "intrinsics) and depthmaps", found=f"no {', '.join(lacking)} "
                              f"(keys: {', '.join(store.keys[:8]) or 'none'})",
                              fix="np.savez(path, cams2world=scene.get_im_poses(), "
                              "focals=scene.get_focals(), pp=scene.get_principal_points(), "
                              "depthmaps=scene.get_depthmaps()) (docs/convert.md)")
    raw = strip_batch(store.load(depth_key), 3)
    if raw.ndim == 2:  # flattened (N, H*W)
        shape = _grid_shape(store)
        if shape is None or shape[0] * shape[1] != raw.shape[1]:
            raise ShapeError(where=store.where(depth_key), expected="depth maps (N, H, W), or "
                             "flattened (N, H*W) with 'imgs' or 'true_shape' giving H, W",
                             found=f"shape {tuple(raw.shape)}" + (f" and a {shape[0]}x"
                             f"{shape[1]} grid" if shape else " and no grid size"),
                             fix="save the maps reshaped to (H, W), or save 'true_shape'")
        raw = raw.reshape(raw.shape[0], *shape)
    depth = depth_stack(raw, store.where(depth_key))
    n, H, W = depth.shape
    poses = as_poses(store.load(pose_key), store.where(pose_key), n)
    notes = [f"'{pose_key}' read as camera-to-world"]
    if store.has("intrinsics"):
        K = as_intrinsics(store.load("intrinsics"), store.where("intrinsics"), n)
    else:
        focals = as_float(store.load("focals"), "focals", store.where("focals")).reshape(-1)
        if focals.size == 1:
            focals = np.repeat(focals, n)
        if focals.size != n:
            raise ShapeError(where=store.where("focals"), expected=f"{n} focal lengths",
                             found=f"{focals.size}", fix="save scene.get_focals()")
        pp_key = store.first("pp", "principal_points")
        if pp_key is not None:
            pp = as_float(store.load(pp_key), "principal points", store.where(pp_key))
            if pp.size % 2:
                raise ShapeError(where=store.where(pp_key), expected=f"({n}, 2) principal "
                                 "points", found=f"{pp.size} values", fix="save "
                                 "scene.get_principal_points()")
            pp = pp.reshape(-1, 2)
            if len(pp) == 1:
                pp = np.repeat(pp, n, axis=0)
            if len(pp) != n:
                raise ShapeError(where=store.where(pp_key), expected=f"({n}, 2) principal "
                                 "points", found=f"{len(pp)}", fix="save "
                                 "scene.get_principal_points()")
        else:
            pp = np.tile([W / 2.0, H / 2.0], (n, 1))
            notes.append("no principal points saved: the aligner's default (W/2, H/2)")
        K = np.zeros((n, 3, 3))
        K[:, 0, 0] = K[:, 1, 1] = focals
        K[:, :2, 2] = pp
        K[:, 2, 2] = 1.0
        K = as_intrinsics(K, store.where("focals"), n)
    return Converted(n=n, depth=lambda i: np.asarray(depth[i], dtype=np.float32),
                     grid_size=(int(W), int(H)), poses=poses, intrinsics=K,
                     frames=frame_indices(n, frame_start, frame_step), recipe=DEFAULT_RECIPE,
                     notes=notes)
