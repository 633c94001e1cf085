"""The software and machine a result was computed on (docs/design.md section 7, ``stats``).

A number that moves between two runs can then be traced to a version: every result file records
the Python, the versions of the libraries that compute its numbers, onnxruntime's execution
providers when a model ran, and the CPU. It is information only: ``compare`` never judges it and
``merge`` keeps every distinct environment of its parts (``merged_environment``).

Read without importing the libraries (``importlib.metadata``), so it costs a few milliseconds.
"""
from __future__ import annotations

import functools
import os
import platform
import sys
from typing import Sequence

# distributions whose arithmetic or file handling decides numbers, in this order; those not
# installed are left out (torch / transformers appear where the export extra is installed)
PACKAGES = ("numpy", "scipy", "onnxruntime", "onnx", "open3d-cpu", "open3d",
            "opencv-python-headless", "numba", "llvmlite", "scikit-image", "matplotlib",
            "tokenizers", "torch", "transformers")


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as handle:
            for line in handle:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


@functools.lru_cache(maxsize=1)
def _static_environment() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    packages = {}
    for name in PACKAGES:
        try:
            packages[name] = version(name)
        except PackageNotFoundError:
            continue
    return {"python": platform.python_version(), "implementation": sys.implementation.name,
            "platform": platform.platform(), "machine": platform.machine(),
            "cpu": _cpu_name(), "cpu_count": os.cpu_count(), "packages": packages}


def environment() -> dict:
    """{"python", "implementation", "platform", "machine", "cpu", "cpu_count", "packages":
    {distribution: version}, "onnxruntime_providers": [...] (only when onnxruntime was loaded
    by this process)}: plain JSON values."""
    env = dict(_static_environment())
    env["packages"] = dict(env["packages"])
    ort = sys.modules.get("onnxruntime")
    if ort is not None and hasattr(ort, "get_available_providers"):
        env["onnxruntime_providers"] = list(ort.get_available_providers())
    return env


def merged_environment(environments: Sequence[dict | None]) -> dict | list | None:
    """The ``stats.environment`` of a merge: the one environment its parts share, or the list
    of their distinct environments (in the parts' order); None when no part recorded one."""
    distinct: list[dict] = []
    for env in environments:
        if env and env not in distinct:
            distinct.append(env)
    if not distinct:
        return None
    return distinct[0] if len(distinct) == 1 else distinct
