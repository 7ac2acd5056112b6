"""Arbitrary arguments for the fuzz suite: arrays of any shape, dtype, byte order and values, numpy or torch.

`arrays()` draws a shape (dimensions 0, 1 and small sizes), a dtype (boolean,
integers, float16/32/64, big-endian, complex, object, strings; torch float32/64,
bfloat16, float16, integers, bool, complex) and values (normal, large, with NaN,
±inf, huge finite values and -0.0 sprinkled in). The values come from a seeded
generator, so that examples are cheap and reproducible; hypothesis shrinks the
shape, dtype and seed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from hypothesis import strategies as st

#: numpy dtypes of the fuzzed arrays (integer kinds limited to those the compiled kernels already serve)
NUMPY_DTYPES = ["bool", "uint8", "uint16", "int16", "int64", "float16", "float32", "float64", ">f4", ">f8", ">i2",
                "complex64", "complex128", "object", "<U3"]
TORCH_DTYPES = ["float32", "float64", "bfloat16", "float16", "int64", "uint8", "bool", "complex64"]
#: the dtypes most calls get (two in three), so that most examples reach the computation
COMMON_DTYPES = ["float32", "float64", ">f4", "float16", "uint8", "int16"]
SPECIALS = [np.nan, np.inf, -np.inf, 1e20, -3e9, -0.0, 2.0**24 + 2]


def _values(rng: np.random.Generator, shape: tuple[int, ...], scale: float, specials: int) -> np.ndarray:
    v = rng.normal(0.0, scale, shape)
    if v.size and specials:
        idx = rng.integers(0, v.size, specials)
        v.flat[idx] = rng.choice(SPECIALS, specials)
    return v


def _cast(v: np.ndarray, dtype: str) -> np.ndarray:
    dt = np.dtype(dtype)
    with np.errstate(over="ignore", invalid="ignore"):
        return _cast_values(v, dt)


def _cast_values(v: np.ndarray, dt: np.dtype) -> np.ndarray:
    if dt.kind in "iu":
        info = np.iinfo(dt)
        v = np.clip(np.nan_to_num(np.round(v), nan=0.0, posinf=info.max, neginf=info.min), info.min, info.max)
    elif dt.kind == "c":
        return (v + 1j * v[::-1].reshape(v.shape)).astype(dt) if v.ndim else (v + 1j).astype(dt)
    elif dt.kind == "b":
        return v > 0
    return v.astype(dt)


def to_torch(a: np.ndarray, dtype: str) -> Any:
    import torch

    if dtype == "bfloat16":
        return torch.from_numpy(np.ascontiguousarray(a, np.float32)).to(torch.bfloat16)
    return torch.from_numpy(np.ascontiguousarray(_cast(a, dtype)))


@st.composite
def arrays(draw: Any, shape: Any = None, *, min_dims: int = 0, max_dims: int = 4,
           sizes: tuple[int, ...] = (0, 1, 2, 3, 5, 8), torch: bool = True, dtypes: list[str] | None = None,
           scale: float | None = None) -> Any:
    """An array: numpy (any dtype of `NUMPY_DTYPES`) or, with `torch`, sometimes a tensor.

    Args:
        shape: a fixed shape, or a strategy of shapes; default any of `min_dims..max_dims` dims of `sizes`.
        dtypes: restrict the numpy dtypes.
        scale: spread of the values (default drawn from 0.5, 10, 1000).
    """
    if shape is None:
        shape = st.lists(st.sampled_from(sizes), min_size=min_dims, max_size=max_dims).map(tuple)
    shp = tuple(draw(shape) if isinstance(shape, st.SearchStrategy) else shape)
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    v = _values(rng, shp, scale if scale is not None else draw(st.sampled_from([0.5, 10.0, 1000.0])),
                draw(st.sampled_from([0, 0, 0, 1, 3])))
    if torch and draw(st.integers(0, 3)) == 0:
        tdt = draw(st.sampled_from(TORCH_DTYPES[:4] if draw(st.booleans()) else TORCH_DTYPES))
        return to_torch(v, tdt)
    if dtypes is None:
        dtypes = COMMON_DTYPES if draw(st.integers(0, 2)) else NUMPY_DTYPES
    return _cast(v, draw(st.sampled_from(dtypes)))


def mostly(valid: Any, invalid: Any) -> Any:
    """Four times in five from `valid`, else from `invalid` (strategies, or lists to sample from)."""
    v = valid if isinstance(valid, st.SearchStrategy) else st.sampled_from(valid)
    b = invalid if isinstance(invalid, st.SearchStrategy) else st.sampled_from(invalid)
    return st.sampled_from([True, True, True, True, False]).flatmap(lambda ok: v if ok else b)


def image_shapes(channels: Any = None) -> Any:
    """Shapes `(*batch, C, H, W)` with small (also empty) batches and planes (H = 0 one time in five)."""
    c = st.sampled_from([1, 3, 2, 0]) if channels is None else st.just(channels)
    good = st.tuples(st.lists(st.sampled_from([1, 2, 0]), max_size=2), c, st.sampled_from([2, 3, 6, 1]),
                     st.sampled_from([5, 8, 2, 1])).map(lambda t: (*t[0], t[1], t[2], t[3]))
    return mostly(good, good.map(lambda s: (*s[:-2], 0, s[-1])) | st.sampled_from([(4, 5), (5,), ()]))


def scalars() -> Any:
    """Option values: numbers of every kind, and things that are not numbers."""
    return st.sampled_from([0, 1, 3, -1, 2.5, 0.0, 1e-3, np.nan, np.inf, -np.inf, True, None, "3", 1j, np.int64(2),
                            np.float32(0.5), [1.0], (2, 4)])


def rotations() -> Any:
    """Rotation arguments: valid (float32/64, batched, torch), nearly valid, and arbitrary arrays."""
    from spherekit import random_rotation

    valid = st.builds(lambda s, dt, b: random_rotation(b, seed=s).astype(dt),
                      st.integers(0, 99), st.sampled_from([np.float32, np.float64]), st.sampled_from([None, 1, 2]))
    wrong = valid.map(lambda R: R * 1.01) | arrays(st.sampled_from([(3, 3), (2, 3, 3), (3,), (0, 3, 3), (3, 4)]))
    return mostly(valid, wrong)
