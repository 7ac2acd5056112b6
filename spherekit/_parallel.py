"""Which build of a compiled kernel to run: numba's parallel one, or its serial twin in a worker process.

GNU OpenMP (numba's `omp` threading layer) kills a process forked after its
thread pool started ("fork() called from a process already using GNU OpenMP,
this is unsafe") as soon as the child enters a parallel region, and torch
DataLoader workers are such children. Whoever started the pool (a spherekit
kernel, the user's own numba-parallel code, a renderer) does not matter, so
the rule does not ask; every parallel kernel of spherekit has a serial build
of the same code (`twin_kernels`), and `parallel_allowed` picks the parallel
one only in the process that imported spherekit. The serial builds run

* in any process forked after the import (detected by `os.register_at_fork`, and
  by the process id recorded at import for forks that bypass Python);
* in a multiprocessing child that imports spherekit while its numba thread pool
  is already started (then it was inherited from the parent it was forked from);
* in a torch DataLoader worker, however it was started (the workers share the cores).

One worker per core is the better split of the machine anyway.

The threading layer (`select_threading_layer`): spherekit asks numba for its `workqueue`
layer unless the user chose one (`NUMBA_THREADING_LAYER`, `numba.config.THREADING_LAYER`).
numba's `omp` layer shares torch's GNU OpenMP runtime: its first parallel call sets that
runtime's thread count to numba's (so `torch.get_num_threads()` went from the 1 of
`OMP_NUM_THREADS=1` to the core count), and a child forked afterwards hangs in its first
multi-threaded torch call. The workqueue layer leaves torch's threads alone. It does not
take two parallel launches at once, so a kernel called while another thread runs one
takes its serial build (`run`'s launch lock), with the same result.
"""

from __future__ import annotations

import os
import sys
import threading
import types
from collections.abc import Callable
from typing import Any

__all__ = ["parallel_allowed", "select_threading_layer", "twin_kernels", "twin_kernels_any_layout", "THREADING_LAYER"]

#: the numba threading layer spherekit selects when the user has not chosen one
THREADING_LAYER = "workqueue"
#: held while a parallel build runs: the workqueue layer aborts on concurrent launches
_LAUNCH = threading.Lock()

_IMPORT_PID = os.getpid()
#: set in a child forked after this module was imported
_FORKED = [False]
#: (pid, decision) of the last `parallel_allowed` answer
_DECISION: list[tuple[int, bool]] = []


def _numba_pool_started() -> bool:
    parallel = sys.modules.get("numba.np.ufunc.parallel")
    return bool(getattr(parallel, "_is_initialized", False))


def _inherited_pool() -> bool:
    if not _numba_pool_started():
        return False
    import multiprocessing

    return multiprocessing.parent_process() is not None


_INHERITED = _inherited_pool()


def _after_fork_in_child() -> None:
    _FORKED[0] = True
    _DECISION.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


def _in_dataloader_worker() -> bool:
    data = sys.modules.get("torch.utils.data")
    info = getattr(data, "get_worker_info", None)
    return info is not None and info() is not None


def parallel_allowed() -> bool:
    """True in the process that imported spherekit; False in forked children and DataLoader workers (module docs)."""
    pid = os.getpid()
    if _DECISION and _DECISION[0][0] == pid:
        return _DECISION[0][1]
    ok = not _FORKED[0] and pid == _IMPORT_PID and not _INHERITED and not _in_dataloader_worker()
    _DECISION[:] = [(pid, ok)]
    return ok


def select_threading_layer() -> str:
    """Select numba's `THREADING_LAYER` unless the user chose one or numba's threads already started.

    Returns:
        The layer numba will use (or uses): `"workqueue"` by default, else the user's choice.
    """
    import numba

    config: Any = numba.config  # its settings are set at run time, unknown to the type checker
    if config.THREADING_LAYER == "default" and not os.environ.get("NUMBA_THREADING_LAYER") \
            and not _numba_pool_started():
        config.THREADING_LAYER = THREADING_LAYER
    return str(config.THREADING_LAYER)


