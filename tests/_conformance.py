"""The synthetic street of the conformance matrix (docs/conformance.md), built once per session.

``street(tmp_path_factory)`` runs ``vlrc-eval synth``'s Python API (16 frames, 320x96 px, 256
LiDAR columns, seed 0) into one session folder and returns it; every conformance test module
reads it and writes its own predictions beside it (``tmp_path``). ``gt_arrays(root)`` gives the
exact prediction: the GT dump's depth (N, H, W) float32 metres, T_world_cam2 (N, 4, 4) and
K (3, 3) of P2.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from _street import cli, ok, refused  # noqa: F401 - the CLI helpers the matrix uses

N, W, H = 16, 320, 96
_CACHE: dict[str, Path] = {}


def street(tmp_path_factory) -> Path:
    if "root" not in _CACHE:
        from vlrc_eval.protocols.synth import SynthConfig, SynthJob, run

        root = tmp_path_factory.mktemp("conformance_street")
        run(SynthJob(root, SynthConfig(frames=N, width=W, height=H, lidar_azimuth=256, seed=0)))
        _CACHE["root"] = root
    return _CACHE["root"]


def gt_arrays(root: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from vlrc_eval.io.dumps import PredictionDump

    if "arrays" not in _CACHE:
        dump = PredictionDump.open(root / "gt" / "00", "00")
        depth = np.stack([dump.depth(i) for i in range(len(dump))]).astype(np.float32)
        _CACHE["arrays"] = (depth, np.asarray(dump.poses, np.float64),
                            np.asarray(dump.intrinsics[0], np.float64))
    depth, poses, K = _CACHE["arrays"]
    return depth.copy(), poses.copy(), K.copy()
