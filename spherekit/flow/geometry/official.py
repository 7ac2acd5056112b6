"""The published geometry of RAFT and PriOr-RAFT, reproduced quirks and all (`geometry="official"`).

This module is a reproduction of the official code, kept apart from spherekit's
geometry on purpose: it exists so that official checkpoints give the official
numbers (on the fixtures made by the official PriOr-RAFT code every output
matches to 0.0 px). Every function follows the float32 operation order of the
published code (princeton-vl/RAFT `core`; longliangLiu/PriOr-Flow
`PriOr-RAFT/core`) and keeps its known behaviours:

* RAFT's `bilinear_sampler` normalises pixel positions by `W - 1` and `H - 1`
  with zero padding: nothing wraps at the seam;
* PriOr-RAFT's samplers wrap `x` with `x % W` but then normalise the same way,
  so `x ∈ (W-1, W)` and `y` outside `[0, H-1]` are blended with zeros (the
  *seam gap*);
* flows and coordinate maps are moved between views by bilinear resampling of
  pixel coordinates (wrong near the target view's poles);
* flow end points are clamped to rows `[-0.5, H-0.5]`;
* the cross-view cost lookup is misindexed (see `official_cross_lookup`).

`OfficialRAFTGeometry` and `OfficialPriorGeometry` are the `Geometry` objects of
`geometry="official"` for planar and dual-branch models. spherekit's own, exact
geometry is `spherekit.flow.geometry.spherical.SphericalGeometry`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import torch
import torch.nn.functional as F

from ..._cache import LRUCache
from ...errors import InputError
from ..blocks.corr import all_pairs_correlation, build_pyramid, window_offsets
from ..blocks.layers import convex_upsample
from ..blocks.ondemand import OnDemandLevel, pooled_features, window_dot
from .base import VIEWS, Geometry, View, resolve_view

__all__ = [
    "official_rotation",
    "official_rotation_x",
    "plane_grid",
    "official_samplegrid",
    "raft_bilinear_sampler",
    "seam_gap_sampler",
    "cycle_grid_sample",
    "flow2endpoint",
    "u_clip",
    "official_img_rotate",
    "official_flo_rotate",
    "OfficialViewGrids",
    "official_view_grids",
    "official_lookup",
    "official_cross_lookup",
    "OfficialRAFTGeometry",
    "OfficialPriorGeometry",
]

#: the official sample grids of a view pair, per batch, size, device and view
_GRIDS: LRUCache[OfficialViewGrids] = LRUCache(8)


def official_rotation(theta_list: tuple[float, float, float], device: torch.device | str = "cpu") -> torch.Tensor:
    """`generate_rotation_metrix(theta_list=[z, y, x])` in float32: `Rz(z) Ry(y) Rx(x)`.

    `cos(±π/2)` is the float32 value `-4.37e-8`, as in the official code.
    """
    R = torch.eye(3)
    for axis, t in zip("zyx", theta_list, strict=True):
        c = torch.cos(torch.tensor(t)).float()
        s = torch.sin(torch.tensor(t)).float()
        if axis == "x":
            M = torch.tensor([[1, 0, 0], [0, c, -s], [0, s, c]])
        elif axis == "y":
            M = torch.tensor([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        else:
            M = torch.tensor([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        R = R @ M
    return R.to(device)


def official_rotation_x(theta: float, device: torch.device | str = "cpu") -> torch.Tensor:
    """`generate_rotation_metrix(theta_list=[0, 0, theta])`: `official_rotation((0, 0, theta))`."""
    return official_rotation((0.0, 0.0, theta), device)


def plane_grid(B: int, H: int, W: int, device: torch.device | str) -> torch.Tensor:
    """`(B, 2, H, W)` float32 grid: channel 0 = column index, channel 1 = row index."""
    xx = torch.arange(0, W, device=device).view(1, -1).repeat(H, 1)
    yy = torch.arange(0, H, device=device).view(-1, 1).repeat(1, W)
    grid = torch.stack([xx, yy], 0).float()
    return grid[None].repeat(B, 1, 1, 1)


def _diverge_zero(x: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    near_zero = x.abs() < eps
    return x + torch.sign(x) * near_zero * eps


def official_samplegrid(B: int, H: int, W: int, R: torch.Tensor) -> torch.Tensor:
    """`generate_samplegrid`: `grid[q] = project(R @ unproject(q))`, `(B, 2, H, W)` float32 (m, n)."""
    g = plane_grid(B, H, W, R.device)
    m, n = g[:, 0], g[:, 1]
    theta = ((m + 0.5) / W - 0.5) * 2 * np.pi
    phi = (0.5 - (n + 0.5) / H) * np.pi
    theta, phi = theta.unsqueeze(1), phi.unsqueeze(1)
    cart = torch.cat([torch.cos(phi) * torch.cos(theta), torch.cos(phi) * torch.sin(theta), torch.sin(phi)], 1)
    cart = torch.matmul(R.view(1, 1, 1, 3, 3), cart.permute(0, 2, 3, 1).unsqueeze(4)).squeeze(4).permute(0, 3, 1, 2)
    x, y, z = cart[:, 0], cart[:, 1], cart[:, 2]
    phi_w = torch.arcsin(z)
    theta_w = torch.atan2(_diverge_zero(y), _diverge_zero(x))
    mm = (theta_w / (2 * np.pi) + 0.5) * W - 0.5
    nn_ = (0.5 - phi_w / np.pi) * H - 0.5
    return torch.cat([mm.unsqueeze(1), nn_.unsqueeze(1)], 1)


def raft_bilinear_sampler(img: torch.Tensor, coords: torch.Tensor) -> torch.Tensor:
    """RAFT's `bilinear_sampler`: `grid_sample(align_corners=True)` of pixel positions, zero padding, no wrap.

    Args:
        img: `(N, C, H, W)`.
        coords: `(N, Ho, Wo, 2)` pixel coordinates (x, y).
    """
    H, W = img.shape[-2:]
    xg, yg = coords.split([1, 1], dim=-1)
    grid = torch.cat([2 * xg / (W - 1) - 1, 2 * yg / (H - 1) - 1], dim=-1)
    return F.grid_sample(img, grid, align_corners=True)


def seam_gap_sampler(img: torch.Tensor, coords: torch.Tensor) -> torch.Tensor:
    """`cycle_bilinear_sampler` / `bilinear_sampler` of the official code.

    Args:
        img: `(N, C, H, W)`.
        coords: `(N, Ho, Wo, 2)` pixel coordinates (x, y).

    Returns:
        `(N, C, Ho, Wo)`: `x % W` then `grid_sample(align_corners=True)` with
        zero padding (the seam gap `x ∈ (W-1, W)` fades to zero).
    """
    H, W = img.shape[-2:]
    xgrid, ygrid = coords.split([1, 1], dim=-1)
    xgrid = xgrid % W
    xgrid = 2 * xgrid / (W - 1) - 1
    ygrid = 2 * ygrid / (H - 1) - 1
    grid = torch.cat([xgrid, ygrid], dim=-1)
    return F.grid_sample(img, grid, align_corners=True)


def cycle_grid_sample(input_tensor: torch.Tensor, grid: torch.Tensor, is_grid: bool = False) -> torch.Tensor:
    """The official gather-based `cycle_grid_sample` (x wraps, y clamps), without its in-place side effect.

    Args:
        input_tensor: `(B, C, H, W)`.
        grid: `(B, 2, Hg, Wg)` pixel positions (x, y).
        is_grid: `input_tensor` is a coordinate map: its x channel is unwrapped
            relative to the first corner before blending.
    """
    B, C, H, W = input_tensor.shape
    _, _, Hg, Wg = grid.shape
    inp = input_tensor.reshape(B, C, -1)
    grid = grid.reshape(B, 2, -1).clone()
    grid[:, 0, :] = grid[:, 0, :] % W
    grid_floor = grid.floor()
    w = grid - grid_floor
    grid_floor = grid_floor.long()
    xw, yw = w[:, 0, :], w[:, 1, :]
    wa = ((1 - xw) * (1 - yw)).unsqueeze(1)
    wb = ((1 - xw) * yw).unsqueeze(1)
    wc = (xw * (1 - yw)).unsqueeze(1)
    wd = (xw * yw).unsqueeze(1)
    x0 = grid_floor[:, 0, :]
    x1 = (x0 + 1) % W
    x0 = x0 % W
    y0 = grid_floor[:, 1, :]
    y1 = torch.clamp(y0 + 1, min=0, max=H - 1) * W
    y0 = torch.clamp(y0, min=0, max=H - 1) * W

    def gather(idx: torch.Tensor) -> torch.Tensor:
        return torch.gather(inp, 2, idx.unsqueeze(1).repeat(1, C, 1))

    Ia, Ib, Ic, Id = gather(y0 + x0), gather(y1 + x0), gather(y0 + x1), gather(y1 + x1)
    if is_grid:
        am = Ia[:, 0, :]
        Ib = torch.cat([(am + ((Ib[:, 0, :] - am) + W / 2) % W - W / 2).unsqueeze(1), Ib[:, 1:]], 1)
        Ic = torch.cat([(am + ((Ic[:, 0, :] - am) + W / 2) % W - W / 2).unsqueeze(1), Ic[:, 1:]], 1)
        Id = torch.cat([(am + ((Id[:, 0, :] - am) + W / 2) % W - W / 2).unsqueeze(1), Id[:, 1:]], 1)
    out = wa * Ia + wb * Ib + wc * Ic + wd * Id
    return out.reshape(B, C, Hg, Wg).contiguous()


def flow2endpoint(start: torch.Tensor, flow: torch.Tensor) -> torch.Tensor:
    """End points `start + flow`: `x → (x + 0.5) % W - 0.5`, `y` clamped to `[-0.5, H - 0.5]`."""
    _, _, H, W = start.shape
    end = start + flow
    e0 = (end[:, 0] + 0.5) % W - 0.5
    e1 = torch.clamp(end[:, 1], min=-0.5, max=H - 0.5)
    return torch.cat([e0.unsqueeze(1), e1.unsqueeze(1)], 1)


def u_clip(u: torch.Tensor) -> torch.Tensor:
    """Wrap horizontal flow `(B, H, W)` into `[-W/2, W/2)`."""
    W = u.shape[-1]
    return (u + W / 2) % W - W / 2


def official_img_rotate(image: torch.Tensor, sample_grid: torch.Tensor) -> torch.Tensor:
    """`img_rotate`: `out[q] = image(sample_grid[q])` with the seam-gap sampler."""
    return seam_gap_sampler(image, sample_grid.permute(0, 2, 3, 1))


def official_flo_rotate(flow: torch.Tensor, grid_w2c: torch.Tensor, grid_c2w: torch.Tensor) -> torch.Tensor:
    """`flo_rotate`: move a flow `(B, 2, H, W)` to the other view by resampling coordinates.

    Args:
        flow: flow in the source view, pixels.
        grid_w2c: source pixel → target position (`generate_samplegrid(R.T)`).
        grid_c2w: target pixel → source position (`generate_samplegrid(R)`).
    """
    B, _, H, W = flow.shape
    start = plane_grid(B, H, W, flow.device)
    end = flow2endpoint(start, flow)
    end_c = cycle_grid_sample(grid_w2c, end, is_grid=True)
    flow_c = end_c - grid_w2c
    flow_c = torch.cat([u_clip(flow_c[:, 0]).unsqueeze(1), flow_c[:, 1:]], 1)
    return cycle_grid_sample(flow_c, grid_c2w, is_grid=False)


class OfficialViewGrids(NamedTuple):
    """The sample grids the official forward builds at one size (`A` = primitive, `B` = second view).

    `a2b`: B pixel → A position (rotates the images, and the flows with `a2b_w2c`).
    `a2b_w2c`: A pixel → B position (`generate_samplegrid(R.T)`).
    `b2a` / `b2a_w2c`: the same for the opposite angles (B → A).
    """

    a2b: torch.Tensor
    a2b_w2c: torch.Tensor
    b2a: torch.Tensor
    b2a_w2c: torch.Tensor


def official_view_grids(B: int, H: int, W: int, device: torch.device | str,
                        theta_list: tuple[float, float, float] = VIEWS["x90"]) -> OfficialViewGrids:
    """The `OfficialViewGrids` of a view pair at size `H x W`, as the official forward builds them.

    `theta_list` is the angle list of A → B (`[0, 0, -π/2]` in the official code); B → A uses
    the negated angles, not the transpose (single-axis rotations: the same rotation, other rounding).
    """
    r_a2b = official_rotation(theta_list, device)
    r_b2a = official_rotation(tuple(-t if t else 0.0 for t in theta_list), device)  # type: ignore[arg-type]
    return OfficialViewGrids(
        a2b=official_samplegrid(B, H, W, r_a2b),
        a2b_w2c=official_samplegrid(B, H, W, r_a2b.T),
        b2a=official_samplegrid(B, H, W, r_b2a),
        b2a_w2c=official_samplegrid(B, H, W, r_b2a.T),
    )


def official_lookup(pyramid: list[torch.Tensor], coords: torch.Tensor, radius: int, sampler: Any) -> torch.Tensor:
    """RAFT's `CorrBlock.__call__` (and the own-view half of PriOr's `DCCL`) with the given pixel `sampler`.

    Args:
        pyramid: levels `(B*h*w, 1, h_i, w_i)` (`spherekit.flow.blocks.corr.build_pyramid`) or
            `OnDemandLevel`s (`spherekit.flow.blocks.ondemand`; the same samples, computed on demand).
        coords: `(B, 2, h, w)` end points (1/8-resolution pixels); level `i` reads `coords / 2**i`.
        radius: window radius `r`.
        sampler: `raft_bilinear_sampler` (RAFT) or `seam_gap_sampler` (PriOr-RAFT).

    Returns:
        `(B, L*(2r+1)^2, h, w)` float32.
    """
    B, _, h, w = coords.shape
    n = B * h * w
    c = coords.permute(0, 2, 3, 1).reshape(n, 1, 2)
    k = 2 * radius + 1
    out = []
    for i, level in enumerate(pyramid):
        pts = (c.view(n, 1, 1, 2) / 2**i) + window_offsets(radius, coords.device).view(1, k, k, 2)
        if isinstance(level, OnDemandLevel):
            out.append(_on_demand_samples(level, pts.view(B, h * w, k * k, 2), sampler).view(B, h, w, k * k))
        else:
            out.append(sampler(level, pts).reshape(B, h, w, k * k))
    return torch.cat(out, dim=-1).permute(0, 3, 1, 2).contiguous().float()


def _on_demand_samples(level: OnDemandLevel, pts: torch.Tensor, sampler: Any) -> torch.Tensor:
    """What `sampler(volume_level, pts)` reads, from an on-demand level: `pts (B, h*w, K, 2)` → `(B, h*w, K)`."""
    K = pts.shape[2]
    return window_dot(level.query, lambda a, b: sampler(level.target, pts[:, a:b]), K)


def official_cross_lookup(
    coords: torch.Tensor,
    pyramid_other: list[torch.Tensor],
    grid_self_to_other: torch.Tensor,
    grid_resample: torch.Tensor,
    radius: int = 4,
) -> torch.Tensor:
    """The cross-view half of the official `DCCL.__call__`.

    It is misindexed: row `k` of the other view's pyramid (a pixel of the OTHER view) is
    read at window positions derived from THIS view's pixel `k`, mapped through
    `grid_self_to_other` (which, at levels `>= 1`, is indexed with level-`i` coordinates as
    if they were level-0 ones), and the per-pixel result is then resampled to this view with
    `grid_resample`.

    Args:
        coords: `(B, 2, h, w)` current end points (this view, 1/8 resolution).
        pyramid_other: the other view's cost-volume pyramid `(B*h*w, 1, h_i, w_i)` (or `OnDemandLevel`s).
        grid_self_to_other: `(B, 2, h, w)` this-view pixel → other-view position.
        grid_resample: `(B, 2, h, w)` this-view pixel → other-view position (the final resampling).
        radius: window radius.

    Returns:
        `(B, L*(2r+1)^2, h, w)` float32.
    """
    r = radius
    k = 2 * r + 1
    c = coords.permute(0, 2, 3, 1)
    batch, h1, w1, _ = c.shape
    delta = window_offsets(r, coords.device).view(1, k, k, 2)
    out = []
    for i in range(len(pyramid_other)):
        pts = (c.reshape(batch * h1 * w1, 1, 1, 2) / 2**i + delta).reshape(batch, h1 * w1, k * k, 2)
        pts_other = seam_gap_sampler(grid_self_to_other, pts).reshape(batch, 2, h1 * w1, k * k)
        pts_other = pts_other.permute(0, 2, 3, 1).reshape(batch * h1 * w1, k, k, 2)
        level = pyramid_other[i]
        if isinstance(level, OnDemandLevel):  # row k of the other view's volume: its pixel k's features
            sampled = _on_demand_samples(level, pts_other.view(batch, h1 * w1, k * k, 2), seam_gap_sampler)
        else:
            sampled = seam_gap_sampler(level, pts_other)
        corr = sampled.view(batch, h1, w1, -1).permute(0, 3, 1, 2)
        corr = official_img_rotate(corr, grid_resample)
        out.append(corr.permute(0, 2, 3, 1).reshape(batch, h1, w1, -1))
    return torch.cat(out, dim=-1).permute(0, 3, 1, 2).contiguous().float()


class OfficialRAFTGeometry(Geometry):
    """princeton-vl/RAFT's geometry (planar models): zero padding, `raft_bilinear_sampler` lookups, zero-padded upsampling.

    What the FlyingThings checkpoints of RAFT (and GMA, SKFlow) were trained with.
    Needs `H`, `W >= 128`: the 1/64-resolution level's sampler divides by `rows - 1`.
    """

    name = "official"
    circular = False
    min_size = 128

    def cost_pyramid(self, fmap1: torch.Tensor, fmap2: torch.Tensor, num_levels: int,
                     on_demand: Sequence[bool] | None = None) -> list[torch.Tensor | OnDemandLevel]:
        if on_demand is not None and any(on_demand):
            B, _, h, w = fmap1.shape
            levels: list[torch.Tensor | OnDemandLevel] = []
            for f, lazy in zip(pooled_features(fmap2, num_levels), on_demand, strict=True):
                size = (int(f.shape[-2]), int(f.shape[-1]))
                levels.append(OnDemandLevel(fmap1, f, size) if lazy else
                              all_pairs_correlation(fmap1, f).reshape(B * h * w, 1, *size))
            return levels
        pyramid: list[torch.Tensor | OnDemandLevel] = [*build_pyramid(all_pairs_correlation(fmap1, fmap2), num_levels)]
        return pyramid

    def lookup(self, pyramid: list[torch.Tensor], coords: torch.Tensor, radius: int) -> torch.Tensor:
        return official_lookup(pyramid, coords, radius, raft_bilinear_sampler)

    def upsample(self, flow: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return convex_upsample(flow, mask)


class OfficialPriorGeometry(OfficialRAFTGeometry):
    """PriOr-RAFT's published geometry (dual-branch models), a reproduction of longliangLiu/PriOr-Flow.

    The seam-gap sampler for every lookup and warp, the misindexed cross-view lookup,
    bilinear resampling of flows and coordinate maps between the views, end-point
    clamping; zero padding everywhere. Second views: the named ones only (the official
    code builds its grids from angle lists).
    """

    def lookup(self, pyramid: list[torch.Tensor], coords: torch.Tensor, radius: int) -> torch.Tensor:
        return official_lookup(pyramid, coords, radius, seam_gap_sampler)

    def check_view(self, view: str | View | Any) -> View:
        v = resolve_view(view)
        if v.angles is None:
            raise InputError(f"the official geometry builds its grids from angle lists: view must be one of "
                             f"{tuple(VIEWS)}, got a rotation matrix")
        return v

    def grids(self, batch: int, H: int, W: int, device: torch.device | str, view: View) -> OfficialViewGrids:
        """The official sample grids at `H x W` (cached per batch size, size, device and view)."""
        angles = self.check_view(view).angles
        key = (batch, H, W, str(device), angles)
        return _GRIDS.get(key, lambda: official_view_grids(batch, H, W, device, angles))  # type: ignore[arg-type]

    def _grids_of(self, t: torch.Tensor, view: View) -> OfficialViewGrids:
        return self.grids(t.shape[0], t.shape[-2], t.shape[-1], t.device, view)

    def rotate_images(self, images: torch.Tensor, view: View) -> torch.Tensor:
        return official_img_rotate(images, self._grids_of(images, view).a2b)

    def flow_to_second(self, flow: torch.Tensor, view: View) -> torch.Tensor:
        g = self._grids_of(flow, view)
        return official_flo_rotate(flow, g.a2b_w2c, g.a2b)

    def flow_to_first(self, flow: torch.Tensor, view: View) -> torch.Tensor:
        g = self._grids_of(flow, view)
        return official_flo_rotate(flow, g.b2a_w2c, g.b2a)

    def warp_source(self, fmap: torch.Tensor) -> torch.Tensor:
        return fmap

    def warp(self, source: torch.Tensor, coords: torch.Tensor) -> torch.Tensor:
        return seam_gap_sampler(source, coords.permute(0, 2, 3, 1))

    def cross_pyramids(self, fmaps: tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor],
                       pyramids: tuple[Any, Any], num_levels: int, view: View,
                       on_demand: Sequence[bool] | None = None) -> tuple[Any, Any]:
        return pyramids[1], pyramids[0]  # each branch reads the other view's own pyramid

    def cross_lookup(self, coords: torch.Tensor, cross: Any, radius: int, view: View,
                     second: bool) -> torch.Tensor:
        g = self._grids_of(coords, view)
        if second:
            return official_cross_lookup(coords, cross, g.b2a_w2c, g.a2b, radius)
        return official_cross_lookup(coords, cross, g.a2b_w2c, g.b2a, radius)

    def second_view_ground_truth(self, flow: torch.Tensor, valid: torch.Tensor | None,
                                 view: View) -> tuple[torch.Tensor, torch.Tensor]:
        """The official `flo_A2B` at full resolution and `valid_B = |du|, |dv| < 1000` (the mask `valid` is ignored)."""
        fb = self.flow_to_second(flow.float(), view)
        return fb, ((fb[:, 0].abs() < 1000) & (fb[:, 1].abs() < 1000)).float()
