"""A longer KITTI-layout street for the interruption, concurrency and reproducibility tests,
and the checks they share (the kitti-seg command line, the compared parts of a result, a
cache folder's integrity).

``write_street`` is ``_seg_scenes.write_kitti_scene`` at a chosen image size (the camera's K
scales with it), with the pseudo labels as a folder and, optionally, a second dump whose depth
is off by a seeded per-pixel factor (so the metrics are not all 1.0 and depend on every frame).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from _seg_scenes import (PERFECT_SIDECAR, calib_text, corridor, interior_pixels,
                         make_conv_model, palette_image, render, street_poses,
                         velodyne_from_pixels, write_png)


def camera(h: int, w: int) -> np.ndarray:
    """(3, 3) float64 K in pixels for an (h, w) image (focal 0.6 w, centre at the middle)."""
    return np.array([[0.6 * w, 0.0, (w - 1) / 2], [0.0, 0.6 * w, (h - 1) / 2], [0, 0, 1.0]])


def write_street(root: Path, n_frames: int, hw: tuple = (48, 160), seq: str = "00",
                 stride: int = 3, noise: float = 0.15, seed: int = 0) -> SimpleNamespace:
    """KITTI sequence ``seq`` (image_2, velodyne, calib, times), labels, a noisy dump, a model.

    The dump's depth is the rendered z-depth times ``exp(N(0, noise))`` per pixel (seeded), its
    poses and K exact. Returns kitti, pred, labels, model, n, hw, K.
    """
    root = Path(root)
    rng = np.random.default_rng(seed)
    h, w = hw
    K = camera(h, w)
    seq_dir = root / "kitti" / "sequences" / seq
    poses = street_poses(n_frames, step=0.5, seed=seed)
    scene = corridor()
    depths = []
    for i, T in enumerate(poses):
        depth, labels = render(scene, T, K, hw)
        write_png(seq_dir / "image_2" / f"{i:06d}.png", palette_image(labels))
        write_png(root / "labels" / seq / f"{i:06d}.png", labels)
        uv = interior_pixels(labels, depth, margin=1, stride=stride)
        velo = seq_dir / "velodyne" / f"{i:06d}.bin"
        velo.parent.mkdir(parents=True, exist_ok=True)
        velodyne_from_pixels(uv, depth, K).tofile(velo)
        depths.append(depth * np.exp(rng.normal(0.0, noise, depth.shape)).astype(np.float32))
    (seq_dir / "calib.txt").write_text(calib_text(K_=K))
    (seq_dir / "times.txt").write_text("".join(f"{0.1 * i:.6e}\n" for i in range(n_frames)))
    pred = root / "pred"
    pred.mkdir(parents=True, exist_ok=True)
    np.savez(pred / f"{seq}.npz", depth=np.stack(depths), poses=poses, intrinsics=K)
    model = make_conv_model(root / "models" / "perfect.onnx", sidecar=PERFECT_SIDECAR)
    return SimpleNamespace(kitti=root / "kitti", pred=pred, labels=root / "labels", model=model,
                           n=n_frames, hw=hw, K=K, seq=seq, root=root)


def kitti_seg_args(street, cache, out=None, labeler: bool = False) -> list[str]:
    """kitti-seg with the label folder, or with the labeler (which writes its label folder
    into the cache)."""
    labels = ["--labeler", str(street.model)] if labeler else ["--labels", str(street.labels)]
    args = [sys.executable, "-m", "vlrc_eval", "kitti-seg", "--kitti", str(street.kitti),
            "--pred", str(street.pred), "--model", str(street.model), *labels,
            "--cache", str(cache), "--format", "json", "-q"]
    return args + (["-o", str(out)] if out is not None else [])


def compared_parts(result: dict) -> dict:
    """The parts of a result that must be identical between runs (stats hold timings)."""
    return {k: json.dumps(result[k], sort_keys=True)
            for k in ("metrics", "per_sequence", "per_class", "state")}


def cache_files(cache) -> list:
    return sorted(p for p in cache.rglob("*") if p.is_file())


def distinct_images(kitti: Path, seq: str = "00") -> int:
    """How many different image_2 files (by content) a sequence has: the label entries a
    labeler leaves in the cache (keyed by image content, so equal images share one)."""
    import hashlib

    return len({hashlib.sha256(p.read_bytes()).hexdigest()
                for p in (Path(kitti) / "sequences" / seq / "image_2").glob("*.png")})


def check_cache_intact(cache: Path, hw: tuple) -> tuple[int, int]:
    """Every file in a kitti-seg cache folder is a whole cache entry (pseudo labels too: uint8
    entries of the image's size, keyed by content; no label folder keyed by frame number).

    Returns (number of entries, number of label entries)."""
    import numpy as np

    from vlrc_eval.models.cache import OutputCache

    entries = labels = 0
    store = OutputCache(cache / "outputs")
    for path in cache_files(cache):
        rel = path.relative_to(cache)
        assert not path.name.startswith(".") and ".tmp" not in path.name, rel
        assert rel.parts[0] == "outputs", rel
        assert path.suffix == ".vlrc" and path.parent.name == path.stem[:2], rel
        value = store.get(path.stem)
        assert value is not None, f"{rel} is not a whole entry"
        entries += 1
        if value.dtype == np.uint8 and value.shape == tuple(hw):
            labels += 1
    assert store.corrupt == 0
    return entries, labels
