"""``vlrc-eval synth``: a ray-cast street in the KITTI Odometry layout, with every answer known.

Frozen :class:`SynthConfig` -> :func:`run` -> :class:`~vlrc_eval.schema.Result`. The generator
builds a procedural street (or loads a user's mesh), drives camera 0 along it, renders camera 2
(image_2, trainId labels, z-depth) and scans a 64-beam Velodyne at KITTI's calibration, and
writes (see :mod:`vlrc_eval.synth.writer` for the layout): the KITTI sequence, the label
folder, the GT geometry as a prediction dump, the scene mesh (``scene/mesh.ply`` in KITTI's
world frame with ``scene/mesh_labels.npy``) and the small colour model
(:mod:`vlrc_eval.synth.model`). ``OUT/synth.json`` is the result, without timings, so equal
configurations give byte-identical folders.

This package's ``__init__`` is the command (Job, run, result); its parts sit beside it:
``room`` (``--scene room``: the 3D benchmark files) and ``rgbd`` (``--rgbd``: the room as RGB-D
frames, dumps and models).
"""
from __future__ import annotations

import re
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..._checks import check_finite
from ...datasets import kitti
from ...datasets.semantic_kitti import labels_folder
from ...errors import ConfigError, ShapeError
from ...geometry.transforms import invert_se3, is_rotation, matmul_fixed
from ...io.kitti import KittiCalib
from ...io.results import write_result
from ...io.tables import Column
from ...schema import Result
from ..common.progress import progress

MANIFEST = "synth.json"


@dataclass(frozen=True)
class SynthConfig:
    """What decides the generated files.

    frames: number of frames. seed: the layout, the path's turn and the texture.
    width, height: image_2 size in pixels (KITTI 00: 1241 x 376; other sizes resample P).
    sequence: the sequence name (folder and file names). step: metres between frames.
    lidar_azimuth: LiDAR columns per revolution (64 beams each).
    mesh, mesh_labels: a user's mesh and its class-id file instead of the street.
    poses: camera-0 poses (KITTI rows, camera-to-mesh-frame, OpenCV axes) for ``mesh``.
    """

    frames: int = 40
    seed: int = 0
    width: int = 1241
    height: int = 376
    sequence: str = "00"
    step: float = 1.0
    lidar_azimuth: int = 2048
    mesh: str | None = None
    mesh_labels: str | None = None
    poses: str | None = None

    def validate(self) -> None:
        if self.frames < 2:
            raise ConfigError(where="--n-frames", expected="at least 2 frames",
                              found=str(self.frames), fix="pass --n-frames 2 or more")
        for name, value in (("--width", self.width), ("--height", self.height)):
            if not 16 <= value <= 8192:
                raise ConfigError(where=name, expected="16 .. 8192 pixels", found=str(value),
                                  fix="pick a usable image size")
        if not re.fullmatch(r"[A-Za-z0-9_-]+", self.sequence):
            raise ConfigError(where="--sequence", expected="letters, digits, _ or -",
                              found=repr(self.sequence), fix="use a name like 00")
        if not 0.0 < self.step <= 10.0:
            raise ConfigError(where="--step", expected="0 < metres per frame <= 10",
                              found=str(self.step), fix="pass a step such as 1.0")
        if self.lidar_azimuth < 16:
            raise ConfigError(where="--lidar-azimuth", expected="at least 16 columns",
                              found=str(self.lidar_azimuth), fix="use 2048 (default)")
        if self.mesh is None and (self.mesh_labels is not None or self.poses is not None):
            raise ConfigError(where="--mesh-labels/--poses", expected="--mesh FILE with them",
                              found="no --mesh", fix="pass --mesh, or drop these options")


def _user_poses(config: SynthConfig) -> np.ndarray:
    from ...io.trajectories import read_kitti_poses

    poses = read_kitti_poses(config.poses)
    if len(poses) < config.frames:
        raise ShapeError(where=config.poses, expected=f"at least {config.frames} poses "
                         "(--n-frames)", found=f"{len(poses)}",
                         fix=f"pass --n-frames {len(poses)} or fewer, or more poses")
    poses = poses[: config.frames]
    check_finite(poses, "poses", where=str(config.poses),
                 fix="write finite camera-to-world poses")
    if not np.all(is_rotation(poses[:, :3, :3])):
        raise ShapeError(where=config.poses, expected="rotations in the 3x3 blocks",
                         found="non-orthonormal rows", fix="write camera-to-world SE(3) poses")
    return poses


@dataclass(frozen=True)
class SynthJob:
    """Where to generate (``out``, a KITTI root) and what (``config``)."""

    out: Path
    config: SynthConfig = field(default_factory=SynthConfig)


