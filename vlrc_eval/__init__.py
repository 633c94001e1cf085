"""vlrc-eval: evaluate feed-forward 3D reconstruction models from prediction dumps.

Depth, camera motion, intrinsics and the VLRC KITTI zero-shot open-vocabulary 3D segmentation
protocol. Conventions are DESIGN section 1: OpenCV camera axes, z-depth in metres,
camera-to-world poses ``T_world_cam``, K in pixels with pixel centres at integer coordinates.
"""
from ._version import __version__
from .errors import VlrcEvalError
from .schema import Result

__all__ = ["__version__", "VlrcEvalError", "Result"]
