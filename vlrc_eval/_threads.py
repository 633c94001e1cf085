"""The one thread-count knob, ``VLRC_EVAL_THREADS``, read by every threaded path. Leaf module.

Honoured by: the lifting kernels (``kernels.threaded``), the per-frame prefetch
(``io.prefetch``) and onnxruntime sessions (``models.onnx_model``: intra-op threads). When set,
it is also copied into ``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS``, ``MKL_NUM_THREADS``,
``NUMEXPR_NUM_THREADS`` and ``OPENCV_FOR_THREADS_NUM`` (unless those are set already) by
:func:`apply_to_native_libraries`, which the package runs at import, before numpy loads its
BLAS and before OpenCV starts its thread pool. No result depends on the count: every threaded
path splits work into pieces whose results are put back together in input order
(docs/reproducibility.md).
"""
from __future__ import annotations

import os
import threading
from functools import lru_cache

ENV = "VLRC_EVAL_THREADS"
NATIVE_ENVS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
               "NUMEXPR_NUM_THREADS", "OPENCV_FOR_THREADS_NUM")
MAX_DEFAULT = 8

#: Held around every ``np.load`` and ``np.lib.format`` header read of the package (a test checks
#: that none is outside it). numpy parses a ``.npy`` header with ``ast.literal_eval``, and
#: CPython 3.11's AST constructor keeps its recursion depth in interpreter-wide state: two
#: threads building ASTs at once can fail with ``SystemError: AST constructor recursion depth
#: mismatch`` (CPython gh-106905), which the per-frame prefetch hit once in four demo runs as
#: "unreadable file". Only the reads are serialised; decoding and the math stay parallel.
NUMPY_FILE_LOCK = threading.RLock()


def requested() -> int | None:
    """The positive integer in ``VLRC_EVAL_THREADS``, or None when unset or not one."""
    env = os.environ.get(ENV, "").strip()
    if env.isdigit() and int(env) > 0:
        return int(env)
    return None


def thread_count() -> int:
    """``VLRC_EVAL_THREADS`` if set, else the CPU count (at most 8)."""
    return requested() or max(1, min(cpu_count(), MAX_DEFAULT))


@lru_cache(maxsize=1)
def cpu_count() -> int:
    """``os.cpu_count()``, read once (it reads /sys each time: ~15 us, per lifted frame)."""
    return os.cpu_count() or 1


BLAS_ENVS = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def apply_to_native_libraries() -> None:
    """Copy ``VLRC_EVAL_THREADS`` into the OpenMP / BLAS thread variables that are not set;
    without it, numpy's BLAS gets one thread (unless its variable is set).

    The toolkit splits its hot loops over threads itself (kernels, prefetch, onnxruntime); a
    multi-threaded BLAS under them oversubscribes the cores, and its threads wake slowly on a
    busy machine: a (1920, 32) x (32, 19) float32 product (the text scores of one small map)
    took 8 ms on OpenBLAS's default threads and 0.04 ms on one, and a (29000, 512) x (512, 19)
    one 24 ms against 17 ms, on this project's 2-core machine (docs/reproducibility.md). The
    products are the same bits on any BLAS thread count (the threads split rows and columns,
    never the sum; tests/test_reproducible.py runs the commands on 1 and 4).

    Takes effect for libraries loaded afterwards (numpy's BLAS reads them when it loads).
    """
    n = requested()
    if n is None:
        for name in BLAS_ENVS:
            os.environ.setdefault(name, "1")
        return
    for name in NATIVE_ENVS:
        os.environ.setdefault(name, str(n))
