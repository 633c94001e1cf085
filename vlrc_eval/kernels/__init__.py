"""Compiled and threaded kernels: arrays in, arrays out (docs/design.md section 8).

Numeric code with no file I/O and no dataset knowledge, below ``protocols/`` (which imports
them) and above ``metrics/`` and ``geometry/`` (which hold their plain numpy references):
``lift_kernel`` (the kitti-seg lifting), ``count_kernel`` (one frame's coverage counts),
``feature_kernel`` / ``photometric_kernel`` (the consistency scores), ``threaded`` (the
sparse products over a thread pool the compiled kernels share, the box filter, the lifting's
dispatch). numba is imported inside them, on first use.
"""
