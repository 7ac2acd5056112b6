"""The compiled (numba) kernels, imported when first needed.

`import spherekit` does not import numba: a kernel module is imported the first
time a computation asks for it (`kernels`). numba is a core dependency; where it
is missing (a platform without numba wheels) the numpy reference kernels run
instead, and the first such use warns once how much slower they are.

numba compiles a kernel on its first use and caches it on disk (`cache=True`),
so this happens once per installation (and per new combination of element
types: the sampling kernels compile one specialisation per interpolation and
element types, whatever the layout). A compilation that takes longer than
`NOTICE_AFTER_S` prints one line on stderr, once per process, while it runs; it
says that the compilations that follow in the same process are covered by it.
Loading a kernel from the disk cache prints nothing.
"""

from __future__ import annotations

import importlib
import sys
import threading
import warnings
from types import ModuleType
from typing import Any

__all__ = ["kernels", "numba_available", "warn_numpy_fallback", "NOTICE_AFTER_S", "NUMPY_SLOWDOWN"]

#: seconds a compilation runs before the one-line notice is printed
NOTICE_AFTER_S = 2.0

#: how much slower the numpy reference sampler is than the compiled one (orthogonal view,
#: 1024×2048×3 float32: 14-16× on one core, about 30× against numba's two threads; docs/performance.md)
NUMPY_SLOWDOWN = "15-30×"

_LOCK = threading.RLock()
_MODULES: dict[str, ModuleType | None] = {}
_STATE = {"numba": None, "warned": False, "announced": False, "listener": False}

# what each kernel module compiles, for the notice
_WHAT = {"spherekit.sampling": "the sampling kernel", "spherekit.flowfields": "the flow conversion kernels",
         "spherekit.data": "the rendering kernels"}


def numba_available() -> bool:
    """Whether numba can be imported (imports it on the first call)."""
    with _LOCK:
        if _STATE["numba"] is None:
            try:
                import numba  # noqa: F401
            except ImportError:
                _STATE["numba"] = False
            else:
                _STATE["numba"] = True
        return bool(_STATE["numba"])


def kernels(name: str) -> ModuleType | None:
    """The compiled-kernel module `name` (e.g. `"spherekit.sampling._numba"`), or None without numba.

    Imported on the first call; errors inside an installed numba's kernel modules are raised,
    not hidden.
    """
    mod = _MODULES.get(name, _MODULES)
    if mod is not _MODULES:
        return mod  # type: ignore[return-value]
    with _LOCK:
        if name not in _MODULES:
            if numba_available():
                _install_compile_notice()
                _MODULES[name] = importlib.import_module(name)
            else:
                _MODULES[name] = None
        return _MODULES[name]


def require_kernels(name: str) -> ModuleType:
    """`kernels(name)` for a caller that only runs with numba: `ImportError` without it."""
    mod = kernels(name)
    if mod is None:
        raise ImportError(f"{name} needs numba: pip install numba")
    return mod


def warn_numpy_fallback(what: str = "images are sampled") -> None:
    """Warn once per process that the numpy reference kernel runs because numba is missing."""
    with _LOCK:
        if _STATE["warned"]:
            return
        _STATE["warned"] = True
    warnings.warn(f"spherekit: numba is not installed, so {what} by the numpy reference kernels, "
                  f"{NUMPY_SLOWDOWN} slower than with numba (pip install numba)", RuntimeWarning, stacklevel=3)


def _what(module: str) -> str:
    for prefix, text in _WHAT.items():
        if module.startswith(prefix):
            return text
    return "a kernel"


def _install_compile_notice() -> None:
    """Listen to numba's compile events (they fire on disk-cache misses only) for spherekit's kernels."""
    if _STATE["listener"]:
        return
    _STATE["listener"] = True
    from numba.core import event

    class _Notice(event.Listener):
        def __init__(self) -> None:
            self.depth = 0
            self.timer: threading.Timer | None = None

        def on_start(self, ev: Any) -> None:
            disp = (ev.data or {}).get("dispatcher")
            module = getattr(getattr(disp, "py_func", None), "__module__", "") or ""
            if not module.startswith("spherekit") and self.depth == 0:
                return
            self.depth += 1
            if self.depth == 1 and not _STATE["announced"]:
                self.timer = threading.Timer(NOTICE_AFTER_S, _announce, (_what(module),))
                self.timer.daemon = True
                self.timer.start()

        def on_end(self, ev: Any) -> None:
            if self.depth == 0:
                return
            self.depth -= 1
            if self.depth == 0 and self.timer is not None:
                self.timer.cancel()
                self.timer = None

    event.register("numba:compile", _Notice())


def _announce(what: str) -> None:
    with _LOCK:
        if _STATE["announced"]:
            return
        _STATE["announced"] = True
    print(f"spherekit: compiling numba kernels for their first use, {what} first (once per process, for every "
          "kernel and element type this run needs; cached on disk, later runs load them)...", file=sys.stderr,
          flush=True)
