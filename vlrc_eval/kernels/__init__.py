"""Compiled and threaded kernels: arrays in, arrays out (docs/design.md section 8).

Numeric code with no file I/O and no dataset knowledge, below ``protocols/`` (which imports
them) and above ``metrics/`` and ``geometry/`` (which hold their plain numpy references):
``lift_kernel`` (the kitti-seg lifting), ``count_kernel`` (one frame's coverage counts),
``feature_kernel`` / ``photometric_kernel`` (the consistency scores), ``fusion_kernel``
(scannet-seg's OpenScene fusion), ``threaded`` (the sparse products over a thread pool the
compiled kernels share, the box filter, the lifting's dispatch). numba is loaded on first use,
once for all of them, by ``numba_runtime`` (which also runs a kernel on a number of threads).
"""
