"""Run by `tests/test_fork_safety.py` in a fresh interpreter: start numba's thread pool, fork, compare.

`python tests/fork_probe.py STARTER CHILD` starts the pool in this process with
STARTER only (so that nothing else has run a kernel before the fork; with
`user-numba-first` spherekit is not even imported before it), then runs
every compiled kernel of spherekit in forked children (CHILD: `pool`, a
multiprocessing fork pool, or `dataloader`, a torch DataLoader with fork workers)
and compares with this process's results. Prints `ok` on success; a child killed
by GNU OpenMP makes the pool wait, hence the timeouts.
"""

from __future__ import annotations

import multiprocessing as mp
import sys

import numpy as np

TIMEOUT = 240


def work() -> dict:
    """One call of each compiled kernel: sampling, flow conversion, rendering; and the fork rule's answer."""
    import spherekit as sk
    from spherekit._parallel import parallel_allowed
    from spherekit.data import render_pair

    img = np.random.default_rng(0).random((3, 16, 32)).astype(np.float32)
    flow = sk.rotation_flow(sk.rotation_z(0.2), 16, 32).astype(np.float32)
    pair = render_pair(8, 16, rotation=sk.rotation_z(0.3), translation=[0.1, 0.0, 0.0], scene="objects",
                       texture_size=32, supersample=1)
    return {"rotate": sk.rotate_erp(img, sk.rotation_x(0.4)), "convert": sk.convert_flow(flow, sk.R_ORTHO),
            "image": pair["image2"], "flow": pair["flow"], "parallel": parallel_allowed()}


def _user_numba_code() -> None:
    from numba import njit, prange

    @njit(parallel=True)
    def total(a):
        s = 0.0
        for i in prange(a.shape[0]):
            s += a[i]
        return s

    total(np.ones(10_000))


def _start(starter: str) -> None:
    if starter == "user-numba-first":  # spherekit is imported only after the fork, in the child
        _user_numba_code()
        return
    import spherekit as sk
    from spherekit.data import render_pair

    if starter == "rendering":
        render_pair(16, 32, texture_size=32)
    elif starter == "user-numba":
        _user_numba_code()
    elif starter == "spherekit":
        sk.rotate_erp(np.zeros((3, 16, 32), np.float32), sk.rotation_z(0.3))
        sk.convert_flow(np.zeros((2, 16, 32), np.float32), sk.R_ORTHO)
    else:
        raise SystemExit(f"unknown starter {starter!r}")


def _check(out: dict, ref: dict) -> None:
    assert out["parallel"] is False, "a forked child must run the serial builds"
    assert ref["parallel"] is True, "the importing process runs the parallel builds"
    for key in ("rotate", "convert", "image", "flow"):
        np.testing.assert_array_equal(out[key], ref[key], err_msg=key)


class _Views:
    """A torch dataset whose items need every compiled kernel (built lazily: torch is imported by main)."""

    def __len__(self) -> int:
        return 2

    def __getitem__(self, i: int) -> dict:
        import torch

        return {k: torch.as_tensor(v) for k, v in work().items()}


def main(argv: list[str]) -> None:
    starter, child = argv
    _start(starter)
    if child == "pool":
        with mp.get_context("fork").Pool(1) as pool:
            out = pool.apply_async(work).get(timeout=TIMEOUT)
        _check(out, work())
    elif child == "dataloader":
        import torch

        ds = type("Views", (_Views, torch.utils.data.Dataset), {})()
        loader = torch.utils.data.DataLoader(ds, batch_size=None, num_workers=2, timeout=TIMEOUT,
                                             multiprocessing_context="fork")
        items = list(loader)  # the workers fork here, before this process runs any kernel but the starter
        ref = work()
        for item in items:
            _check({k: v.numpy() if k != "parallel" else bool(v) for k, v in item.items()}, ref)
    else:
        raise SystemExit(f"unknown child {child!r}")
    print("ok")


if __name__ == "__main__":
    main(sys.argv[1:])
