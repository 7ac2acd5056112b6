"""SphereNet's convolution on ERP images (`SphereConv2d`), and the swap that puts it into a planar network.

`SphereConv2d` has the parameters of `nn.Conv2d` (same shapes, same `state_dict` keys), so a
planar network's weights load into it unchanged: SphereNet's "weight transformation" (Coors et
al., ECCV 2018). Only where the kernel reads differs: tap `(a, b)` of output pixel `(i, j)`
reads the input, bilinearly, at the position
[`sphere_kernel_positions`][spherekit.projections.sphere_kernels.sphere_kernel_positions]
gives (the kernel laid on the plane tangent to the sphere at the output pixel), across the
seam and the poles by spherekit's sampling rule. As in the public SphereNet code, the taps are
gathered into a `(k Ho) × (k Wo)` image and convolved with stride `k`.

[`to_sphere_conv`][spherekit.flow.blocks.sphere_conv.to_sphere_conv] swaps every `k×k` (`k > 1`)
convolution of a module for one, keeping its parameters: SphereNet-RAFT's encoders.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ..._cache import LRUCache
from ...errors import InputError, InputTypeError
from ...projections.sphere_kernels import sphere_kernel_positions
from ...sampling import pad_erp

__all__ = ["SphereConv2d", "to_sphere_conv"]

#: `grid_sample` grids of the gathered taps per (H, W, kernel, stride, dilation, device, dtype)
_GRIDS: LRUCache[torch.Tensor] = LRUCache(32)


def _square(value: Any, name: str) -> int:
    v = tuple(value) if isinstance(value, (tuple, list)) else (value, value)
    if len(v) != 2 or v[0] != v[1] or isinstance(v[0], bool) or not isinstance(v[0], int):
        raise InputError(f"SphereConv2d needs a square integer {name}, got {value!r}")
    return int(v[0])


def _tap_grid(H: int, W: int, k: int, s: int, d: int, like: torch.Tensor) -> torch.Tensor:
    """The `grid_sample` grid `(1, k Ho, k Wo, 2)` of the taps in the input padded by one pixel (`pad_erp`).

    Tap `(a, b)` of output `(i, j)` lands at `(k i + a, k j + b)`. The positions are canonical
    (`x ∈ [−0.5, W − 0.5)`, `y ∈ [−0.5, H − 0.5]`), so one padded pixel on every side holds
    every bilinear neighbour: across the seam, and across the pole for a tap above the first row
    centre. With `align_corners=True` the padded pixel `p` is at `2p/(n − 1) − 1`.
    """
    def build() -> torch.Tensor:
        x, y = sphere_kernel_positions(H, W, k, stride=s, dilation=d)
        Ho, Wo = x.shape[:2]
        gx = (x + 1.0) * (2.0 / (W + 1)) - 1.0
        gy = (y + 1.0) * (2.0 / (H + 1)) - 1.0
        grid = torch.from_numpy(np.stack([gx, gy], axis=-1)).permute(0, 2, 1, 3, 4).reshape(1, Ho * k, Wo * k, 2)
        return grid.to(device=like.device, dtype=like.dtype)

    return _GRIDS.get((H, W, k, s, d, str(like.device), like.dtype), build)


class SphereConv2d(nn.Conv2d):
    """A `k×k` convolution whose kernel is laid on the sphere at every output pixel (SphereNet).

    Args:
        in_channels: input channels (as `nn.Conv2d`).
        out_channels: output channels.
        kernel_size: odd `k` (square).
        stride: output pixel `(i, j)` is centred on input pixel `(stride·j, stride·i)`; the output
            is `ceil(H/stride) × ceil(W/stride)`.
        padding: there is none to choose (the sphere has no border: the taps wrap across the seam
            and continue over the poles); accepted for `nn.Conv2d` compatibility only as `None` or
            `dilation (k − 1)/2`, the padding whose planar output grid this is (`ValueError` otherwise).
        dilation: the taps' angular step in ERP pixels (one pixel: `2π/W` east, `π/H` north).
        groups: as `nn.Conv2d`.
        bias: as `nn.Conv2d`.

    `forward(x)`: `x (N, in_channels, H, W)` floating ERP maps → `(N, out_channels, ceil(H/s), ceil(W/s))`.
    A `1×1` kernel reads the pixel itself (it is `nn.Conv2d`). Differentiable in the input and the
    parameters.

    Examples:
        >>> import torch
        >>> conv = SphereConv2d(3, 8, kernel_size=3, stride=2, padding=1)
        >>> conv(torch.rand(1, 3, 16, 32)).shape
        torch.Size([1, 8, 8, 16])
    """

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int | tuple[int, int],
                 stride: int | tuple[int, int] = 1,
                 padding: int | tuple[int, int] | None = None, dilation: int | tuple[int, int] = 1, groups: int = 1,
                 bias: bool = True) -> None:
        k, s, d = _square(kernel_size, "kernel_size"), _square(stride, "stride"), _square(dilation, "dilation")
        if k < 1 or k % 2 == 0:
            raise InputError(f"SphereConv2d needs an odd kernel_size (centred on its pixel), got {kernel_size!r}")
        same = d * (k - 1) // 2
        if padding is not None and _square(padding, "padding") != same:
            raise InputError(f"SphereConv2d has the output grid of padding={same} (dilation (k - 1)/2) and no other, "
                             f"got padding={padding!r}")
        super().__init__(in_channels, out_channels, k, stride=s, padding=same, dilation=d, groups=groups, bias=bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not isinstance(x, torch.Tensor) or not x.is_floating_point():
            raise InputTypeError(f"SphereConv2d needs a floating torch.Tensor (N, C, H, W), got {type(x).__name__}"
                                 + (f" of dtype {x.dtype}" if isinstance(x, torch.Tensor) else ""))
        if x.dim() != 4 or x.shape[1] != self.in_channels:
            raise InputError(f"SphereConv2d expects (N, {self.in_channels}, H, W), got {tuple(x.shape)}")
        k, s, d = self.kernel_size[0], self.stride[0], self.dilation[0]
        if k == 1:
            return F.conv2d(x, self.weight, self.bias, s, 0, 1, self.groups)
        H, W = x.shape[-2:]
        grid = _tap_grid(H, W, k, s, d, x)
        taps = F.grid_sample(pad_erp(x, 1), grid.expand(x.shape[0], -1, -1, -1), mode="bilinear",
                             padding_mode="zeros", align_corners=True)  # (N, C, k Ho, k Wo)
        return F.conv2d(taps, self.weight, self.bias, k, 0, 1, self.groups)

    @classmethod
    def from_conv(cls, conv: nn.Conv2d) -> SphereConv2d:
        """The `SphereConv2d` with `conv`'s settings and its very parameters (shared, not copied).

        No random initialisation runs (the random stream is left as it was: a seeded network swapped
        this way has the parameters of the planar one).

        Raises:
            ValueError: a kernel that is not square and odd, or a padding other than `dilation (k − 1)/2`.
        """
        with torch.random.fork_rng(devices=[]):  # the initialisation's draws are undone
            new = cls(conv.in_channels, conv.out_channels, conv.kernel_size, conv.stride,  # type: ignore[arg-type]
                      conv.padding, conv.dilation, conv.groups, conv.bias is not None)  # type: ignore[arg-type]
        new.weight = conv.weight
        new.bias = conv.bias
        return new


def to_sphere_conv(module: nn.Module) -> nn.Module:
    """Swap, in place, every `k×k` (`k > 1`) `nn.Conv2d` in `module` for a `SphereConv2d` holding its parameters.

    The state dict keeps its keys and tensors (planar weights load either side of the swap);
    `1×1` convolutions stay (they read the pixel itself).

    Returns:
        `module`.

    Raises:
        ValueError: a convolution `SphereConv2d` cannot stand for (`SphereConv2d.from_conv`).
    """
    for name, child in list(module.named_children()):
        if isinstance(child, nn.Conv2d) and not isinstance(child, SphereConv2d) and child.kernel_size != (1, 1):
            setattr(module, name, SphereConv2d.from_conv(child))
        else:
            to_sphere_conv(child)
    return module
