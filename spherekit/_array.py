"""Array-backend helpers shared by every module (numpy and torch through the array API).

spherekit writes its math once against the array API standard (via
``array-api-compat``); only the sampling kernels differ per backend. This
module holds the small amount of glue: namespace lookup, dtype rules and the
argument checks that produce spherekit's error messages.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from array_api_compat import array_namespace, is_torch_array

__all__ = [
    "array_namespace",
    "is_torch",
    "float_dtype",
    "as_float",
    "asarray_like",
    "check_array",
    "check_image",
    "check_size",
    "check_positions",
    "round_to_dtype",
]


def is_torch(x: Any) -> bool:
    """True when ``x`` is a ``torch.Tensor`` (torch need not be installed)."""
    return is_torch_array(x)


def _check_type(x: Any, name: str) -> None:
    if not (isinstance(x, (np.ndarray, np.generic)) or is_torch(x)):
        raise TypeError(f"{name} must be a numpy array or a torch tensor, got {type(x).__name__}")


def float_dtype(x: Any) -> Any:
    """The floating dtype results derived from ``x`` get.

    Floating inputs keep their dtype (float16/bfloat16 become float32 for the
    geometry, which needs the precision); integer and boolean inputs give
    float64 for numpy and float32 for torch (torch's default on accelerators).
    """
    xp = array_namespace(x)
    if is_torch(x):
        import torch

        if x.dtype in (torch.float32, torch.float64):
            return x.dtype
        return torch.float32
    if x.dtype in (np.float32, np.float64):
        return x.dtype
    if x.dtype == np.float16:
        return np.dtype(np.float32)
    return xp.float64


def as_float(x: Any, dtype: Any = None) -> Any:
    """``x`` cast to ``dtype`` (default :func:`float_dtype`), without a copy when possible."""
    xp = array_namespace(x)
    dtype = float_dtype(x) if dtype is None else dtype
    if x.dtype == dtype:
        return x
    return xp.astype(x, dtype)


def asarray_like(value: Any, like: Any, dtype: Any = None) -> Any:
    """``value`` (array-like, numpy or torch) as an array of ``like``'s type and device."""
    if is_torch(like):
        import torch

        if is_torch(value):
            return value.to(device=like.device, dtype=dtype if dtype is not None else value.dtype)
        return torch.as_tensor(np.asarray(value), device=like.device, dtype=dtype)
    if is_torch(value):
        value = value.detach().cpu().numpy()
    return np.asarray(value, dtype=dtype)


def check_array(x: Any, name: str, *, min_ndim: int = 0, last_dims: tuple[int | None, ...] = ()) -> None:
    """Raise ``TypeError``/``ValueError`` unless ``x`` is an array of the expected shape.

    Args:
        x: the value to check.
        name: argument name used in the message.
        min_ndim: minimum number of dimensions.
        last_dims: required trailing dimensions (``None`` = any size).
    """
    _check_type(x, name)
    shape = tuple(x.shape)
    need = max(min_ndim, len(last_dims))
    if len(shape) < need:
        raise ValueError(
            f"{name} must have at least {need} dimensions"
            + (f" ending in {_fmt(last_dims)}" if last_dims else "")
            + f", got shape {shape}"
        )
    if last_dims:
        tail = shape[len(shape) - len(last_dims):]
        if any(d is not None and d != t for d, t in zip(last_dims, tail)):
            raise ValueError(f"{name} must have shape (..., {_fmt(last_dims)[1:-1]}), got shape {shape}")


def _fmt(dims: tuple[int | None, ...]) -> str:
    return "(" + ", ".join("*" if d is None else str(d) for d in dims) + ")"


def check_positions(x: Any, y: Any, *, min_ndim: int = 0) -> None:
    """Check a pair of position arrays ``x``, ``y``: same shape, both numpy or both torch."""
    check_array(x, "x", min_ndim=min_ndim)
    check_array(y, "y", min_ndim=min_ndim)
    if tuple(x.shape) != tuple(y.shape):
        raise ValueError(f"x and y must have the same shape, got {tuple(x.shape)} and {tuple(y.shape)}")
    if is_torch(x) != is_torch(y):
        raise TypeError("x and y must both be numpy arrays or both torch tensors")


def round_to_dtype(values: Any, like: Any) -> Any:
    """Float ``values`` rounded half up and clipped into the integer dtype of ``like`` (numpy or torch)."""
    xp = array_namespace(values)
    if is_torch(like):
        import torch

        info = torch.iinfo(like.dtype)
    else:
        info = np.iinfo(like.dtype)
    return xp.astype(xp.clip(xp.floor(values + 0.5), info.min, info.max), like.dtype)


def check_image(image: Any, name: str = "image", *, channels: int | None = None) -> None:
    """Check an image-like array ``(..., C, H, W)`` with numeric (not bool/complex) dtype."""
    check_array(image, name, min_ndim=3)
    if channels is not None and image.shape[-3] != channels:
        raise ValueError(f"{name} must have {channels} channels in dimension -3, shape (..., {channels}, H, W), "
                         f"got shape {tuple(image.shape)}")
    if is_torch(image):
        if image.dtype.is_complex or str(image.dtype) == "torch.bool":
            raise TypeError(f"{name} must be a real floating or integer tensor, got dtype {image.dtype}")
    elif image.dtype.kind not in "fiu":
        raise TypeError(f"{name} must be a real floating or integer array, got dtype {image.dtype}")
    if image.shape[-1] < 1 or image.shape[-2] < 1:
        raise ValueError(f"{name} must have non-empty H and W, got shape {tuple(image.shape)}")


def check_size(H: Any, W: Any, names: tuple[str, str] = ("H", "W")) -> tuple[int, int]:
    """Validate an image size and return it as Python ints."""
    out = []
    for v, n in zip((H, W), names):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise TypeError(f"{n} must be an int, got {type(v).__name__}")
        if v < 1:
            raise ValueError(f"{n} must be >= 1, got {v}")
        out.append(int(v))
    return out[0], out[1]
