"""`import spherekit` is light: subpackages load on first access, numba when a compiled kernel is first needed.

Each check runs in a fresh interpreter (the test process has imported everything already).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run(code: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, env=env,
                          timeout=300, cwd=ROOT)


def test_import_leaves_torch_and_numba_out_and_subpackages_are_attributes():
    r = run("""
        import sys
        import spherekit as sk
        assert "torch" not in sys.modules and "numba" not in sys.modules, sorted(sys.modules)
        assert "spherekit.strategies" not in sys.modules and "spherekit.data" not in sys.modules
        for name in ("data", "flow", "strategies", "io", "metrics", "projections", "flowfields", "viz", "cli"):
            assert name in dir(sk), name
        assert sk.strategies.__name__ == "spherekit.strategies" and sk.data.__name__ == "spherekit.data"
        assert sk.io.read_flow is sk.read_flow and sk.metrics.sepe is sk.sepe
        try:
            sk.no_such_thing
        except AttributeError as e:
            assert "no_such_thing" in str(e)
        else:
            raise AssertionError("no AttributeError")
        print("ok")
    """)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "ok"


def test_flow_subpackage_brings_torch_only_when_asked_for():
    pytest.importorskip("torch")
    r = run("""
        import sys
        import spherekit as sk
        assert "torch" not in sys.modules
        sk.flow
        assert "torch" in sys.modules
        print("ok")
    """)
    assert r.returncode == 0, r.stderr


def test_numba_loads_with_the_first_compiled_kernel():
    pytest.importorskip("numba")
    r = run("""
        import sys
        import numpy as np
        import spherekit as sk
        grid = sk.SamplingGrid.from_rotation(sk.R_ORTHO, 8, 16)     # positions only: numpy
        assert "numba" not in sys.modules
        grid(np.zeros((1, 8, 16), np.float32))                        # the compiled sampler
        assert "numba" in sys.modules
        print("ok")
    """)
    assert r.returncode == 0, r.stderr


def test_without_numba_the_numpy_kernels_run_and_warn_once():
    r = run("""
        import sys, warnings
        sys.modules["numba"] = None                     # as on a platform without numba wheels
        import numpy as np
        import spherekit as sk
        assert not sk.has_numba()
        img = np.random.default_rng(0).random((3, 8, 16)).astype(np.float32)
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            a = sk.orthogonal_view(img)
            b = sk.rotate_erp(img, sk.R_ORTHO)
            sk.flow_to_orthogonal(np.zeros((2, 8, 16)))
        msgs = [str(x.message) for x in w if issubclass(x.category, RuntimeWarning)]
        assert len(msgs) == 1, msgs
        assert "numba is not installed" in msgs[0] and "slower" in msgs[0] and "pip install numba" in msgs[0]
        ref = sk.SamplingGrid.from_rotation(sk.R_ORTHO, 8, 16)(img, kernel="numpy")
        assert np.array_equal(a, ref) and np.array_equal(b, ref)
        try:
            sk.SamplingGrid.from_rotation(sk.R_ORTHO, 8, 16)(img, kernel="numba")
        except ImportError as e:
            assert "numba" in str(e)
        else:
            raise AssertionError("kernel='numba' without numba must raise")
        print("ok")
    """)
    assert r.returncode == 0, r.stderr


def test_compile_notice_prints_once_and_only_for_compilations():
    pytest.importorskip("numba")
    r = run("""
        import numpy as np
        from spherekit import _compiled
        _compiled.NOTICE_AFTER_S = 0.0                # any compilation counts as slow here
        assert _compiled.kernels("spherekit.sampling._numba") is not None   # installs the listener
        import time
        from numba import njit
        ns = {"__name__": "spherekit._probe", "time": time}
        exec("def slow_to_compile(x):\\n    return x + 1\\n", ns)
        f = njit(cache=False)(ns["slow_to_compile"])
        ns2 = {"__name__": "somebody_else"}
        exec("def theirs(x):\\n    return x - 1\\n", ns2)
        g = njit(cache=False)(ns2["theirs"])
        g(1)                                          # not a spherekit kernel: no notice
        time.sleep(0.3)
        f(1)                                          # compiles: the notice
        time.sleep(0.3)
        f(2.0)                                        # compiles again (float64): no second notice
        time.sleep(0.3)
        print("done")
    """)
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("spherekit:")]
    assert lines == ["spherekit: compiling numba kernels for their first use, a kernel first (once per process, "
                     "for every kernel and element type this run needs; cached on disk, later runs load them)..."], \
        r.stderr


def test_compile_notice_prints_once_across_kernel_families():
    """Compilations of the sampling, flow and rendering families in one process: one notice, naming the first."""
    pytest.importorskip("numba")
    r = run("""
        import time
        from numba import njit
        from spherekit import _compiled
        _compiled.NOTICE_AFTER_S = 0.0
        assert _compiled.kernels("spherekit.sampling._numba") is not None   # installs the listener
        for module in ("spherekit.flowfields._probe", "spherekit.sampling._probe", "spherekit.data._probe"):
            ns = {"__name__": module}
            exec("def probe(x):\\n    return x * 2\\n", ns)
            njit(cache=False)(ns["probe"])(3)
            time.sleep(0.3)
        print("done")
    """)
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("spherekit:")]
    assert len(lines) == 1 and "the flow conversion kernels first" in lines[0], r.stderr
