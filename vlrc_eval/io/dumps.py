"""Prediction dumps (docs/design.md section 2): what a model under test writes.

One sequence is ``PRED/<seq>.npz`` or a folder ``PRED/<seq>/``::

    npz:    depth (N, H, W) float; poses (N, 4, 4) T_world_cam; intrinsics (3, 3) | (N, 3, 3);
            optional frames (N,) int
    folder: depth/<frame:06d>.npy|.npz|.png; poses.txt (KITTI rows) | poses.npy;
            intrinsics.txt (fx fy cx cy a line, or 9 values a line) | intrinsics.npy;
            optional frames.txt; optional meta.json

Depth is read one frame at a time (npz members and .npy files are memory-mapped), so a long
sequence never has to fit in memory. Only what a command asks for is read and checked: a
depth-only dump is fine for ``depth``.

Every command reads a dump through :class:`PredictionDump` (``depth``, ``pose``,
``intrinsics``, ``kitti-seg``, ``consistency``, ``query``, ``check``): one reading of its
frames, its ``meta.json`` crop/resize (:meth:`PredictionDump.grid_map`) and its PNG depth
scale (``depth_scale``; a PNG depth map without a stated scale is an error, never 256).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from .._checks import check_finite
from ..errors import FileFormatError, ShapeError
from ..geometry.pinhole import GridMap
from ..geometry.transforms import poses_from_3x4
from .depth_files import DEPTH_SUFFIXES, read_depth
from .images import png_size
from .npz_members import load_member, load_npy, npz_keys
from .numeric_rows import as_K_stack, read_K_text, read_kitti_poses, read_numeric_rows

META_KEYS = {"crop", "resize", "depth_scale"}


def list_sequences(root: str | Path) -> dict[str, Path]:
    """Sequence name -> dump path (``.npz`` file or folder) under ``root``.

    ``root`` may itself be one sequence's npz or folder (name = its stem); ``PRED/<seq>``
    names ``PRED/<seq>.npz`` when no such folder exists.
    """
    root = resolve_dump_path(Path(root))
    if not root.exists():
        raise FileFormatError(where=root, expected="a prediction dump (folder or .npz)",
                              found="no such path", fix="check the --pred path")
    if root.is_file():
        return {root.stem: root}
    if is_sequence_folder(root):
        return {root.name: root}
    out = {}
    for child in sorted(root.iterdir()):
        if child.suffix == ".npz" and child.is_file():
            out[child.stem] = child
        elif child.is_dir() and is_sequence_folder(child):
            out[child.name] = child
    if not out:
        raise FileFormatError(where=root, expected="<seq>.npz files or <seq>/ folders with "
                              "depth/, poses and intrinsics", found="none",
                              fix="write the dump as in docs/design.md section 2")
    return out


def resolve_dump_path(path: Path) -> Path:
    """``PRED/<seq>`` names the dump ``PRED/<seq>.npz`` when no such folder exists (a sequence
    is either, docs/design.md section 2); any other path is returned as given."""
    path = Path(path)
    if not path.exists() and path.suffix != ".npz":
        npz = path.with_name(path.name + ".npz")
        if npz.is_file():
            return npz
    return path


def is_dump_member(path: Path) -> bool:
    """True when ``path`` is a dump folder's own poses file (``poses.txt`` / ``poses.npy``
    inside a sequence's dump folder): it describes the dump's camera, as the folder does."""
    path = Path(path)
    return path.name in ("poses.txt", "poses.npy") and is_sequence_folder(path.parent)


def is_sequence_folder(path: Path) -> bool:
    """True when ``path`` is one sequence's dump folder (depth/, poses or intrinsics)."""
    return (path / "depth").is_dir() or any(
        (path / name).is_file() for name in ("poses.txt", "poses.npy", "intrinsics.txt",
                                             "intrinsics.npy"))


def _check_meta_values(meta: dict, where: Path) -> None:
    """FileFormatError unless crop is 4 finite numbers with w, h > 0, resize 2 positive
    numbers and depth_scale a positive number."""
    fix = 'write {"crop": [x0, y0, w, h], "resize": [W, H]} (docs/design.md section 2)'
    for key, count in (("crop", 4), ("resize", 2)):
        if key not in meta:
            continue
        value = meta[key]
        ok = isinstance(value, list) and len(value) == count and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)
            for v in value)
        if ok and not all(v > 0 for v in value[count - 2:]):
            ok = False
        if not ok:
            raise FileFormatError(where=where, expected=f"'{key}' as {count} finite numbers "
                                  "(the last two positive)", found=repr(value)[:60], fix=fix)
    scale = meta.get("depth_scale", 1.0)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not scale > 0 \
            or not np.isfinite(scale):
        raise FileFormatError(where=where, expected="'depth_scale' a positive number",
                              found=repr(scale)[:60], fix="write the PNG value per metre")


