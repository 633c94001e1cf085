"""vlrc-eval: evaluate feed-forward 3D reconstruction models from prediction dumps.

Depth, camera motion, intrinsics and the VLRC KITTI zero-shot open-vocabulary 3D segmentation
protocol. Conventions are DESIGN section 1: OpenCV camera axes, z-depth in metres,
camera-to-world poses ``T_world_cam``, K in pixels with pixel centres at integer coordinates.

Attributes are imported lazily, so ``import vlrc_eval`` (and ``vlrc-eval --help``) stay light.
"""
from __future__ import annotations

import importlib

from ._version import __version__
from .errors import VlrcEvalError

_LAZY = {"Result": "vlrc_eval.schema"}

__all__ = ["__version__", "VlrcEvalError", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'vlrc_eval' has no attribute {name!r}")