def job_from_options(out, *, frames=40, seed=0, width=1241, height=376, sequence="00", step=1.0,
                     lidar_azimuth=2048, mesh=None, mesh_labels=None, poses=None) -> SynthJob:
    """The Job of ``vlrc-eval synth`` from its options (plain values)."""
    config = SynthConfig(frames=frames, seed=seed, width=width, height=height,
                         sequence=sequence, step=step, lidar_azimuth=lidar_azimuth,
                         mesh=None if mesh is None else str(mesh),
                         mesh_labels=None if mesh_labels is None else str(mesh_labels),
                         poses=None if poses is None else str(poses))
    return SynthJob(out=Path(out), config=config)


def run(job: SynthJob) -> Result:
    """Generate the sequence into ``job.out``; returns the result also written to
    ``out/synth.json``."""
    from ...synth import lidar, model, scene, trajectory, writer
    from ...synth.palette import CITYSCAPES_CLASSES, IGNORE, N_CLASSES
    from ...synth.raycast import Renderer

    config = job.config
    config.validate()
    out = Path(job.out)
    prepare_folder(out, config)
    rng = np.random.default_rng(config.seed)
    inputs: dict = {}
    if config.mesh is None:
        line = trajectory.make_centreline(config.frames, config.step, rng)
        T_map_cam0 = trajectory.camera_path(line, config.frames, config.step, rng)
        mesh = scene.street_scene(line, rng)
        sky_up = (0.0, 0.0, 1.0)
    else:
        mesh = scene.load_mesh(config.mesh, config.mesh_labels,
                               scene.SurfaceTexture.from_seed(config.seed))
        inputs["mesh"] = {"path": str(config.mesh), "sha256": _sha256(config.mesh)}
        if config.mesh_labels is not None:
            inputs["mesh_labels"] = {"path": str(config.mesh_labels),
                                     "sha256": _sha256(config.mesh_labels)}
        if config.poses is not None:
            T_map_cam0 = _user_poses(config)
            inputs["poses"] = {"path": str(config.poses), "sha256": _sha256(config.poses)}
            sky_up = -T_map_cam0[0, :3, 1]  # the first camera's image up
        else:
            line = trajectory.make_centreline(config.frames, config.step, rng)
            T_map_cam0 = trajectory.camera_path(line, config.frames, config.step, rng)
            sky_up = (0.0, 0.0, 1.0)
    P, Tr = writer.kitti_calibration(config.width, config.height)
    calib = KittiCalib(P=P, Tr=Tr, path=kitti.calib_file(out, config.sequence))
    T_cam0_cam2 = invert_se3(calib.T_cam_cam0("P2"))
    T_world_map = invert_se3(T_map_cam0[0])
    T_world_cam0 = matmul_fixed(T_world_map, T_map_cam0)
    T_world_cam0[0] = np.eye(4)  # exactly, not to rounding
    T_world_cam2 = matmul_fixed(T_world_cam0, T_cam0_cam2)
    K2 = calib.K("P2")

    renderer = Renderer(mesh, sky_up=sky_up)
    out_writer = writer.KittiWriter(out, config.sequence)
    pixel_counts = np.zeros(256, dtype=np.int64)
    lidar_counts = np.zeros(256, dtype=np.int64)
    n_points = []
    for i in progress(range(config.frames), "synth", length=config.frames):
        frame = renderer.render(K2, matmul_fixed(T_map_cam0[i], T_cam0_cam2), config.width,
                                config.height)
        sweep = lidar.scan(renderer, matmul_fixed(T_map_cam0[i], Tr), config.lidar_azimuth)
        out_writer.frame(i, frame.rgb, frame.labels, frame.depth, sweep.to_kitti_bin(),
                         sweep.to_semantic_kitti_label())
        pixel_counts += np.bincount(frame.labels.ravel(), minlength=256)
        lidar_counts += np.bincount(sweep.labels, minlength=256)
        n_points.append(len(sweep.points))
    out_writer.sequence(P, Tr, T_world_cam0, T_world_cam2,
                        writer.times_text(config.frames))
    world_mesh = mesh.transformed(T_world_map)
    scene.write_ply(out / "scene" / "mesh.ply", world_mesh)
    writer.write_npy(out / "scene" / "mesh_labels.npy", world_mesh.labels)
    models = model.write_models(out / "models")

    per_class = []
    for k in list(range(N_CLASSES)) + [IGNORE]:
        if pixel_counts[k] or lidar_counts[k]:
            per_class.append({"id": k, "name": CITYSCAPES_CLASSES[k] if k < N_CLASSES
                              else "ignore", "pixels": int(pixel_counts[k]),
                              "lidar_points": int(lidar_counts[k])})
    seq = config.sequence
    def rel(path: Path) -> str:
        return path.relative_to(out).as_posix()

    paths = {"kitti_root": ".", "labels": "labels", "gt_dump": "gt",
             kitti.IMAGE_DIR: rel(kitti.image_file(out, seq, 0).parent),
             kitti.VELODYNE_DIR: rel(kitti.velodyne_file(out, seq, 0).parent),
             "lidar_labels": rel(labels_folder(out, seq)),
             "calib": rel(kitti.calib_file(out, seq)), "poses": rel(kitti.poses_file(out, seq)),
             "mesh": "scene/mesh.ply", "mesh_labels": "scene/mesh_labels.npy",
             **{f"model_{k}": str(p.relative_to(out)) for k, p in models.items()}}
    result = Result(
        command="synth", config=asdict(config), inputs=inputs,
        metrics={"n_frames": config.frames, "n_lidar_points_mean": float(np.mean(n_points)),
                 "n_triangles": int(len(mesh.triangles)),
                 "path_length_m": float(np.linalg.norm(np.diff(T_world_cam0[:, :3, 3], axis=0),
                                                       axis=1).sum())},
        per_class=per_class, stats={"outputs": paths, "complete": True})
    write_result(result, out / MANIFEST)
    return result


