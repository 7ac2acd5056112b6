"""Cached per-row and per-column angle tables of the ERP pixel centres (float64 numpy, read-only).

One table per concept: the latitudes of the `H` row centres with their cosines and sines, and the
longitudes of the `W` column centres with theirs (the values of `spherekit.row_latitudes` and
`spherekit.column_longitudes`). Callers convert with `spherekit._array.const_like`.
"""

from __future__ import annotations

import numpy as np

from ._cache import LRUCache
from .coords import column_longitudes, row_latitudes

__all__ = ["row_table", "column_table"]

_ROWS: LRUCache[tuple[np.ndarray, np.ndarray, np.ndarray]] = LRUCache(64)
_COLUMNS: LRUCache[tuple[np.ndarray, np.ndarray, np.ndarray]] = LRUCache(64)


def _frozen(angle: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    out = (angle, np.cos(angle), np.sin(angle))
    for a in out:
        a.setflags(write=False)
    return out


def row_table(H: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`(φ, cos φ, sin φ)` of the `H` row centres, each `(H,)` float64, north first (cached, read-only)."""
    return _ROWS.get(int(H), lambda: _frozen(row_latitudes(H)))


def column_table(W: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`(θ, cos θ, sin θ)` of the `W` column centres, each `(W,)` float64, west first (cached, read-only)."""
    return _COLUMNS.get(int(W), lambda: _frozen(column_longitudes(W)))
