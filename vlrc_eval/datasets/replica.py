"""Replica renders as NICE-SLAM released them and ConceptGraphs reads them (docs/scannet-seg.md
"Input layouts"):

- ``<root>/<scene>/results/frame%06d.jpg``: colour; ``results/depth%06d.png``: uint16 depth,
  ``scale`` values per metre (6553.5), 0 = none;
- ``<root>/<scene>/traj.txt``: line i the camera-to-world pose of frame i, 16 numbers of the
  4x4 row-major (``T_world_cam``, OpenCV axes; NICE-SLAM's ``Replica.load_poses`` flips y and z
  to its own axes after reading); a line with a non-finite number makes its frame invalid;
- the camera: ``cam_params.json`` (``{"camera": {"w", "h", "fx", "fy", "cx", "cy",
  "scale"}}``, in the scene folder or the root, as the NICE-SLAM download ships it), else
  NICE-SLAM's ``configs/Replica/replica.yaml``: W 1200, H 680, fx = fy = 600, cx 599.5,
  cy 339.5, ``png_depth_scale`` 6553.5. Images of another size are an error (K is known for
  that size only);
- the mesh ``<root>/<scene>_mesh.ply`` (NICE-SLAM's release) and the ground truth the seg3d
  ``replica`` preset scores: ``<gt>/semantic/<scene>.txt`` (one label id a vertex line, the
  mesh's vertex order), optional ``<gt>/instance/<scene>.txt`` (``label * 1000 + k``), with
  ``gt`` = ``<root>/gt/replica`` unless given (the layout ``make-gt`` writes).
"""
from __future__ import annotations

import json
from functools import cached_property
from pathlib import Path

import numpy as np

from ..errors import ConfigError, FileFormatError, ShapeError
from ._frames import check_K, check_pose, fingerprint, frame_ids
from .base import Dataset, DepthFrame, ScenePoints, Sequence

# NICE-SLAM configs/Replica/replica.yaml (cam: H, W, fx, fy, cx, cy, png_depth_scale)
NICE_SLAM_CAMERA = {"w": 1200, "h": 680, "fx": 600.0, "fy": 600.0, "cx": 599.5, "cy": 339.5,
                    "scale": 6553.5}
CAM_PARAMS = "cam_params.json"
TRAJ = "traj.txt"
RESULTS = "results"
BENCHMARK = "replica"  # the seg3d preset of Replica's label ids


def color_path(scene_dir: Path, frame: int) -> Path:
    return Path(scene_dir) / RESULTS / f"frame{int(frame):06d}.jpg"


def depth_path(scene_dir: Path, frame: int) -> Path:
    return Path(scene_dir) / RESULTS / f"depth{int(frame):06d}.png"


def mesh_path(root: Path, scene: str) -> Path:
    return Path(root) / f"{scene}_mesh.ply"


def read_camera(path: Path) -> dict:
    """``cam_params.json``'s camera: w, h (int pixels), fx, fy, cx, cy (pixels), scale (depth
    PNG values per metre); every key is required."""
    try:
        data = json.loads(Path(path).read_text())
        cam = data["camera"]
        out = {k: float(cam[k]) for k in ("w", "h", "fx", "fy", "cx", "cy", "scale")}
    except (ValueError, UnicodeDecodeError):
        raise FileFormatError(where=path, expected="JSON", found="unreadable content",
                              fix="re-download cam_params.json") from None
    except (KeyError, TypeError):
        raise FileFormatError(where=path, expected='{"camera": {"w", "h", "fx", "fy", "cx", '
                              '"cy", "scale"}}', found="other keys",
                              fix="write the camera as NICE-SLAM's cam_params.json") from None
    if not all(np.isfinite(v) and v > 0 for k, v in out.items() if k not in ("cx", "cy")) \
            or out["w"] != int(out["w"]) or out["h"] != int(out["h"]):
        raise FileFormatError(where=path, expected="positive w, h (integers), fx, fy, scale",
                              found=", ".join(f"{k} {v:g}" for k, v in out.items()),
                              fix="write the camera's own values")
    out["w"], out["h"] = int(out["w"]), int(out["h"])
    return out


