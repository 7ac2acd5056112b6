"""The flow networks' geometry: one object instead of a `geometry` string, and the second view of dual-branch models.

A RAFT-like network is the same convolutions in every geometry; what depends on
the sphere is a small set of operations, which a `Geometry` provides:

| operation | planar models (RAFT, GMA, ...) | dual-branch models (PriOr) |
|---|---|---|
| padding of every convolution | `circular` | `circular` |
| cost-volume pyramid and its windowed lookup | `cost_pyramid`, `lookup` | both, per view |
| convex upsampling of the 1/8-resolution flow | `upsample` | `upsample` |
| the second view of the images and flows | | `rotate_images`, `flow_to_second`, `flow_to_first` |
| the feature warps of the confidences | | `warp_source`, `warp` |
| the cross-view cost lookup (DCCL) | | `cross_pyramids`, `cross_lookup` |
| the second view's ground truth | | `second_view_ground_truth` |

Two families implement it: `SphericalGeometry` (`spherekit.flow.geometry.base.spherical`, built
only from spherekit's public sampling, rotation and flow-field functions) and the
reproductions of the published code (`spherekit.flow.geometry.base.official`:
`OfficialRAFTGeometry`, `OfficialPriorGeometry`). A model accepts
`geometry="spherical"`, `"official"` or an instance; `resolve_geometry` is the one
place where the names are checked ("official" means the model's own published
code; `spherekit.flow.geometry.base`). Everything that depends only on sizes, device and dtype (grids, padding
maps, conversion plans) is built once and kept in bounded caches (`LRUCache`).

The second view of a dual-branch model, `View`, is view A rotated by a rotation
`R`: `B(d) = A(R · d)` for every ray `d` of view B (`spherekit.rotate_erp(A, R)`).
The named views are those of the PriOr paper (Table 4), as the official code
builds them (`theta_list` of `generate_rotation_metrix`, applied `z`, `y`, `x`):

| name | rotation | official angle list (A → B) |
|---|---|---|
| `"x90"` (default, orthogonal) | `rotation_x(-90°)` = `spherekit.R_ORTHO` | `[0, 0, -π/2]` |
| `"x45"` (semi-orthogonal) | `rotation_x(-45°)` | `[0, 0, -π/4]` |
| `"y90"` | `rotation_y(-90°)` | `[0, -π/2, 0]` |
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, cast

import numpy as np
import torch

from ...errors import InputError, InputTypeError
from ...rotations import rotation_like, rotation_x, rotation_y, rotation_z

__all__ = ["GEOMETRIES", "VIEWS", "Geometry", "View", "resolve_view"]

GEOMETRIES = ("spherical", "official")
"""the geometry names every model accepts"""

VIEWS: dict[str, tuple[float, float, float]] = {
    "x90": (0.0, 0.0, -math.pi / 2),
    "x45": (0.0, 0.0, -math.pi / 4),
    "y90": (0.0, -math.pi / 2, 0.0),
}
"""the named second views: official angle lists `(z, y, x)` in radians, view A → view B"""


@dataclass(frozen=True, eq=False)
class View:
    """The second view of a dual-branch model: `B(d) = A(matrix · d)`.

    Attributes:
        name: `"x90"`, `"x45"`, `"y90"`, or `None` for a rotation given as a matrix.
        matrix: `(3, 3)` float64 rotation (read-only).
        angles: the official angle list `(z, y, x)` of a named view (A → B; B → A negates it), else `None`.
    """

    name: str | None
    matrix: np.ndarray = field(repr=False)
    angles: tuple[float, float, float] | None = None

    def __eq__(self, other: object) -> bool:
        return isinstance(other, View) and self.name == other.name and bool(np.array_equal(self.matrix, other.matrix))

    def __hash__(self) -> int:
        return hash((self.name, self.matrix.tobytes()))

    @property
    def key(self) -> bytes:
        """Hashable identity for caches."""
        return self.matrix.tobytes()


def _euler_zyx(angles: tuple[float, float, float]) -> np.ndarray:
    z, y, x = angles
    return np.asarray(rotation_z(z) @ rotation_y(y) @ rotation_x(x), dtype=np.float64)


def resolve_view(view: str | View | Any) -> View:
    """A `View` from a name (`"x90"`, `"x45"`, `"y90"`), a `(3, 3)` rotation (numpy, torch, lists) or a `View`.

    Returns:
        The view (`view` itself when it is one).

    Examples:
        >>> import numpy as np, spherekit as sk
        >>> v = resolve_view("x90")
        >>> bool(np.allclose(v.matrix, sk.R_ORTHO)), v.angles[2] == -np.pi / 2
        (True, True)
    """
    if isinstance(view, View):
        return view
    if isinstance(view, str):
        if view not in VIEWS:
            raise InputError(f"view must be one of {tuple(VIEWS)} or a (3, 3) rotation, got {view!r}")
        m = _euler_zyx(VIEWS[view])
        m.setflags(write=False)
        return View(view, m, VIEWS[view])
    m = np.array(rotation_like(view, dtype=np.float64, name="view", batch=False))  # a copy, made read-only below
    m.setflags(write=False)
    return View(None, m)


class Geometry(ABC):
    """What a RAFT-like flow network does that depends on the sphere (see the module docstring).

    Subclasses set `name` (`"spherical"` or `"official"`), `circular` (circular horizontal
    padding of every `ERPConv2d`) and `min_size` (smallest `H`, `W`). Two geometries are equal
    when they are of the same type (and so have the same `name`); a geometry is never equal to a
    string: compare names (`model.geometry.name == "spherical"`).

    Shapes: images `(B, 3, H, W)`; features `(B, C, h, w)` at 1/8 resolution; end points
    `coords (B, 2, h, w)` in 1/8-resolution pixels (channel 0 = x); lookups
    `(B, L (2r+1)^2, h, w)`, level-major, then x offset, then y offset (RAFT's order).
    """

    name: ClassVar[str]
    circular: ClassVar[bool]
    min_size: ClassVar[int]
    cross_volumes: ClassVar[int] = 0
    """all-pairs volumes `cross_pyramids` builds besides the two views' own (sizes `corr="auto"`'s choice)"""

    # ------------------------------------------------------------------ identity
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Geometry):
            return NotImplemented
        return type(other) is type(self) and other.name == self.name

    def __hash__(self) -> int:
        return hash((type(self), self.name))

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"

    def __str__(self) -> str:
        return self.name

    # ------------------------------------------------------------------ inputs
    def check_pair(self, image1: object, image2: object) -> None:
        """Validate an image pair `(B, 3, H, W)`: floating tensors, equal shapes, `H`, `W` multiples of 8 >= `min_size`."""
        for name, im in (("image1", image1), ("image2", image2)):
            if not isinstance(im, torch.Tensor):
                raise InputTypeError(f"{name} must be a torch.Tensor (B, 3, H, W), got {type(im).__name__}")
            if not im.is_floating_point():
                raise InputTypeError(f"{name} must be a floating tensor with values in 0..255, got dtype {im.dtype}")
            if im.dim() != 4 or im.shape[1] != 3:
                raise InputError(f"{name} must have shape (B, 3, H, W), got {tuple(im.shape)}")
        a, b = cast(torch.Tensor, image1), cast(torch.Tensor, image2)
        if a.shape != b.shape:
            raise InputError(f"image1 and image2 must have the same shape, got {tuple(a.shape)} and {tuple(b.shape)}")
        B, _, H, W = a.shape
        if B < 1:
            raise InputError(f"image1 must hold at least one image, got batch size {B}")
        m = self.min_size
        if H % 8 or W % 8 or H < m or W < m:
            raise InputError(
                f"image size must be a multiple of 8 and at least {m}x{m} for geometry={self.name!r} "
                f"(the 1/64-resolution pyramid level needs {m // 64} row(s)); got H={H}, W={W}")

    # ------------------------------------------------------------------ planar models
    @abstractmethod
    def cost_pyramid(self, fmap1: torch.Tensor, fmap2: torch.Tensor, num_levels: int,
                     on_demand: Sequence[bool] | None = None) -> Any:
        """The cost volume of `fmap1`, `fmap2` `(B, C, h, w)` and its pooled levels, ready for `lookup`.

        `on_demand[i]` (default all `False`): level `i` is an `OnDemandLevel`
        (`spherekit.flow.blocks.ondemand`), looked up without its all-pairs volume.
        """

    @abstractmethod
    def lookup(self, pyramid: Any, coords: torch.Tensor, radius: int) -> torch.Tensor:
        """Windows of radius `radius` around the end points `coords` at every level → `(B, L (2r+1)^2, h, w)` float32."""

    @abstractmethod
    def upsample(self, flow: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """RAFT's convex upsampling of `flow (B, 2, h, w)` with mask logits `(B, 576, h, w)` → `(B, 2, 8h, 8w)` pixels."""

    # ------------------------------------------------------------------ dual-branch models
    def check_view(self, view: str | View | Any) -> View:
        """The `View` this geometry runs (raises `ValueError` for one it cannot express)."""
        return resolve_view(view)

    def _no_second_view(self) -> Any:
        raise InputError(f"{type(self).__name__} reproduces a single-view network and has no second view")

    def rotate_images(self, images: torch.Tensor, view: View) -> torch.Tensor:
        """Images `(B, C, H, W)` of view A seen in view B."""
        return self._no_second_view()

    def flow_to_second(self, flow: torch.Tensor, view: View) -> torch.Tensor:
        """A flow `(B, 2, h, w)` of view A expressed in view B (pixels of that size)."""
        return self._no_second_view()

    def flow_to_first(self, flow: torch.Tensor, view: View) -> torch.Tensor:
        """A flow `(B, 2, h, w)` of view B expressed in view A."""
        return self._no_second_view()

    def warp_source(self, fmap: torch.Tensor) -> Any:
        """`fmap (B, C, h, w)` prepared for repeated `warp` calls."""
        return self._no_second_view()

    def warp(self, source: Any, coords: torch.Tensor) -> torch.Tensor:
        """The features of `warp_source(fmap)` sampled at `coords (B, 2, h, w)` → `(B, C, h, w)`."""
        return self._no_second_view()

    def cross_pyramids(self, fmaps: tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor],
                       pyramids: tuple[Any, Any], num_levels: int, view: View,
                       on_demand: Sequence[bool] | None = None) -> tuple[Any, Any]:
        """What `cross_lookup` reads for each branch, from the features `(f1_A, f2_A, f1_B, f2_B)` and own pyramids."""
        return self._no_second_view()

    def cross_lookup(self, coords: torch.Tensor, cross: Any, radius: int, view: View, second: bool) -> torch.Tensor:
        """The other view's costs at this branch's windows (DCCL): `coords` of view B if `second`, else of view A."""
        return self._no_second_view()

    def second_view_ground_truth(self, flow: torch.Tensor, valid: torch.Tensor | None,
                                 view: View) -> tuple[torch.Tensor, torch.Tensor]:
        """The ground truth `(B, 2, H, W)` of view A in view B and its mask `(B, H, W)` (float, 1 = valid)."""
        return self._no_second_view()
