"""Argument checks and small array helpers shared by the flow-field modules."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._array import array_namespace, as_float, check_image, is_torch

#: maps with fewer pixels are converted by serial passes: waking a thread pool costs more than the
#: work (and, on a machine whose cores are busy, up to a scheduler time slice)
SERIAL_PIXELS = 1 << 16

TWO_PI = 2.0 * math.pi


def check_flow(flow: Any, name: str = "flow") -> Any:
    """Validate a flow `(..., 2, H, W)` and return it as floating (float16 → float32, integers → float)."""
    check_image(flow, name, channels=2)
    return as_float(flow)


def axis(n: int, like: Any, offset: float = 0.0, scale: float = 1.0) -> Any:
    """`(arange(n) + offset) * scale` computed in float64, in `like`'s namespace, device and dtype."""
    v = (np.arange(n, dtype=np.float64) + offset) * scale
    if is_torch(like):
        import torch

        return torch.as_tensor(v, dtype=like.dtype, device=like.device)
    return v.astype(like.dtype)


def wrap_into(v: Any, lo: float, period: float) -> Any:
    """`v` wrapped into `[lo, lo + period)`; values already in range come back unchanged (bit for bit)."""
    xp = array_namespace(v)
    hi = lo + period
    inside = (v >= lo) & (v < hi)
    v = xp.where(inside, v, v - xp.floor((v - lo) / period) * period)
    # the floor can round to the neighbouring integer right at a boundary: fix those few values
    v = xp.where(v >= hi, v - period, v)
    return xp.where(v < lo, v + period, v)


def wrap_centered(v: Any, period: float) -> Any:
    """`v` wrapped into `[-period/2, period/2)` (horizontal flow components)."""
    return wrap_into(v, -period / 2.0, period)


def wrap_column(x: Any, W: int) -> Any:
    """Column coordinates into the canonical `[-0.5, W - 0.5)`."""
    return wrap_into(x, -0.5, float(W))


def same_type(a: Any, b: Any, names: tuple[str, str]) -> None:
    if is_torch(a) != is_torch(b):
        raise TypeError(f"{names[0]} and {names[1]} must both be numpy arrays or both torch tensors, "
                        f"got {type(a).__name__} and {type(b).__name__}")


