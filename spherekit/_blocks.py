"""Cache-sized row blocks on a small thread pool, for long chains of elementwise numpy work.

numpy releases the GIL inside its loops, so independent row blocks of a
per-pixel computation run in parallel on a few threads, and each block's
temporaries stay in cache. The pool is recreated after a fork (e.g. in torch
DataLoader workers), where the parent's threads do not exist.
"""

from __future__ import annotations

import os
import sys
from typing import Any

__all__ = ["run_row_blocks"]

#: numpy work is split into row blocks of about this many elements (cache-sized), run on a few threads
_BLOCK_ELEMS = 1 << 16
_POOL: Any = None
_POOL_PID = -1


def _workers() -> int:
    """As many threads as numba uses (its setting once it is imported; its default, the CPU count, before)."""
    numba = sys.modules.get("numba")
    if numba is not None and hasattr(numba, "get_num_threads"):
        n = numba.get_num_threads()
    else:
        env = os.environ.get("NUMBA_NUM_THREADS", "")
        n = int(env) if env.isdigit() and int(env) > 0 else (os.cpu_count() or 1)
    return max(1, min(8, n))


def run_row_blocks(fn: Any, rows: int, row_elems: int, block_elems: int = _BLOCK_ELEMS) -> None:
    """Call `fn(r0, r1)` over consecutive row blocks covering `range(rows)`.

    Blocks hold about `block_elems` elements so that a chain of in-place numpy
    operations stays in cache (short chains of long numpy calls do better with
    larger blocks: each call hands the GIL over once). With more than one block, the calling thread and
    `n - 1` pool threads (`n` as many as numba uses) take blocks from a shared
    counter until none are left: one task per thread rather than one per block,
    since waking a pool thread costs tens of microseconds on a busy machine. numpy
    releases the GIL inside its loops, so the blocks run in parallel.
    """
    global _POOL, _POOL_PID
    step = max(1, block_elems // max(1, row_elems))
    blocks = [(r, min(rows, r + step)) for r in range(0, rows, step)]
    n = min(_workers(), len(blocks) // 2)
    if n <= 1:
        for r0, r1 in blocks:
            fn(r0, r1)
        return
    if _POOL is None or _POOL_PID != os.getpid() or _POOL._max_workers < n - 1:
        # a new pool after fork (e.g. in DataLoader workers): the parent's threads do not exist there
        from concurrent.futures import ThreadPoolExecutor

        _POOL = ThreadPoolExecutor(max_workers=max(1, _workers() - 1), thread_name_prefix="spherekit-blocks")
        _POOL_PID = os.getpid()
    todo = iter(blocks)  # next() on a list iterator is atomic under the GIL
    failed: list[BaseException] = []

    def worker() -> None:
        for r0, r1 in todo:
            if failed:
                return
            try:
                fn(r0, r1)
            except BaseException as exc:  # noqa: BLE001 - re-raised in the calling thread
                failed.append(exc)
                return

    futures = [_POOL.submit(worker) for _ in range(n - 1)]
    worker()
    for f in futures:
        f.result()
    if failed:
        raise failed[0]
