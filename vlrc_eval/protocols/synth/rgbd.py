"""``vlrc-eval synth OUT --scene room --rgbd scannet [--rgbd replica]``: the synthetic room as an
RGB-D scan in the ScanNet and Replica layouts, with predicted dumps of known errors and a
colour model (docs/scannet-seg.md "Synthetic room"). Written under ``OUT/rgbd/``, beside (and
without changing a byte of) what ``--scene room`` writes without ``--rgbd``:

- ``scannet/<scene>/``: the mesh (``_vh_clean_2.ply`` with faces, ``.labels.ply``, segments,
  aggregation: seg3d's readers read it) and the SensReader export (``color/<i>.jpg`` at the
  colour camera's size, ``depth/<i>.png`` uint16 mm at the depth camera's, ``pose/<i>.txt``
  with ``-inf`` for every frame ``i % 10 == 3``, ``intrinsic/intrinsic_{color,depth}.txt``);
  ``scannet/scannetv2-labels.combined.tsv``;
- ``dumps/<variant>/<scene>.npz`` (docs/design.md section 2; ``room<k>.npz`` for the Replica
  rooms, on the Replica camera's grid): every frame of the walk, depth on the depth grid
  (float32, unquantised), K of that grid, ``T_world_cam``, ``frames``;
  variants ``exact``, ``pose_noise_<cm>cm`` (``synth.rgbd_room.POSE_NOISE``, seeded),
  ``depth_scale_1.1`` (depth x 1.1), ``focal_1.1`` (fx, fy x 1.1);
- ``models/room_clip.onnx`` + sidecar (embeddings), ``room_clip_text_<benchmark>.npz``
  (scannet20, scannet200, replica: the benchmark's prompts), ``room_segformer.onnx`` + sidecar
  (logits of the nine room classes, named in the sidecar);
- ``replica/<scene>/results/frame%06d.jpg``, ``depth%06d.png`` (x 6553.5), ``traj.txt``,
  ``replica/<scene>_mesh.ply``, ``replica/gt/replica/{semantic,instance}/<scene>.txt`` (with
  ``--rgbd replica``); at ``--size small`` a ``cam_params.json`` states the halved camera.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ...errors import ConfigError

LAYOUTS = ("scannet", "replica")
INVALID_POSE_EVERY = (10, 3)  # frame i has a -inf pose file when i % 10 == 3


def check_options(layouts, size: str, n_frames: int) -> tuple[tuple[str, ...], str, int]:
    from ...synth.rgbd_room import SIZES

    layouts = tuple(dict.fromkeys(layouts))
    bad = [x for x in layouts if x not in LAYOUTS]
    if bad:
        raise ConfigError(where="--rgbd", expected=" or ".join(LAYOUTS), found=repr(bad[0]),
                          fix="pass --rgbd scannet and / or --rgbd replica")
    if size not in SIZES:
        raise ConfigError(where="--size", expected=" or ".join(SIZES), found=repr(size),
                          fix="pass --size scannet (ScanNet's sizes) or --size small")
    if not 2 <= int(n_frames) <= 10000:
        raise ConfigError(where="--n-frames", expected="2 .. 10000 frames of the walk",
                          found=repr(n_frames), fix="pass e.g. --n-frames 30")
    return layouts, size, int(n_frames)


def room_ids(names: dict[int, str]) -> dict[str, dict[str, int]]:
    """benchmark -> room class -> its label id (ScanNet200 category id, NYU40 id, Replica id;
    0 where the benchmark has no class of that name: unannotated)."""
    from ...synth.rgbd_room import CLASSES
    from ..common.bench3d import benchmark

    out = {}
    for name in ("scannet200", "scannet20", "replica"):
        b = benchmark(name)
        by = dict(zip(b.classes, b.ids))
        out[name] = {c: int(by.get(c, 0)) for c in CLASSES}
    return out


def _matrix_text(M: np.ndarray) -> str:
    return "".join(" ".join(repr(float(v)) for v in row) + "\n" for row in M)


def write_models(folder: Path) -> dict[str, Path]:
    from ...io.atomic import write_bytes, write_text
    from ...models.sidecar import CLIP_MEAN, CLIP_STD, IMAGENET_MEAN, IMAGENET_STD
    from ...synth.rgbd_room import CLASSES, MODEL_NOTE, room_model, room_text_embeddings
    from ...synth.writer import write_npz
    from ..common.bench3d import benchmark

    folder.mkdir(parents=True, exist_ok=True)
    out = {"model": folder / "room_clip.onnx", "labeller": folder / "room_segformer.onnx"}
    for output, key, mean, std in (("embeddings", "model", CLIP_MEAN, CLIP_STD),
                                   ("logits", "labeller", IMAGENET_MEAN, IMAGENET_STD)):
        write_bytes(out[key], room_model(output).SerializeToString(deterministic=True))
        write_text(out[key].with_suffix(".json"), json.dumps(
            {"output": output, "classes": list(CLASSES), "mean": list(mean), "std": list(std),
             "input_size": None, "logit_scale": 100.0, "note": MODEL_NOTE}, indent=2) + "\n")
    for name in ("scannet20", "scannet200", "replica"):
        b = benchmark(name)
        prompts = [b.prompt.replace("[CLASS]", b.prompt_name(c)) for c in b.classes]
        out[f"text_{name}"] = folder / f"room_clip_text_{name}.npz"
        write_npz(out[f"text_{name}"], {"prompts": np.array(prompts),
                                        "embeddings": room_text_embeddings(b.classes)})
    return out


def _render_walk(room, poses, cams: dict, colours, seed: int):
    """Per frame: {camera name: (depth, class, rgb)} rendered by the street's renderer."""
    from ...synth.raycast import Renderer
    from ...synth.rgbd_room import render_view

    renderer = Renderer(room.mesh(seed))
    for T in poses:
        with np.errstate(invalid="ignore"):  # rays parallel to a face: no hit, decided so
            yield {name: render_view(renderer, K, hw, T, colours)
                   for name, (K, hw) in cams.items()}


