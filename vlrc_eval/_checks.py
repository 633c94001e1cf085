"""Shape and value checks shared by every layer. Leaf module: stdlib + numpy only."""
from __future__ import annotations

from typing import Sequence

import numpy as np

from .errors import ShapeError


def check_shape(array: np.ndarray, shape: Sequence[int | str | None], name: str,
                where: str | None = None, fix: str | None = None) -> dict[str, int]:
    """Check ``array`` against ``shape``; return the sizes bound to symbolic dimensions.

    shape: a tuple of ints (fixed size), strings (symbols bound consistently, e.g. "N") or
    None (any size). Raises ShapeError naming ``name`` and ``where``.
    """
    array = np.asarray(array)
    want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
    if array.ndim != len(shape):
        raise ShapeError(where=where, expected=f"{name} of shape {want}",
                         found=f"shape {tuple(array.shape)}", fix=fix)
    bound: dict[str, int] = {}
    for size, spec in zip(array.shape, shape):
        if spec is None:
            continue
        if isinstance(spec, str):
            if spec in bound and bound[spec] != size:
                raise ShapeError(where=where, expected=f"{name} of shape {want}",
                                 found=f"shape {tuple(array.shape)}", fix=fix)
            bound[spec] = size
        elif size != spec:
            raise ShapeError(where=where, expected=f"{name} of shape {want}",
                             found=f"shape {tuple(array.shape)}", fix=fix)
    return bound


def check_finite(array: np.ndarray, name: str, where: str | None = None,
                 fix: str | None = None) -> None:
    """Raise ShapeError (an input array not as expected) when ``array`` holds NaN or inf."""
    array = np.asarray(array)
    if array.dtype.kind in "fc" and not np.isfinite(array).all():
        bad = int(array.size - np.count_nonzero(np.isfinite(array)))
        raise ShapeError(where=where, expected=f"finite values in {name}",
                         found=f"{bad} NaN or inf value(s)",
                         fix=fix or f"replace the non-finite entries of {name}")


def check_numeric(array: np.ndarray, name: str, where: str | None = None) -> np.ndarray:
    """Return ``array`` if it holds real numbers, else raise ShapeError."""
    array = np.asarray(array)
    if array.dtype.kind not in "biuf":
        raise ShapeError(where=where, expected=f"{name} as a numeric array",
                         found=f"dtype {array.dtype}", fix="save it as float32 or float64")
    return array
