"""Every compiled kernel is safe in forked children and DataLoader workers (the fork rule of spherekit._parallel).

GNU OpenMP kills a forked child that enters a parallel region after its parent
started the thread pool. Each case runs in a fresh interpreter
(`tests/fork_probe.py`), so that the pool is started only by the case's starter:
one of spherekit's kernels, the renderer, or numba-parallel code that is not
spherekit's. Then every compiled kernel runs in forked children and must give
the parent's result.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import spherekit as sk

pytestmark = pytest.mark.skipif(not hasattr(os, "fork") or not sk.has_numba(), reason="needs fork() and numba")

PROBE = Path(__file__).with_name("fork_probe.py")
TIMEOUT = 300


def _run(args: list[str]) -> subprocess.CompletedProcess:
    root = str(Path(sk.__file__).resolve().parents[1])  # this checkout of spherekit, first
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([root, *sys.path]))
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=TIMEOUT, env=env)


@pytest.mark.parametrize("starter", ["rendering", "user-numba", "spherekit"])
def test_every_kernel_runs_in_a_forked_child_after_the_parent_started_the_pool(starter):
    """Regression: after render_pair (or any numba-parallel code) a forked child calling rotate_erp was killed."""
    res = _run([str(PROBE), starter, "pool"])
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stdout + res.stderr


def test_dataloader_workers_after_rendering_in_the_parent():
    pytest.importorskip("torch")
    res = _run([str(PROBE), "rendering", "dataloader"])
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stdout + res.stderr


def test_spherekit_imported_first_in_a_child_whose_parent_used_numba_parallel():
    """The pool was started by a parent that had not imported spherekit: the child must still run serially."""
    res = _run([str(PROBE), "user-numba-first", "pool"])
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stdout + res.stderr
