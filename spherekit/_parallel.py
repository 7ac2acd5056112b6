"""Which build of a compiled kernel to run: numba's parallel one, or its serial twin after a fork.

GNU OpenMP (numba's ``omp`` threading layer) aborts in a process forked after
its thread pool started ("fork() called from a process already using GNU
OpenMP"), which is what torch DataLoader workers are. Every parallel kernel of
spherekit therefore has a serial build of the same code, and this module
decides: the first process that runs a parallel kernel owns the pool; any other
process id (a forked child) runs the serial builds.
"""

from __future__ import annotations

import os
import types
from typing import Any, Callable

__all__ = ["parallel_allowed", "twin_kernels"]

_OWNER: list[int] = []


def parallel_allowed() -> bool:
    """True in the process that started (or may start) numba's thread pool; False in a child forked after it."""
    pid = os.getpid()
    if not _OWNER:
        _OWNER.append(pid)
    return _OWNER[0] == pid


def twin_kernels(body: Callable[..., Any], namespace: dict[str, Any], tag: str = "",
                 **njit_options: Any) -> Callable[..., Any]:
    """Compile ``body`` (which uses ``prange``) twice and return a caller that picks the build per process.

    ``namespace`` is the module globals the body sees (kernels can be specialised by
    passing different compile-time constants, each with its own ``tag``). All builds
    are distinct Python functions, so numba's on-disk cache, keyed by qualified name,
    keeps them apart.
    """
    from numba import njit

    builds = []
    for suffix, parallel in (("parallel", True), ("serial", False)):
        name = f"{body.__name__}_{tag}{suffix}"
        fn = types.FunctionType(body.__code__, namespace, name)
        fn.__qualname__ = name
        builds.append(njit(parallel=parallel, cache=True, **njit_options)(fn))
    parallel_build, serial_build = builds

    def run(*args: Any) -> Any:
        return (parallel_build if parallel_allowed() else serial_build)(*args)

    run.__name__ = body.__name__
    run.__doc__ = body.__doc__
    run.builds = builds  # type: ignore[attr-defined]
    return run
