"""Evaluation sets (``vlrc-eval make-evalset``): the scored LiDAR pixels and labels per frame.

Layout::

    EVALSET/manifest.json          the sequences, their image size and frames, the source
    EVALSET/SS/%06d.npz            one frame's uv, labels, z (io/evalset.py: the formats)

Built once from the Velodyne scans and the pseudo labels (docs/design.md section 5 step 2), it
can be shared and versioned; ``kitti-seg --evalset`` scores exactly these points.
"""
from __future__ import annotations

from functools import cached_property
from pathlib import Path

import numpy as np

from ..errors import FileFormatError
from ..io.evalset import (EvalPoints, read_manifest_file, read_points, write_manifest_file,
                          write_points)

MANIFEST = "manifest.json"


def manifest_path(root: str | Path) -> Path:
    """``EVALSET/manifest.json``."""
    return Path(root) / MANIFEST


def frame_path(root: str | Path, seq: str, frame: int) -> Path:
    """``EVALSET/SS/%06d.npz``."""
    return Path(root) / seq / f"{frame:06d}.npz"


def write_frame(root: str | Path, seq: str, frame: int, points: EvalPoints) -> Path:
    return write_points(frame_path(root, seq, frame), points)


def read_frame(root: str | Path, seq: str, frame: int) -> EvalPoints:
    return read_points(frame_path(root, seq, frame), frame)


def write_manifest(root: str | Path, sequences: dict, source: dict) -> Path:
    return write_manifest_file(manifest_path(root), sequences, source)


def read_manifest(root: str | Path) -> dict:
    return read_manifest_file(manifest_path(root))


def check_points(points: EvalPoints, image_hw, where) -> EvalPoints:
    """FileFormatError unless every point lies inside the (H, W) image (a set made for
    another image size, or a damaged file, would otherwise read labels off the image)."""
    H, W = int(image_hw[0]), int(image_hw[1])
    uv = points.uv
    bad = (uv[:, 0] < 0) | (uv[:, 0] > W - 1) | (uv[:, 1] < 0) | (uv[:, 1] > H - 1)
    if bad.any():
        k = int(np.argmax(bad))
        raise FileFormatError(where=where, expected=f"points inside the {W}x{H} image",
                              found=f"{int(bad.sum())} outside (first: u={int(uv[k, 0])}, "
                              f"v={int(uv[k, 1])})",
                              fix="rebuild the set with 'vlrc-eval make-evalset' from this "
                              "KITTI root")
    return points


def check_manifest(root: str | Path, manifest: dict, seq: str, image_hw, frames,
                   fingerprint: str) -> None:
    """FileFormatError unless the evalset was made from this sequence: same image size, every
    evaluated frame listed, the same dataset fingerprint (datasets/kitti.py dataset_fingerprint of
    the sequence, recorded by make-evalset in ``source.sequences_sha256``)."""
    path = manifest_path(root)
    entry = manifest["sequences"].get(seq)
    fix = "rebuild the set with 'vlrc-eval make-evalset' from this KITTI root"
    if not isinstance(entry, dict):
        raise FileFormatError(where=path, expected=f"sequence {seq}",
                              found=f"sequences {', '.join(sorted(manifest['sequences']))}",
                              fix=fix)
    hw = entry.get("image_hw")
    if hw is None or [int(x) for x in hw] != [int(x) for x in image_hw]:
        raise FileFormatError(where=path, expected=f"image size {image_hw[1]}x{image_hw[0]} "
                              f"(sequence {seq} of --kitti)",
                              found=f"{hw[1]}x{hw[0]}" if hw else "none", fix=fix)
    listed = set(int(f) for f in entry.get("frames", []))
    missing = [int(f) for f in frames if int(f) not in listed]
    if missing:
        raise FileFormatError(where=path, expected=f"the evaluated frames of {seq}",
                              found=f"frame {missing[0]} not in the set"
                              f"{f' ({len(missing)} missing)' if len(missing) > 1 else ''}",
                              fix="restrict --frames to the set's frames, or " + fix)
    recorded = (manifest.get("source") or {}).get("sequences_sha256", {}).get(seq)
    if recorded != fingerprint:
        raise FileFormatError(where=path, expected=f"a set made from sequence {seq} of "
                              "--kitti (the same calib, times, images and scans)",
                              found="another source" if recorded else "no source fingerprint",
                              fix=fix)



class EvalSet:
    """An eval set folder, its manifest read once."""

    def __init__(self, root: str | Path):
        self.root = Path(root)

    @cached_property
    def manifest(self) -> dict:
        return read_manifest(self.root)

    def sequences(self) -> list[str]:
        """The sequences the set holds, sorted."""
        return sorted(self.manifest["sequences"])

    def check(self, seq: str, image_hw, frames, fingerprint: str) -> None:
        """:func:`check_manifest` of this set."""
        check_manifest(self.root, self.manifest, seq, image_hw, frames, fingerprint)

    def points(self, seq: str, frame: int, image_hw) -> EvalPoints:
        """One frame's points, checked to lie inside the (H, W) image."""
        return check_points(read_frame(self.root, seq, frame), image_hw,
                            frame_path(self.root, seq, frame))
