"""vlrc-eval: evaluate feed-forward 3D reconstruction models from prediction dumps.

Depth, camera motion, intrinsics and the VLRC KITTI zero-shot open-vocabulary 3D segmentation
protocol. Conventions are docs/design.md section 1: OpenCV camera axes, z-depth in metres,
camera-to-world poses ``T_world_cam``, K in pixels with pixel centres at integer coordinates.

Attributes are imported lazily, so ``import vlrc_eval`` (and ``vlrc-eval --help``) stay light.
"""
from __future__ import annotations

import importlib
import importlib.util

from . import _threads
from ._version import __version__
from .errors import VlrcEvalError

_threads.apply_to_native_libraries()  # VLRC_EVAL_THREADS -> OMP/BLAS/OpenCV, before they load

_LAZY = {"Result": "vlrc_eval.schema"}
# The Python API (docs/api.md): evaluate_depth, DepthMetric, evaluate, compare, load, ...
# Any public name of vlrc_eval.api is reachable here; it is imported on first use.
_API = "vlrc_eval.api"

__all__ = ["__version__", "VlrcEvalError", *_LAZY, "evaluate_depth", "DepthMetric",
           "evaluate", "compare", "load", "Evaluation", "Comparison"]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    if not name.startswith("_") and importlib.util.find_spec(f"{__name__}.{name}") is None:
        # (a submodule name falls through to the import system without loading the API)
        api = importlib.import_module(_API)
        if name in api.__all__:
            return getattr(api, name)
    raise AttributeError(f"module 'vlrc_eval' has no attribute {name!r}")