class ReplicaScene(Sequence):
    """One Replica scene (module docstring). frames(): (N,) int64 ids of
    ``results/frame%06d.jpg``; colour and depth share the camera's size and K."""

    dataset = "replica"

    def __init__(self, folder: Path, root: Path, gt: Path):
        self.folder = Path(folder)
        self.name = self.folder.name
        self.root = Path(root)
        self.gt = Path(gt)

    @cached_property
    def camera(self) -> dict:
        """The camera (``read_camera``'s keys) and ``source``: the file, or NICE-SLAM's
        config."""
        for p in (self.folder / CAM_PARAMS, self.root / CAM_PARAMS):
            if p.is_file():
                return {**read_camera(p), "source": str(p)}
        return {**NICE_SLAM_CAMERA, "source": "NICE-SLAM configs/Replica/replica.yaml"}

    @cached_property
    def K(self) -> np.ndarray:
        c = self.camera
        return check_K(np.array([[c["fx"], 0.0, c["cx"]], [0.0, c["fy"], c["cy"]],
                                 [0.0, 0.0, 1.0]]), c["source"], "state the camera's K")

    @cached_property
    def _frames(self) -> np.ndarray:
        ids = frame_ids(self.folder / RESULTS, r"^frame(\d{6})\.jpg$", "colour frames "
                        "results/frame%06d.jpg", "pass a Replica scene as NICE-SLAM renders it")
        missing = [int(i) for i in ids if not depth_path(self.folder, i).is_file()]
        if missing:
            raise FileFormatError(where=depth_path(self.folder, missing[0]),
                                  expected="a depth image for every colour frame",
                                  found=f"no such file ({len(missing)} of {len(ids)} colour "
                                  "frames have none)", fix="keep each frame's depth%06d.png")
        return ids

    def frames(self) -> np.ndarray:
        return self._frames.copy()

    @property
    def image_hw(self) -> tuple[int, int]:
        return (self.camera["h"], self.camera["w"])

    def _check_size(self, path: Path, hw: tuple[int, int], what: str) -> None:
        if hw != self.image_hw:
            raise ShapeError(where=path, expected=f"a {self.image_hw[1]}x{self.image_hw[0]} "
                             f"{what} (the camera of {self.camera['source']})",
                             found=f"{hw[1]}x{hw[0]}", fix=f"give this size's camera in "
                             f"{CAM_PARAMS} beside the scene")

    def image_path(self, frame: int) -> Path:
        from ..io.images import image_hw

        path = color_path(self.folder, frame)
        if not path.is_file():
            raise FileFormatError(where=path, expected="the frame's colour image",
                                  found="no such file", fix=f"use a frame of {self.name}")
        self._check_size(path, image_hw(path), "colour image")
        return path

    @cached_property
    def _poses(self) -> np.ndarray:
        from ..io.numeric_rows import read_rows_with_lines

        path = self.folder / TRAJ
        rows, lines = read_rows_with_lines(path, "camera-to-world poses (16 numbers a line)",
                                           (16,))
        top = int(self._frames[-1])
        if len(rows) <= top:
            raise FileFormatError(where=path, expected=f"a pose line for every frame (frame "
                                  f"{top} needs {top + 1} lines)", found=f"{len(rows)} lines",
                                  fix="use the scene's own traj.txt")
        return np.stack([check_pose(rows[i].reshape(4, 4), f"{path}:{lines[i]}")
                         for i in self._frames])

    def gt_poses(self) -> np.ndarray:
        """(N, 4, 4) float64 ``T_world_cam``; NaN for a frame whose line is not finite."""
        return self._poses.copy()

    @property
    def invalid_pose_frames(self) -> np.ndarray:
        """(M,) int64 the frame ids whose pose line holds a non-finite number (left out)."""
        return self._frames[np.isnan(self._poses).any(axis=(1, 2))]

    def gt_intrinsics(self, frame: int) -> np.ndarray:  # noqa: ARG002 - one camera
        return self.K.copy()

    def gt_depth(self, frame: int) -> DepthFrame:
        """uint16 / scale metres (0 = none) on the camera's grid, with its K."""
        from ..io.depth_files import read_depth

        path = depth_path(self.folder, frame)
        depth = read_depth(path, png_scale=self.camera["scale"])
        self._check_size(path, depth.shape, "depth image")
        return DepthFrame(depth=depth, K=self.K.copy())

    def scene_points(self) -> ScenePoints:
        from ..io.scannet3d import read_ids
        from ..io.scannet_scene import read_ply_vertices

        sem = self.gt / "semantic" / f"{self.name}.txt"
        if not sem.is_file():
            raise FileFormatError(where=sem, expected="the scene's ground-truth label ids (one "
                                  "a vertex line)", found="no such file",
                                  fix="pass the folder of semantic/<scene>.txt (gt=) or score "
                                  "geometry only")
        v = read_ply_vertices(mesh_path(self.root, self.name))
        xyz = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
        labels = read_ids(sem)
        inst_path = self.gt / "instance" / f"{self.name}.txt"
        instances = read_ids(inst_path) if inst_path.is_file() else None
        for path, ids in ((sem, labels), (inst_path, instances)):
            if ids is not None and len(ids) != len(xyz):
                raise ShapeError(where=path, expected=f"one id per vertex of "
                                 f"{mesh_path(self.root, self.name).name} ({len(xyz)})",
                                 found=f"{len(ids)} lines", fix="use the ground truth of this "
                                 "mesh")
        return ScenePoints(xyz=xyz, labels=np.asarray(labels, np.int64),
                           instances=None if instances is None else np.asarray(instances,
                                                                               np.int64))

    def files(self) -> list[Path | None]:
        ends = [int(self._frames[0]), int(self._frames[-1])]
        cam = self.camera["source"]
        return ([self.folder / TRAJ, Path(cam) if cam.endswith(CAM_PARAMS) else None]
                + [f(self.folder, i) for i in ends for f in (color_path, depth_path)]
                + [mesh_path(self.root, self.name), self.gt / "semantic" / f"{self.name}.txt",
                   self.gt / "instance" / f"{self.name}.txt"])