@dataclass
class PredictionDump:
    """One sequence of predictions.

    path: the ``.npz`` file or the sequence folder.
    name: the sequence name.
    members: the npz's member names (empty for a folder).
    png_scale: PNG value per metre given by the caller (``depth --pred-png-scale``) for a
    folder whose meta.json states none; None: only the dump's own ``depth_scale`` counts.
    """

    path: Path
    name: str
    members: list = field(default_factory=list, repr=False)
    png_scale: float | None = None

    @classmethod
    def open(cls, path: str | Path, name: str | None = None,
             png_scale: float | None = None) -> "PredictionDump":
        path = resolve_dump_path(Path(path))
        if not path.exists():
            raise FileFormatError(where=path, expected="a prediction dump", found="no such path",
                                  fix="check the --pred path")
        keys = npz_keys(path) if path.is_file() else []
        if path.is_file() and not keys:
            raise FileFormatError(where=path, expected="an .npz with depth, poses, intrinsics",
                                  found="no arrays",
                                  fix="write the dump as in docs/design.md section 2")
        return cls(path=path, name=name or path.stem, members=keys, png_scale=png_scale)

    @property
    def is_npz(self) -> bool:
        return self.path.is_file()

    @property
    def has_depth(self) -> bool:
        """Whether the dump holds depth (an npz member ``depth`` or a ``depth/`` folder)."""
        return "depth" in self.members if self.is_npz else (self.path / "depth").is_dir()

    # --- frames ------------------------------------------------------------------------
    @cached_property
    def _depth_files(self) -> dict[int, Path]:
        folder = self.path / "depth"
        if not folder.is_dir():
            return {}
        files = {}
        for f in sorted(folder.iterdir()):
            if f.suffix.lower() in DEPTH_SUFFIXES and f.stem.isdigit():
                files[int(f.stem)] = f
        return files

    @cached_property
    def frames(self) -> np.ndarray:
        """(N,) int64 dataset frame index of each entry."""
        if self.is_npz:
            if "frames" in self.members:
                frames = np.asarray(load_member(self.path, "frames"))
            else:
                frames = np.arange(self.n_frames_from_arrays(), dtype=np.int64)
        elif (self.path / "frames.txt").is_file():
            frames = read_numeric_rows(self.path / "frames.txt", "frame indices", (1,))[:, 0]
        elif self._depth_files:
            frames = np.array(sorted(self._depth_files), dtype=np.int64)
        else:
            frames = np.arange(self.n_frames_from_arrays(), dtype=np.int64)
        frames = np.asarray(frames)
        if frames.ndim != 1 or (frames.size and (frames.dtype.kind == "f" and not np.all(
                np.isfinite(frames) & (frames == np.round(frames))))):
            raise ShapeError(where=self.path, expected="frames as (N,) integers",
                             found=f"shape {frames.shape}, dtype {frames.dtype}",
                             fix="write integer dataset frame indices")
        frames = frames.astype(np.int64)
        if len(np.unique(frames)) != len(frames):
            raise ShapeError(where=self.path, expected="distinct frame indices",
                             found="repeated indices", fix="write each frame once")
        return frames

    def n_frames_from_arrays(self) -> int:
        for key in ("depth", "poses"):
            if self.is_npz and key in self.members:
                return int(load_member(self.path, key).shape[0])
        if not self.is_npz and ((self.path / "poses.txt").is_file()
                                or (self.path / "poses.npy").is_file()):
            return int(self.poses.shape[0])
        raise FileFormatError(where=self.path, expected="depth or poses to count the frames",
                              found="neither",
                              fix="write depth and poses as in docs/design.md section 2")

    def __len__(self) -> int:
        return len(self.frames)

    def index_of(self, frame: int) -> int:
        """Entry index of dataset frame ``frame``; FileFormatError when the dump lacks it."""
        lookup = self._frame_lookup
        if frame not in lookup:
            raise FileFormatError(where=self.path, expected=f"a prediction for frame {frame}",
                                  found=f"{len(lookup)} frames "
                                  f"({self.frames.min() if len(lookup) else '-'}.."
                                  f"{self.frames.max() if len(lookup) else '-'})",
                                  fix="dump every frame the evaluation needs, or restrict "
                                  "--frames")
        return lookup[frame]

    @cached_property
    def _frame_lookup(self) -> dict[int, int]:
        return {int(f): i for i, f in enumerate(self.frames)}

    # --- depth -------------------------------------------------------------------------
    @cached_property
    def _depth_stack(self) -> np.ndarray | None:
        if not self.is_npz:
            return None
        if "depth" not in self.members:
            raise FileFormatError(where=self.path, expected="a 'depth' array (N, H, W)",
                                  found=f"keys {self.members}", fix="add the depth maps")
        stack = load_member(self.path, "depth")
        if stack.dtype.kind not in "fiu":
            raise ShapeError(where=self.path, expected="numeric depth (float32)",
                             found=f"dtype {stack.dtype}", fix="save depth as float32 metres")
        if stack.ndim != 3:
            raise ShapeError(where=self.path, expected="depth of shape (N, H, W)",
                             found=f"shape {tuple(stack.shape)}", fix="stack one map per frame")
        return stack

    @cached_property
    def meta(self) -> dict:
        """meta.json of a folder dump (crop, resize, depth_scale); {} when absent."""
        if self.is_npz:
            if "meta" in self.members:
                raw = load_member(self.path, "meta")
                return self._parse_meta(str(np.asarray(raw).reshape(-1)[0]) if raw.size else "{}",
                                        self.path)
            return {}
        path = self.path / "meta.json"
        if not path.is_file():
            return {}
        return self._parse_meta(path.read_text(encoding="utf-8", errors="replace"), path)

    @staticmethod
    def _parse_meta(text: str, where: Path) -> dict:
        try:
            meta = json.loads(text)
        except json.JSONDecodeError:
            raise FileFormatError(where=where, expected="JSON", found="invalid JSON",
                                  fix='write {"crop": [x0, y0, w, h], "resize": [W, H]}') from None
        if not isinstance(meta, dict) or set(meta) - META_KEYS:
            raise FileFormatError(where=where, expected=f"only keys {sorted(META_KEYS)}",
                                  found=f"{sorted(meta) if isinstance(meta, dict) else meta!r}",
                                  fix="remove the unknown keys")
        _check_meta_values(meta, where)
        return meta

    def depth(self, i: int) -> np.ndarray:
        """Entry ``i``'s depth: (H, W) float32, metres (the dump's unit), z-depth, camera i."""
        if self.is_npz:
            stack = self._depth_stack
            if not 0 <= i < stack.shape[0]:
                raise FileFormatError(where=self.path, expected=f"depth entry {i}",
                                      found=f"{stack.shape[0]} entries",
                                      fix="dump one depth map per frame")
            return np.asarray(stack[i], dtype=np.float32)
        frame = int(self.frames[i])
        files = self._depth_files
        if frame not in files:
            raise FileFormatError(where=self.path / "depth", expected=f"{frame:06d}.npy",
                                  found="no such file", fix="dump every frame's depth")
        return read_depth(files[frame], png_scale=self.depth_png_scale,
                          scale_fix=f"state it in {self.path / 'meta.json'} as "
                          '{"depth_scale": S} (PNG value per metre, KITTI 256), or save depth '
                          "as float32 .npy")

    @cached_property
    def depth_png_scale(self) -> float | None:
        """PNG value per metre of the dump's PNG depth: meta.json ``depth_scale``, else the
        caller's ``png_scale``; None when neither says (reading a PNG is then an error).
        A caller's scale that contradicts the dump's is a FileFormatError."""
        stated = self.meta.get("depth_scale")
        if stated is not None and self.png_scale is not None and \
                float(stated) != float(self.png_scale):
            raise FileFormatError(where=self.path / "meta.json", expected=f"the depth scale "
                                  f"given ({self.png_scale:g})", found=f"depth_scale {stated:g}",
                                  fix="drop --pred-png-scale: the dump states its scale")
        return float(stated) if stated is not None else self.png_scale

    def fingerprint(self) -> str:
        """sha256 of the frame list, poses, intrinsics, meta.json and the first and last depth
        maps (what is present): cheap, the same in every shard (io/fingerprints.py)."""
        import hashlib

        from .fingerprints import hash_array

        h = hashlib.sha256()
        hash_array(h, np.asarray(self.frames))
        for name in ("poses", "intrinsics"):
            try:
                hash_array(h, getattr(self, name))
            except (FileFormatError, ShapeError):
                h.update(f"no {name}\0".encode())
        h.update(json.dumps(self.meta, sort_keys=True).encode())
        if self.has_depth and len(self):
            for i in sorted({0, len(self) - 1}):
                hash_array(h, self.depth(i))
        return h.hexdigest()

    def grid_map(self, image_hw) -> GridMap:
        """Image pixels -> depth-grid pixels (docs/design.md section 2): the meta.json crop
        ``[x0, y0, w, h]`` of the image (the whole image without one) resized to the depth
        grid. image_hw: (H, W) of the image the dump was computed from (the RGB image; for
        ``depth`` the GT map, which is at the image's size).

        FileFormatError when meta.json's ``resize`` is not the depth grid, or its crop does
        not overlap the image.
        """
        meta = self.meta
        hd, wd = self.depth_shape
        where = self.path if self.is_npz else self.path / "meta.json"
        if "resize" in meta and tuple(meta["resize"]) != (wd, hd):
            raise FileFormatError(where=where, expected=f"meta resize equal to the depth grid "
                                  f"[{wd}, {hd}]", found=f"{meta['resize']}",
                                  fix="store depth at the resized grid, or fix meta.json")
        crop = meta.get("crop")
        H, W = int(image_hw[0]), int(image_hw[1])
        if crop is not None and (crop[0] >= W or crop[1] >= H or crop[0] + crop[2] <= 0
                                 or crop[1] + crop[3] <= 0):
            raise FileFormatError(where=where, expected=f"a crop overlapping the {W}x{H} "
                                  "image", found=f"crop {crop}",
                                  fix="write the crop in pixels of the original image")
        return GridMap.between((H, W), (hd, wd), crop)

    def checked_depth(self, i: int) -> np.ndarray:
        """:meth:`depth`, and a ShapeError when the map is not on the dump's depth grid
        (:attr:`depth_shape`, entry 0's): one K and one meta.json describe one grid."""
        depth = self.depth(i)
        if depth.shape != self.depth_shape:
            where = self.path if self.is_npz else self._depth_files.get(int(self.frames[i]))
            raise ShapeError(where=where, expected=f"the dump's depth grid "
                             f"{self.depth_shape[1]}x{self.depth_shape[0]} (entry 0's)",
                             found=f"{depth.shape[1]}x{depth.shape[0]}",
                             fix="write every depth map of a sequence on one grid")
        return depth

    @cached_property
    def depth_shape(self) -> tuple[int, int]:
        """(H, W) of the depth grid."""
        if self.is_npz:
            return tuple(int(x) for x in self._depth_stack.shape[1:])
        first = self._depth_files.get(int(self.frames[0])) if len(self.frames) else None
        size = png_size(first) if first is not None and first.suffix.lower() == ".png" else None
        if size is not None:  # the grid of a PNG is known without its depth scale
            return int(size[1]), int(size[0])
        return tuple(self.depth(0).shape)

    # --- the model's own point map (optional) ----------------------------------------
    @property
    def has_world_points(self) -> bool:
        """Whether the dump holds a world point map: npz member ``world_points`` or a folder's
        ``world_points.npy`` (N, H, W, 3), world frame of the poses (VGGT's point head)."""
        if self.is_npz:
            return "world_points" in self.members
        return (self.path / "world_points.npy").is_file()

    @cached_property
    def _world_points(self) -> np.ndarray:
        found = self._array("world_points", "(N, H, W, 3)", "add the point map")
        if found is None:
            raise FileFormatError(where=self.path / "world_points.npy", expected="a (N, H, W, "
                                  "3) point map", found="no such file", fix="write it, or "
                                  "let depth, K and poses make the points")
        points, where = found
        if points.ndim != 4 or points.shape[-1] != 3 or points.dtype.kind != "f":
            raise ShapeError(where=where, expected="world_points of shape (N, H, W, 3), float",
                             found=f"shape {tuple(points.shape)}, dtype {points.dtype}",
                             fix="write one (H, W, 3) map per frame")
        return points

    def world_points(self, i: int) -> np.ndarray:
        """Entry ``i``'s point map: (H, W, 3) float64, the world frame of :attr:`poses`, the
        dump's unit (memory-mapped until read)."""
        points = self._world_points
        if not 0 <= i < points.shape[0]:
            raise FileFormatError(where=self.path, expected=f"world_points entry {i}",
                                  found=f"{points.shape[0]} entries",
                                  fix="write one point map per frame")
        return np.asarray(points[i], dtype=np.float64)

    # --- poses and intrinsics ---------------------------------------------------------
    def _array(self, key: str, shape: str, fix: str) -> tuple[np.ndarray, Path] | None:
        """``key`` from the npz, or from ``<key>.npy`` in a folder; None when the folder has
        no such .npy (the caller then tries the text form)."""
        if self.is_npz:
            if key not in self.members:
                raise FileFormatError(where=self.path, expected=f"a '{key}' array {shape}",
                                      found=f"keys {self.members}", fix=fix)
            return np.asarray(load_member(self.path, key)), self.path
        where = self.path / f"{key}.npy"
        if not where.is_file():
            return None
        return load_npy(where, f"a .npy {shape} array"), where

    @cached_property
    def poses(self) -> np.ndarray:
        """T_world_cam: (N, 4, 4) float64, camera-to-world, OpenCV axes."""
        found = self._array("poses", "(N, 4, 4)", "add camera-to-world poses")
        if found is not None:
            poses, where = found
        elif (self.path / "poses.txt").is_file():
            where = self.path / "poses.txt"
            poses = read_kitti_poses(where)
        else:
            raise FileFormatError(where=self.path, expected="poses.txt or poses.npy",
                                  found="neither", fix="write camera-to-world poses")
        if poses.ndim == 3 and poses.shape[1:] == (3, 4):
            poses = poses_from_3x4(poses)
        if poses.ndim != 3 or poses.shape[1:] != (4, 4):
            raise ShapeError(where=where, expected="poses of shape (N, 4, 4)",
                             found=f"shape {tuple(poses.shape)}", fix="write one 4x4 per frame")
        poses = np.asarray(poses, dtype=np.float64)
        check_finite(poses, "poses", where=str(where), fix="write finite camera-to-world poses")
        return poses

    def check_counts(self) -> None:
        """ShapeError unless the poses (and an npz's depth stack) hold one entry per frame."""
        n = len(self)
        counts = {"poses": self.poses.shape[0]}
        if self.is_npz:
            counts["depth maps"] = self._depth_stack.shape[0]
        for what, count in counts.items():
            if count != n:
                where = self.path if self.is_npz else next(
                    (p for p in (self.path / "poses.npy", self.path / "poses.txt")
                     if p.is_file()), self.path)
                raise ShapeError(where=where, expected=f"{n} {what}, one per frame of the "
                                 "dump", found=f"{count}", fix="write one depth map and one "
                                 "pose per frame")

    @cached_property
    def intrinsics(self) -> np.ndarray:
        """K: (N, 3, 3) float64, pixels of the depth grid (one per entry, repeated if shared)."""
        found = self._array("intrinsics", "(3, 3)", "add K in pixels")
        if found is not None:
            K, where = found
        elif (self.path / "intrinsics.txt").is_file():
            where = self.path / "intrinsics.txt"
            K = read_K_text(where, "intrinsics (fx fy cx cy, or 9 values)")
        else:
            raise FileFormatError(where=self.path, expected="intrinsics.txt or intrinsics.npy",
                                  found="neither", fix="write K in pixels")
        K = as_K_stack(K, where)
        n = len(self)
        if K.shape[0] == 1 and n != 1:
            K = np.repeat(K, n, axis=0)
        if K.shape[0] != n:
            raise ShapeError(where=where, expected=f"{n} intrinsics (one per frame) or one",
                             found=f"{K.shape[0]}", fix="write one K, or one per frame")
        return K


def path_fingerprint(path: str | Path) -> str:
    """Fingerprint (io/fingerprints.py) of one sequence's input path: a dump (file or folder)
    by :meth:`PredictionDump.fingerprint`, another file by its content, another folder by the
    files directly inside it (Sintel .cam files, calib.txt, ...)."""
    from .fingerprints import files_fingerprint

    path = Path(path)
    if path.is_dir() and is_sequence_folder(path) or (path.suffix == ".npz" and path.is_file()):
        return PredictionDump.open(path).fingerprint()
    if path.is_dir():
        return files_fingerprint(sorted(p for p in path.iterdir() if p.is_file()))
    return files_fingerprint([path])
