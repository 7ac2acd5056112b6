"""DCCL: the Dual-Cost Collaborative Lookup of PriOr models.

For each pixel `p` of one view (primitive A or second view B) and its current end
point, DCCL looks up this view's cost-volume pyramid in a window around the end
point, and the OTHER view's costs at the same window expressed in the other view;
the caller sums the two (`(B, L (2r+1)^2, h, w)` each).

`geometry="spherical"` (spherekit): the other view's cost rows are interpolated
bilinearly at the other-view position of `p`, and every window point is mapped
exactly, at its own level's ERP grid, into the other view
(`spherekit.flow.geometry.spherical.SphericalGeometry.cross_lookup`). On cost volumes with a
known correspondence the lookup returns the exact values (tests).

`geometry="official"`: the published, misindexed lookup
(`spherekit.flow.geometry.official.official_cross_lookup`); on a synthetic cost
volume it reads positions off by a median of 5 px at 1/8 resolution.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import torch
import torch.nn as nn

from ...errors import InputError, InputTypeError
from ..geometry import resolve_geometry
from ..geometry.base import Geometry, View
from ..geometry.official import OfficialPriorGeometry
from .ondemand import CorrMode, on_demand_levels

__all__ = ["DCCL", "DCCLPyramids"]


class DCCLPyramids(NamedTuple):
    """What the lookups of both branches read: own pyramids and the other view's costs, per branch."""

    own_a: Any
    own_b: Any
    cross_a: Any
    cross_b: Any


class DCCL(nn.Module):
    """Dual-view cost lookup (no parameters).

    Args:
        num_levels: pyramid levels `L`.
        radius: window radius `r` (`(2r+1)^2` points per level).
        geometry: `"spherical"` (exact, seamless), `"official"` (published behaviour) or a `Geometry`.
        view: the second view (`"x90"`, `"x45"`, `"y90"` or a `(3, 3)` rotation; see `spherekit.flow.geometry.base`).

    Examples:
        >>> import torch
        >>> from spherekit.flow.models.base import coords_grid
        >>> dccl = DCCL()
        >>> f = torch.rand(4, 1, 16, 8, 16)                   # f1_A, f2_A, f1_B, f2_B, each (B, C, h, w)
        >>> pyramids = dccl.pyramids(*f)
        >>> own, other = dccl(coords_grid(1, 8, 16, "cpu"), pyramids, second=False)
        >>> tuple(own.shape), tuple(other.shape)
        ((1, 324, 8, 16), (1, 324, 8, 16))
    """

    def __init__(self, num_levels: int = 4, radius: int = 4, geometry: str | Geometry = "spherical",
                 view: Any = "x90") -> None:
        super().__init__()
        self.num_levels = num_levels
        self.radius = radius
        self.geometry = resolve_geometry(geometry, official=OfficialPriorGeometry)
        self.view: View = self.geometry.check_view(view)

    def pyramids(self, fmap1_a: torch.Tensor, fmap2_a: torch.Tensor, fmap1_b: torch.Tensor,
                 fmap2_b: torch.Tensor, corr: CorrMode = "all-pairs") -> DCCLPyramids:
        """The pyramids of both views' cost volumes and what each branch reads of the other's (`(B, C, h, w)` features).

        `corr`: `"all-pairs"` (default), `"on-demand"` or `"auto"` (`spherekit.flow.blocks.ondemand.on_demand_levels`,
        counting every volume of both branches).
        """
        g, L = self.geometry, self.num_levels
        B, _, h, w = fmap1_a.shape
        lazy = on_demand_levels(corr, B, h, w, L, volumes=2 + g.cross_volumes)
        own_a, own_b = g.cost_pyramid(fmap1_a, fmap2_a, L, lazy), g.cost_pyramid(fmap1_b, fmap2_b, L, lazy)
        cross_a, cross_b = g.cross_pyramids((fmap1_a, fmap2_a, fmap1_b, fmap2_b), (own_a, own_b), L, self.view, lazy)
        return DCCLPyramids(own_a, own_b, cross_a, cross_b)

    def forward(self, coords: torch.Tensor, pyramids: DCCLPyramids,
                second: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Look up both cost volumes around the end points of one branch.

        Args:
            coords: `(B, 2, h, w)` end points of this branch's pixels (1/8-res pixels of its view).
            pyramids: from `pyramids`.
            second: the branch of view B (else view A).

        Returns:
            `(corr_self, corr_other)`, each `(B, L*(2r+1)^2, h, w)` float32, both indexed by this view's
            pixels and window offsets.
        """
        if not isinstance(coords, torch.Tensor) or coords.dim() != 4 or coords.shape[1] != 2:
            raise InputError(f"coords must be a (B, 2, h, w) tensor, got {getattr(coords, 'shape', type(coords))}")
        if not isinstance(pyramids, DCCLPyramids):
            raise InputTypeError(f"pyramids must be what DCCL.pyramids returns, got {type(pyramids).__name__}")
        own, cross = (pyramids.own_b, pyramids.cross_b) if second else (pyramids.own_a, pyramids.cross_a)
        g = self.geometry
        return g.lookup(own, coords, self.radius), g.cross_lookup(coords, cross, self.radius, self.view, second)