class ReplicaDataset(Dataset):
    """A folder of Replica scenes (``<scene>/traj.txt`` + ``<scene>/results/``).

    benchmark: the seg3d preset of the ground truth (``replica``). gt: the folder of
    ``semantic/<scene>.txt`` (default ``<root>/gt/replica``).
    """

    name = "replica"

    def __init__(self, root: str | Path, benchmark="replica", gt: str | Path | None = None):
        self.root = Path(root)
        name = getattr(benchmark, "name", benchmark)
        if name != BENCHMARK:
            raise ConfigError(where="--benchmark", expected=f"{BENCHMARK} for Replica scenes",
                              found=repr(name), fix="pick the replica preset "
                              "(protocols/seg3d.toml)")
        self.benchmark = BENCHMARK
        self.gt = Path(gt) if gt is not None else self.root / "gt" / BENCHMARK
        if not self.root.is_dir():
            raise FileFormatError(where=self.root, expected="a folder of Replica scenes",
                                  found="no such folder", fix="pass NICE-SLAM's Replica folder")

    def sequences(self) -> list[str]:
        from ..io.depth_sources import sort_key

        found = [p.name for p in self.root.iterdir()
                 if (p / TRAJ).is_file() and (p / RESULTS).is_dir()]
        if not found:
            raise FileFormatError(where=self.root, expected="Replica scene folders "
                                  "(<scene>/traj.txt and <scene>/results/)", found="none",
                                  fix="pass NICE-SLAM's Replica folder")
        return sorted(found, key=sort_key)

    def sequence(self, name: str) -> ReplicaScene:
        folder = self.root / str(name)
        if not (folder / TRAJ).is_file():
            raise FileFormatError(where=self.root, expected=f"a scene folder {name}/{TRAJ}",
                                  found="no such file", fix="check the scene list")
        return ReplicaScene(folder, self.root, self.gt)

    def fingerprint(self, sequences: list[str]) -> str:
        return fingerprint([(s, self.sequence(s).files()) for s in sequences])
