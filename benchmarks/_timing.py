"""Timing helpers shared by the benchmark scripts: interleaved repeats, medians, tables, memory.

This machine is shared and noisy (the same code varies by ±30–50% between runs),
so candidates and baselines are measured *interleaved*: every repeat runs each
function once, in the same order, and the medians of each are compared. A
slow period then hits all of them alike and the ratios stay meaningful.
"""

from __future__ import annotations

import argparse
import os
import time
import tracemalloc
from collections.abc import Callable
from typing import Any

import numpy as np


def interleaved_ms(fns: dict[str, Callable[[], Any]], repeats: int = 9, warmup: int = 1,
                   per: float = 1.0) -> dict[str, float]:
    """Median wall time (ms, divided by ``per``) of each ``fns[name]()``, run interleaved ``repeats`` times."""
    for fn in fns.values():
        for _ in range(warmup):
            fn()
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {k: float(np.median(v)) * 1e3 / per for k, v in times.items()}


def median_ms(fn: Callable[[], Any], repeats: int = 7, warmup: int = 1) -> float:
    """Median wall time of ``fn()`` in milliseconds (a single function; prefer :func:`interleaved_ms`)."""
    return interleaved_ms({"f": fn}, repeats, warmup)["f"]


def peak_extra_mb(fn: Callable[[], Any]) -> tuple[float, Any]:
    """Peak memory allocated by ``fn()`` through numpy/Python (tracemalloc), in MB, and its result."""
    tracemalloc.start()
    out = fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 1e6, out


def parse_size(text: str) -> tuple[int, int]:
    """An `argparse` type: `"HxW"` → `(H, W)`, both multiples of 8 and at least 128 (the official RAFT geometry's rule)."""
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"size must look like 128x256, got {text!r}") from exc
    if h % 8 or w % 8 or h < 128 or w < 128:
        raise argparse.ArgumentTypeError(f"size must be multiples of 8 and at least 128x128 (official geometry), "
                                         f"got {text!r}")
    return h, w


def set_threads(threads: int) -> None:
    """Use `threads` CPU threads in torch and numba (numba: at most its configured number)."""
    import torch

    torch.set_num_threads(threads)
    try:
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    except ImportError:  # pragma: no cover - numba is optional
        pass


def load_note() -> str:
    """One line on the machine's state: the 1-minute load average against the CPU count."""
    try:
        load = os.getloadavg()[0]
    except OSError:  # pragma: no cover - not on every platform
        return "load average unavailable"
    n = os.cpu_count() or 1
    quiet = "quiet" if load < 1.2 else "BUSY: numbers are noisy, rerun when the load average is < 1.2"
    return f"load average {load:.2f} on {n} CPUs ({quiet})"


def report_checks(checks: list[tuple[str, float, float]]) -> bool:
    """Print ``[ok]``/``[MISS]`` lines for ``(name, ratio, target)`` and return whether all hold."""
    ok_all = True
    for name, ratio, target in checks:
        ok = ratio <= target
        ok_all &= ok
        print(f"[{'ok' if ok else 'MISS'}] {name}: ratio {ratio:.2f} (target <= {target})")
    return ok_all


def table(rows: list[tuple[str, ...]], header: tuple[str, ...]) -> str:
    widths = [max(len(str(r[i])) for r in rows + [header]) for i in range(len(header))]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    lines = [fmt.format(*header), fmt.format(*("-" * w for w in widths))]
    lines += [fmt.format(*map(str, r)) for r in rows]
    return "\n".join(lines)