def twin_kernels(body: Callable[..., Any], namespace: dict[str, Any], tag: str = "",
                 **njit_options: Any) -> Callable[..., Any]:
    """Compile `body` (which uses `prange`) twice and return a caller that picks the build per process.

    `namespace` is the module globals the body sees (kernels can be specialised by
    passing different compile-time constants, each with its own `tag`). All builds
    are distinct Python functions, so numba's on-disk cache, keyed by qualified name,
    keeps them apart. The caller's `builds` attribute holds `[parallel, serial]`.
    """
    return _twin(body, namespace, tag, None, njit_options)


def twin_kernels_any_layout(body: Callable[..., Any], namespace: dict[str, Any], inputs: tuple[int, ...],
                            **njit_options: Any) -> Callable[..., Any]:
    """`twin_kernels` whose builds compile one specialisation per combination of element types.

    `inputs` are the positions of the read-only array arguments. Whatever the arrays' memory
    layouts (contiguous, strided, channels last) and writeability, a build compiles once per
    element types (`_one_signature_caller`) instead of numba's once per layout.
    """
    return _twin(body, namespace, "", frozenset(inputs), njit_options)


def _twin(body: Callable[..., Any], namespace: dict[str, Any], tag: str, inputs: frozenset[int] | None,
          njit_options: dict[str, Any]) -> Callable[..., Any]:
    from numba import njit

    select_threading_layer()
    builds = []
    for suffix, parallel in (("parallel", True), ("serial", False)):
        name = f"{body.__name__}_{tag}{suffix}"
        fn = types.FunctionType(body.__code__, namespace, name)
        fn.__qualname__ = name
        builds.append(njit(parallel=parallel, cache=True, **njit_options)(fn))
    parallel_build, serial_build = builds
    call = _call if inputs is None else _one_signature_caller(inputs)

    def run(*args: Any) -> Any:
        if parallel_allowed() and _LAUNCH.acquire(blocking=False):
            try:
                return call(parallel_build, args)
            finally:
                _LAUNCH.release()
        return call(serial_build, args)

    run.__name__ = body.__name__
    run.__doc__ = body.__doc__
    run.builds = builds  # type: ignore[attr-defined]
    return run


def _call(build: Any, args: tuple[Any, ...]) -> Any:
    return build(*args)


_COMPILE = threading.Lock()


def _one_signature_caller(inputs: frozenset[int]) -> Callable[[Any, tuple[Any, ...]], Any]:
    """`build(*args)` through one explicit signature per element types (`twin_kernels_any_layout`).

    The signature types every array as numba's any-layout array (`'A'`), read-only at the
    positions in `inputs`: numba converts contiguous, strided and read-only arrays to it, so a
    build compiled for it once serves them all. The build's automatic compilation stays
    disabled, so numba never adds a per-layout specialisation behind it. The price: a
    C-contiguous image's plane reads multiply by a stride, measured 15 % slower for a contiguous
    float32 rotation on one thread than a build for layout `'C'` (channels-last images were
    any-layout already).
    """
    import numba
    from numba.core import types as nt

    def signature(args: tuple[Any, ...]) -> tuple[Any, ...]:
        sig = []
        for k, a in enumerate(args):
            t = numba.typeof(a)
            if isinstance(t, nt.Array):
                t = nt.Array(t.dtype, t.ndim, "A", readonly=k in inputs)
            sig.append(t)
        return tuple(sig)

    def call(build: Any, args: tuple[Any, ...]) -> Any:
        sig = signature(args)
        done: set[tuple[Any, ...]] = build.__dict__.setdefault("_one_signatures", set())
        if sig not in done:
            with _COMPILE:
                if sig not in done:
                    build.disable_compile(False)
                    try:
                        build.compile(sig)
                    finally:
                        build.disable_compile(True)
                    done.add(sig)
        return build(*args)

    return call