FRAME_FILE = re.compile(r"^(\d{6})\.(png|bin|npy|label)$")


def prepare_folder(out: Path, config: SynthConfig) -> None:
    """Make ``out`` ready: a new or empty folder, or one that ``synth`` wrote before (its
    ``synth.json``, complete or not). Frames of an earlier, longer run are removed so the
    folder describes one sequence; anything else in a non-empty folder is refused, so a real
    KITTI root is never written over. Marks the folder as an incomplete synth output until
    :func:`run` finishes."""
    if out.exists() and not out.is_dir():
        raise ConfigError(where=out, expected="a folder for the generated sequence",
                          found="a file", fix="pass a new or empty folder")
    manifest = out / MANIFEST
    if out.is_dir() and any(out.iterdir()):
        if not manifest.is_file():
            raise ConfigError(where=out, expected="a new or empty folder, or an earlier "
                              "'vlrc-eval synth' output (with synth.json)",
                              found="a folder with other files",
                              fix="pass a new folder (synth never writes over other data)")
        seq = config.sequence
        _refuse_other_sequence(out, seq)
        for folder in (kitti.sequences_dir_of(out) / seq, out / "labels" / seq, out / "gt" / seq):
            if not folder.is_dir():
                continue
            for path in folder.rglob("*"):
                m = FRAME_FILE.match(path.name)
                if m and path.is_file() and int(m.group(1)) >= config.frames:
                    path.unlink()
    write_result(Result(command="synth", config=asdict(config), stats={"complete": False}),
                 manifest)


def _refuse_other_sequence(out: Path, seq: str) -> None:
    """One synth root holds one sequence: its ``synth.json`` and ``scene/`` describe that one,
    so writing another sequence there would describe it wrongly (refused, not merged)."""
    from ...errors import InputError
    from ...io.results import read_result

    try:
        previous = read_result(out / MANIFEST).config.get("sequence")
    except InputError:
        previous = None
    others = sorted(p.name for p in kitti.sequences_dir_of(out).glob("*")
                    if p.is_dir() and p.name != seq)
    if previous not in (None, seq) or others:
        held = previous if previous not in (None, seq) else others[0]
        raise ConfigError(where=out, expected=f"a root for sequence {seq} alone (synth.json and "
                          "scene/ describe one generated sequence)",
                          found=f"sequence {held} generated there already",
                          fix=f"pass a new folder for sequence {seq}, or --sequence {held} to "
                          "regenerate that one")


def _sha256(path) -> str:
    import hashlib

    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def read_manifest(out: str | Path) -> Result | None:
    """The ``synth.json`` of a finished generation in ``out``; None when there is none, it is
    unreadable, or the generation did not finish."""
    from ...errors import InputError
    from ...io.results import read_result

    path = Path(out) / MANIFEST
    if not path.is_file():
        return None
    try:
        result = read_result(path)
    except InputError:
        return None
    return result if result.stats.get("complete") else None


def summary_table(result: Result) -> tuple[list[dict], list[Column], str]:
    """One row per class present: pixels and LiDAR points."""
    rows = [{"class": c["name"], "id": c["id"], "pixels": c["pixels"],
             "lidar_points": c["lidar_points"]} for c in result.per_class]
    columns = [Column("id", "id", "int"), Column("class", "class", "str"),
               Column("pixels", "pixels", "int"), Column("lidar_points", "LiDAR points", "int")]
    m = result.metrics
    title = (f"synth: {m['n_frames']} frames, {m['path_length_m']:.1f} m, "
             f"{m['n_lidar_points_mean']:.0f} LiDAR points a scan, {m['n_triangles']} triangles")
    return rows, columns, title
