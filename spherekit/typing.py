"""Type aliases of spherekit's public signatures.

spherekit functions take numpy arrays and torch tensors alike and dispatch at run time (torch
is an optional dependency), so the array aliases name what a parameter holds for the reader;
to a type checker they are `Any`. The mode, boundary, kernel, layout and endpoint names are
`Literal` types and are checked.

Examples:
    >>> from spherekit.typing import Array, Mode
    >>> def blur(image: Array, mode: Mode = "bilinear") -> Array: ...
"""

from __future__ import annotations

from typing import Any, Literal, TypeAlias

__all__ = ["Array", "ArrayLike", "RotationLike", "DType", "Mode", "Boundary", "Kernel", "ChannelAxis",
           "CubeLayout", "CubeImageLayout", "Endpoint"]

Array: TypeAlias = Any
"""a numpy array or a torch tensor (the result has the input's array type, device and dtype)"""
ArrayLike: TypeAlias = Any
"""an `Array`, or nested lists / tuples of numbers (converted with `numpy.asarray`)"""
RotationLike: TypeAlias = Any
"""rotation matrices `(3, 3)` or batched `(*B, 3, 3)`: a numpy array, torch tensor or nested lists"""
DType: TypeAlias = Any
"""a numpy or torch dtype (`np.float32`, `torch.float64`, ...)"""

Mode: TypeAlias = Literal["nearest", "bilinear", "bicubic"]
"""interpolation of `SamplingGrid`, `rotate_erp`, `resample`, `convert_flow`, ..."""
Boundary: TypeAlias = Literal["sphere", "planar"]
"""what sampling positions outside the source mean: ERP sphere (seam wrap, pole reflection) or planar"""
Kernel: TypeAlias = Literal["auto", "numba", "numpy", "torch"]
"""the sampling implementation (`"auto"` picks the fastest correct one)"""
ChannelAxis: TypeAlias = Literal[-3, -1] | None
"""image layout: `-3` channels first `(..., C, H, W)`, `-1` channels last, `None` one channel `(..., H, W)`"""
CubeLayout: TypeAlias = Literal["stack", "list", "dict", "horizon", "dice"]
"""cubemap image layouts (see `spherekit.projections.CUBE_LAYOUTS`)"""
CubeImageLayout: TypeAlias = Literal["horizon", "dice"]
"""the layouts a `Cubemap` projection reads: one image with the faces in a cross (`"dice"`) or a row"""
Endpoint: TypeAlias = Literal["sphere", "official", "torus"]
"""how SEPE places flow endpoints beyond a pole (see `spherekit.metrics.ENDPOINTS`)"""
