"""Building source positions for rotated ERP views, separably and in row blocks.

For output pixel `(m, n)` of an `Ho × Wo` view with ray
`d = (cos φ_n cos θ_m, cos φ_n sin θ_m, sin φ_n)`, the source ray is
`e = R d`, whose component `i` is
`cos φ_n · (R_i0 cos θ_m + R_i1 sin θ_m) + R_i2 sin φ_n`: an outer product of a
column term and a row term. So the only per-pixel work is two multiply-adds
per component and two `atan2`; nothing of shape `(..., 3, 3)` per pixel.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._array import array_namespace, is_torch
from ..coords import column_longitudes, row_latitudes

#: rows per block when building numpy positions (bounds the temporaries)
_BLOCK_ROWS = 64


def _positions_block(xp: Any, R: Any, cl: Any, sl: Any, ct: Any, st: Any, H: int, W: int) -> tuple[Any, Any]:
    # R: (*B, 3, 3); cl, sl: (h,) row terms; ct, st: (Wo,) column terms
    e = []
    for i in range(3):
        col = R[..., i, 0, None] * ct + R[..., i, 1, None] * st  # (*B, Wo)
        e.append(cl[:, None] * col[..., None, :] + (R[..., i, 2, None] * sl)[..., :, None])
    lon = xp.atan2(e[1], e[0])
    lat = xp.atan2(e[2], xp.sqrt(e[0] * e[0] + e[1] * e[1]))
    x = (lon + math.pi) * (W / (2 * math.pi)) - 0.5
    y = (math.pi / 2 - lat) * (H / math.pi) - 0.5
    # canonical for the sphere boundary: y is in [-0.5, H - 0.5] already, x goes to [0, W]
    x = xp.where(x < 0, x + W, x)
    return x, y


def rotated_positions(R: Any, H: int, W: int, Ho: int, Wo: int) -> tuple[Any, Any]:
    """Source positions `(x, y)`, each `(*B, Ho, Wo)`, of the view rotated by `R (*B, 3, 3)`.

    The positions are canonical for the sphere boundary (`x ∈ [0, W]`, `y ∈ [−0.5, H − 0.5]`).

    Computed in `R`'s namespace, device and dtype (torch keeps autograd through `R`).
    """
    xp = array_namespace(R)
    like = R if is_torch(R) else None
    dt = R.dtype
    lon = column_longitudes(Wo, like=like, dtype=dt)
    lat = row_latitudes(Ho, like=like, dtype=dt)
    ct, st = xp.cos(lon), xp.sin(lon)
    cl, sl = xp.cos(lat), xp.sin(lat)
    if is_torch(R):
        return _positions_block(xp, R, cl, sl, ct, st, H, W)
    batch = R.shape[:-2]
    x = np.empty(batch + (Ho, Wo), dtype=dt)
    y = np.empty(batch + (Ho, Wo), dtype=dt)
    for r0 in range(0, Ho, _BLOCK_ROWS):
        r1 = min(Ho, r0 + _BLOCK_ROWS)
        bx, by = _positions_block(xp, R, cl[r0:r1], sl[r0:r1], ct, st, H, W)
        x[..., r0:r1, :] = bx
        y[..., r0:r1, :] = by
    return x, y
