"""Lazy imports of the heavy libraries (open3d, onnxruntime), with their set-up.

``import open3d`` on a bare Linux machine fails for want of ``libusb-1.0.so.0``; the
``libusb-package`` wheel ships that library, so we load it globally with ctypes first.
"""
from __future__ import annotations

import ctypes
import sys
from functools import lru_cache


@lru_cache(maxsize=None)
def open3d():
    """Return the ``open3d`` module, loading libusb first where needed."""
    if sys.platform.startswith("linux"):
        try:
            import libusb_package

            path = libusb_package.get_library_path()
            if path is not None:
                ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
        except (ImportError, OSError):  # pragma: no cover - system libusb may be there
            pass
    import open3d as o3d

    return o3d


@lru_cache(maxsize=None)
def onnxruntime():
    """Return the ``onnxruntime`` module with its console logging quieted."""
    import onnxruntime as ort

    ort.set_default_logger_severity(3)
    return ort