def write_dumps(folder: Path, scene: str, depth: np.ndarray, poses: np.ndarray, K: np.ndarray,
                rng: np.random.Generator) -> list[str]:
    """``folder/<variant>/<scene>.npz`` for every variant of the module docstring."""
    from ...synth.rgbd_room import DEPTH_SCALE, FOCAL_SCALE, POSE_NOISE, noisy_poses
    from ...synth.writer import write_npz

    frames = np.arange(len(depth), dtype=np.int64)
    focal = K.copy()
    focal[0, 0] *= FOCAL_SCALE
    focal[1, 1] *= FOCAL_SCALE
    variants = {"exact": (depth, poses, K)}
    for sigma in POSE_NOISE:
        variants[f"pose_noise_{round(sigma * 100)}cm"] = (depth, noisy_poses(rng, poses, sigma),
                                                         K)
    variants[f"depth_scale_{DEPTH_SCALE}"] = ((depth * np.float32(DEPTH_SCALE)), poses, K)
    variants[f"focal_{FOCAL_SCALE}"] = (depth, poses, focal)
    for name, (d, T, k) in variants.items():
        write_npz(folder / name / f"{scene}.npz",
                  {"depth": np.asarray(d, np.float32), "poses": np.asarray(T, np.float64),
                   "intrinsics": np.asarray(k, np.float64), "frames": frames})
    return list(variants)


def _write_jpeg(path: Path, rgb: np.ndarray) -> None:
    import cv2

    from ...io.atomic import write_bytes

    ok, data = cv2.imencode(".jpg", np.ascontiguousarray(rgb[:, :, ::-1]),
                            [cv2.IMWRITE_JPEG_QUALITY, 95])
    if not ok:
        raise OSError(f"{path}: OpenCV could not encode the JPEG")
    write_bytes(path, data.tobytes())


def write_scannet_room(root: Path, scene: str, room, poses, size: str, ids, names, nyu40,
                       seed: int) -> dict:
    """One room in the ScanNet layout; returns its per-scene record and the depth frames."""
    from ...datasets import scannet as layout
    from ...io.atomic import write_text
    from ...synth.rgbd_room import cameras, palette
    from ...synth.room_writer import write_scannet_scene
    from ...synth.writer import write_png

    labels = np.array([ids["scannet200"][c] for c in _class_names(room.vertex_class)])
    instances = labels * 1000 + _instance_numbers(room, labels)
    instances[labels == 0] = 0
    folder = write_scannet_scene(root, scene, room.vertices.astype(np.float32), labels,
                                 instances, names, nyu40, triangles=room.triangles)
    cams = cameras(size)
    for which in ("color", "depth"):
        M = np.eye(4)
        M[:3, :3] = cams[which][0]
        write_text(layout.intrinsic_path(folder, which), _matrix_text(M))
    depth_frames, invalid = [], []
    every, at = INVALID_POSE_EVERY
    for i, views in enumerate(_render_walk(room, poses, cams, palette(), seed)):
        depth, _, _ = views["depth"]
        _write_jpeg(layout.color_path(folder, i), views["color"][2])
        mm = np.clip(np.rint(depth.astype(np.float64) * layout.DEPTH_PER_METRE), 0, 65535)
        write_png(layout.depth_path(folder, i), mm.astype(np.uint16))
        if i % every == at:
            invalid.append(i)
            write_text(layout.pose_path(folder, i), "-inf -inf -inf -inf\n" * 4)
        else:
            write_text(layout.pose_path(folder, i), _matrix_text(poses[i]))
        depth_frames.append(depth)
    return {"n_vertices": int(len(room.vertices)), "n_objects": int(len(room.boxes) - 5),
            "n_triangles": int(len(room.triangles)), "n_frames": int(len(poses)),
            "invalid_pose_frames": invalid}, np.stack(depth_frames)


