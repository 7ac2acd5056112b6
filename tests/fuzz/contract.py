"""What a public function may do with any input: return a result of the documented form, or raise a documented error.

`call` runs a function and returns `(result, None)` or `(None, error)` for a
documented error (`ValueError`, which `FlowFileError` is, or `TypeError`)
raised by spherekit's own checks; anything else (another exception type, or a
documented type raised deep inside numpy, numba or torch) fails the test.
"""

from __future__ import annotations

import traceback
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import event

import spherekit

DOCUMENTED = (ValueError, TypeError)
_PACKAGE = str(Path(spherekit.__file__).resolve().parent)


def raised_by_spherekit(exc: BaseException) -> bool:
    """True when the innermost Python frame of the error is spherekit's (its checks), not a library's."""
    frames = traceback.extract_tb(exc.__traceback__)
    return bool(frames) and str(Path(frames[-1].filename).resolve()).startswith(_PACKAGE)


def call(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> tuple[Any, BaseException | None]:
    """`(fn(*args, **kwargs), None)`, or `(None, error)` for a clean documented error; fails on anything else."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = fn(*args, **kwargs)
        event("result")
        return res, None
    except DOCUMENTED as exc:
        event(f"clean {type(exc).__name__}")
        if not raised_by_spherekit(exc):
            raise AssertionError(f"{type(exc).__name__} from inside a library, not a spherekit check: {exc}") from exc
        if not str(exc):
            raise AssertionError(f"{type(exc).__name__} without a message") from exc
        return None, exc


def kind(a: Any) -> str:
    """numpy's dtype kind letter of an array or tensor (torch bfloat16/float16 are `f`)."""
    from spherekit._array import dtype_kind

    return dtype_kind(a)


def shape(a: Any) -> tuple[int, ...]:
    return tuple(a.shape)


def as_numpy(a: Any) -> np.ndarray:
    from spherekit._array import to_numpy

    return to_numpy(a)


def same_library(a: Any, b: Any) -> bool:
    from spherekit._array import is_torch

    return is_torch(a) == is_torch(b)
