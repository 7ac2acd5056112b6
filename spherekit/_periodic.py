"""Periodic wrapping of coordinates and flow components (one helper per range).

Every wrap keeps values already in range unchanged, bit for bit, so wrapping twice, or
wrapping canonical data, is exact.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from array_api_compat import array_namespace

__all__ = ["wrap_into", "wrap_centered", "wrap_column"]


def wrap_into(v: Any, lo: float, period: float) -> Any:
    """`v` wrapped into `[lo, lo + period)`; values already in range come back unchanged (bit for bit).

    NaN stays NaN, `±inf` becomes NaN (no position is equivalent to it).
    """
    xp = array_namespace(v)
    hi = lo + period
    inside = (v >= lo) & (v < hi)
    with np.errstate(invalid="ignore"):  # (numpy) inf - inf: NaN, silently like NaN input
        v = xp.where(inside, v, v - xp.floor((v - lo) / period) * period)
    # the floor can round to the neighbouring integer right at a boundary: fix those few values
    v = xp.where(v >= hi, v - period, v)
    return xp.where(v < lo, v + period, v)


def wrap_centered(v: Any, period: float) -> Any:
    """`v` wrapped into `[-period/2, period/2)` (horizontal flow components, `period = W`)."""
    return wrap_into(v, -period / 2.0, period)


def wrap_column(x: Any, W: int) -> Any:
    """Column coordinates into the canonical `[-0.5, W - 0.5)`."""
    return wrap_into(x, -0.5, float(W))