def write_replica_room(root: Path, scene: str, room, poses, size: str, ids, seed: int) -> dict:
    from ...datasets import replica as layout
    from ...io.atomic import write_text
    from ...synth.rgbd_room import palette
    from ...synth.room_writer import write_ids, write_mesh_ply
    from ...synth.writer import write_png

    cam = dict(layout.NICE_SLAM_CAMERA)
    if size != "scannet":  # half the camera: stated in cam_params.json
        cam = {"w": cam["w"] // 2, "h": cam["h"] // 2, "fx": cam["fx"] / 2, "fy": cam["fy"] / 2,
               "cx": (cam["cx"] + 0.5) / 2 - 0.5, "cy": (cam["cy"] + 0.5) / 2 - 0.5,
               "scale": cam["scale"]}
        write_text(root / layout.CAM_PARAMS, json.dumps({"camera": cam}, sort_keys=True) + "\n")
    K = np.array([[cam["fx"], 0, cam["cx"]], [0, cam["fy"], cam["cy"]], [0, 0, 1.0]])
    folder = root / scene
    lines, depth_frames = [], []
    for i, views in enumerate(_render_walk(room, poses, {"rgb": (K, (cam["h"], cam["w"]))},
                                           palette(), seed)):
        depth, _, rgb = views["rgb"]
        depth_frames.append(depth)
        _write_jpeg(layout.color_path(folder, i), rgb)
        raw = np.clip(np.rint(depth.astype(np.float64) * cam["scale"]), 0, 65535)
        write_png(layout.depth_path(folder, i), raw.astype(np.uint16))
        lines.append(" ".join(repr(float(v)) for v in poses[i].ravel()))
    write_text(folder / layout.TRAJ, "\n".join(lines) + "\n")
    write_mesh_ply(layout.mesh_path(root, scene), room.vertices.astype(np.float32),
                   room.triangles)
    labels = np.array([ids["replica"][c] for c in _class_names(room.vertex_class)])
    inst = labels * 1000 + _instance_numbers(room, labels)
    inst[labels == 0] = 0
    gt = root / "gt" / layout.BENCHMARK
    write_ids(gt / "semantic" / f"{scene}.txt", labels)
    write_ids(gt / "instance" / f"{scene}.txt", inst)
    return {"n_vertices": int(len(room.vertices)), "n_objects": int(len(room.boxes) - 5),
            "n_frames": int(len(poses)), "image_hw": [cam["h"], cam["w"]]}, \
        np.stack(depth_frames), K


def _class_names(vertex_class: np.ndarray) -> list[str]:
    from ...synth.rgbd_room import CLASSES

    return [CLASSES[int(k)] for k in vertex_class]


def _instance_numbers(room, labels: np.ndarray) -> np.ndarray:
    """(V,) int64 k of each vertex's part among the parts of its label id (from 1)."""
    count: dict[int, int] = {}
    k_of_part = []
    for p in range(len(room.boxes)):
        lab = int(labels[np.flatnonzero(room.vertex_part == p)[0]])
        count[lab] = count.get(lab, 0) + 1
        k_of_part.append(count[lab])
    return np.asarray(k_of_part, dtype=np.int64)[room.vertex_part]


def run_rgbd(out: Path, n_scenes: int, seed: int, n_frames: int, size: str,
             layouts: tuple[str, ...], names: dict[int, str], nyu40: dict[int, int]) -> dict:
    """Write ``out/rgbd/`` (module docstring); returns the per-scene records. names, nyu40:
    ScanNet200 category id -> name and -> NYU40 id (protocols/synth/room.py ``categories``)."""
    from ...synth.rgbd_room import cameras, make_rgbd_room, walk
    from ...synth.room_writer import write_label_map

    rng = np.random.default_rng([seed, 26])  # its own stream: --rgbd leaves the rest as it was
    ids = room_ids(names)
    base = Path(out) / "rgbd"
    per_scene = {}
    write_models(base / "models")
    if "scannet" in layouts:
        write_label_map(base / "scannet" / "scannetv2-labels.combined.tsv", names, nyu40)
    for s in range(n_scenes):
        room = make_rgbd_room(rng)
        poses = walk(n_frames, rng)
        if "scannet" in layouts:
            scene = f"scene{s:04d}_00"
            rec, depth = write_scannet_room(base / "scannet", scene, room, poses, size, ids,
                                            names, nyu40, seed)
            rec["dumps"] = write_dumps(base / "dumps", scene, depth, poses,
                                       cameras(size)["depth"][0], rng)
            per_scene[f"rgbd/scannet/{scene}"] = rec
        if "replica" in layouts:
            rec, depth, K = write_replica_room(base / "replica", f"room{s}", room, poses, size,
                                               ids, seed)
            rec["dumps"] = write_dumps(base / "dumps", f"room{s}", depth, poses, K, rng)
            per_scene[f"rgbd/replica/room{s}"] = rec
    return per_scene
