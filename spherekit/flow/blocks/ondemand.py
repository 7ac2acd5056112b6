"""On-demand correlation lookup: the window's dot products computed when looked up, never the all-pairs volume.

RAFT's "alternate" correlation (Teed & Deng 2020, section 3.2 and the `alt_cuda_corr`
kernel), in torch. A cost-volume pyramid level `i` is
`C_i[p, q] = <f1[p], pool^i(f2)[q]> / sqrt(C)`: the 2x2 average pooling of the
second-frame dimensions commutes with the dot product, and bilinear sampling (with
any padding that copies values, the spherical geometry's seam and pole rule included)
is linear in the sampled map. So a window sample of level `i` at a position `x` is
`<f1[p], sample(pool^i(f2), x)> / sqrt(C)`: sample the pooled *features* at the
window points, then take the dot product with the query pixel's features. The level
is an `OnDemandLevel` (the query features and the pooled, padded second-frame
features), `O(C h w)` memory instead of `O((h w)^2)`; a lookup costs `O(h w C (2r+1)^2)`
per level and is computed in chunks of query pixels (`CHUNK_BYTES` of samples at a
time).

The choice between the two (`corr="auto" | "all-pairs" | "on-demand"` on every model):

* `"all-pairs"`: every level is a precomputed volume (the published code; parity fixtures);
* `"on-demand"`: every level is looked up on demand;
* `"auto"` (default): the all-pairs levels of every volume the forward builds are kept while
  their total fits `CORR_BUDGET` (256 MiB, a fixed default so that a model makes the same
  choice, and the same float rounding, on every machine); the finest levels go on demand
  first, since they are the largest (level `i` is `4^-i` of level 0). See `on_demand_levels`.

Outputs of the two paths agree to float32 rounding (the dot products are summed in another
order): tests check the lookups and every registered model's flows.

A new model opts in by building its pyramids with the geometry's
`cost_pyramid(f1, f2, L, on_demand=on_demand_levels(model.corr, ...))` (the drivers in
`spherekit.flow.models` do this); the geometry's lookups accept either kind of level.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Literal, NamedTuple

import torch
import torch.nn.functional as F

from ...errors import InputError, InputTypeError

__all__ = [
    "CORR_BUDGET",
    "CORR_MODES",
    "CHUNK_BYTES",
    "CorrMode",
    "OnDemandLevel",
    "check_corr_mode",
    "level_kinds",
    "on_demand_levels",
    "on_demand_square",
    "pooled_features",
    "window_dot",
]

CorrMode = Literal["auto", "all-pairs", "on-demand"]
CORR_MODES: tuple[CorrMode, ...] = ("auto", "all-pairs", "on-demand")
"""the correlation modes every model accepts (`corr=`)"""

CORR_BUDGET = 256 * 2**20
"""bytes of all-pairs cost volumes (every level of every volume of one forward) that `corr="auto"` keeps"""

CHUNK_BYTES = 32 * 2**20
"""bytes of sampled second-frame features an on-demand lookup holds at a time (it loops over query pixels)"""


class OnDemandLevel(NamedTuple):
    """One pyramid level looked up on demand.

    Attributes:
        query: `(B, C, h, w)` first-frame features (the rows of the cost volume).
        target: the level's second-frame features `(B, C, h_i, w_i)`, 2x2-average-pooled `i` times,
            in the form the geometry samples (a tensor, or a `spherekit.sampling.ERPStack`).
        size: `(h_i, w_i)`.
    """

    query: torch.Tensor
    target: Any
    size: tuple[int, int]


def check_corr_mode(corr: object) -> CorrMode:
    """`corr` if it is one of `CORR_MODES`, else `ValueError` (`TypeError` for a non-string)."""
    if not isinstance(corr, str):
        raise InputTypeError(f"corr must be one of {CORR_MODES}, got {type(corr).__name__} {corr!r}")
    if corr not in CORR_MODES:
        raise InputError(f"corr must be one of {CORR_MODES}, got {corr!r}")
    return corr


def _level_sizes(h: int, w: int, num_levels: int) -> list[tuple[int, int]]:
    sizes = [(h, w)]
    for _ in range(num_levels - 1):
        sizes.append((sizes[-1][0] // 2, sizes[-1][1] // 2))
    return sizes


def on_demand_levels(corr: str, batch: int, h: int, w: int, num_levels: int, volumes: int = 1,
                     budget: int = CORR_BUDGET) -> list[bool]:
    """Which pyramid levels to look up on demand (`True`), finest first.

    Args:
        corr: `"auto"`, `"all-pairs"` or `"on-demand"`.
        batch: `B`.
        h: rows of the 1/8-resolution features.
        w: their columns.
        num_levels: pyramid levels `L`.
        volumes: all-pairs volumes one forward builds (1 for planar models; 4 for the spherical
            dual-view models: each view's own and its view of the other's; 2 for the official one).
        budget: bytes the all-pairs levels of all volumes may take (`"auto"` only).

    Returns:
        `L` booleans. `"auto"`: level `i` is all-pairs when the levels `i .. L-1` of every
        volume, `4 B h w (h_i + 2)(w_i + 2)` bytes each (float32, one pixel of seam and pole
        padding), fit `budget`; so the coarse levels stay precomputed longest.

    Examples:
        >>> on_demand_levels("auto", 1, 64, 128, 4)     # 1024 x 512 panorama, one volume of 357 MiB
        [True, False, False, False]
        >>> on_demand_levels("auto", 1, 32, 64, 4, volumes=4)   # 512 x 256: 4 volumes of 23 MiB
        [False, False, False, False]
    """
    mode = check_corr_mode(corr)
    if mode != "auto":
        return [mode == "on-demand"] * num_levels
    rows = batch * h * w * volumes * 4
    flags, total = [True] * num_levels, 0
    for i, (hi, wi) in reversed(list(enumerate(_level_sizes(h, w, num_levels)))):
        total += rows * (hi + 2) * (wi + 2)
        if total > budget:
            break
        flags[i] = False
    return flags


def on_demand_square(corr: str, batch: int, rows: int, budget: int = CORR_BUDGET) -> bool:
    """Whether a `(batch, rows, rows)` float32 matrix (GMA's attention) is computed on demand.

    `"on-demand"`: always; `"all-pairs"`: never; `"auto"`: when its `4 batch rows^2` bytes exceed `budget`.
    """
    mode = check_corr_mode(corr)
    return mode == "on-demand" or (mode == "auto" and 4 * batch * rows * rows > budget)


def pooled_features(fmap2: torch.Tensor, num_levels: int) -> list[torch.Tensor]:
    """`[fmap2, pool(fmap2), ...]`: `num_levels` 2x2 average poolings (sizes floored) of `(B, C, h, w)`."""
    levels = [fmap2]
    for _ in range(num_levels - 1):
        levels.append(F.avg_pool2d(levels[-1], 2, stride=2))
    return levels


def window_dot(query: torch.Tensor, sample: Callable[[int, int], torch.Tensor], points: int) -> torch.Tensor:
    """The scaled dot products of every query pixel with its window's sampled features, in chunks.

    Args:
        query: `(B, C, h, w)` first-frame features.
        sample: `sample(start, stop)` → `(B, C, stop - start, K)`: the second-frame features
            at the `K` window points of the query pixels `start .. stop-1` (row-major over `h, w`).
        points: `K`, the window points per pixel (sizes the chunks: `CHUNK_BYTES`).

    Returns:
        `(B, h*w, K)`: `<query[p], sample[p, k]> / sqrt(C)`, as `all_pairs_correlation` scales.
    """
    B, C, h, w = query.shape
    n = h * w
    q = query.reshape(B, C, n)
    step = max(1, CHUNK_BYTES // max(1, B * C * points * query.element_size()))
    scale = torch.sqrt(torch.tensor(C).float())
    out = torch.empty(B, n, points, dtype=query.dtype, device=query.device)
    for start in range(0, n, step):
        stop = min(n, start + step)
        out[:, start:stop] = torch.einsum("bcpk,bcp->bpk", sample(start, stop), q[:, :, start:stop])
    return out.div_(scale)


def level_kinds(levels: Sequence[Any]) -> list[str]:
    """`"on-demand"` or `"all-pairs"` per level of a pyramid (for messages and tests)."""
    return ["on-demand" if isinstance(lv, OnDemandLevel) else "all-pairs" for lv in levels]
