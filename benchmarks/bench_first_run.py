"""First-run cost: the numba compilations of `spherekit demo` and of read_image → erp_to_cubemap.

Each case runs in a fresh process with an empty numba cache (`NUMBA_CACHE_DIR` set to a new
temporary folder), then again with that cache filled, and prints the wall time, how many
numba specialisations were compiled (spherekit's own, counted by numba's compile events),
and how often the compile notice was printed.

    python benchmarks/bench_first_run.py            # both cases
    python benchmarks/bench_first_run.py --case demo
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# runs inside the child process: counts spherekit's compilations, then runs the case
_CHILD = r"""
import collections, json, sys, time
t0 = time.perf_counter()
from numba.core import event
counts = collections.Counter()
seconds = collections.Counter()
stack = []
class L(event.Listener):
    def on_start(self, ev):
        d = (ev.data or {}).get("dispatcher")
        f = getattr(d, "py_func", None)
        name = f.__qualname__ if f is not None and (f.__module__ or "").startswith("spherekit") else None
        if name:
            counts[name] += 1
        stack.append((name, time.perf_counter()))
    def on_end(self, ev):
        name, t = stack.pop()
        if name and not any(n for n, _ in stack):
            seconds[name] += time.perf_counter() - t
event.register("numba:compile", L())
case, work = sys.argv[1], sys.argv[2]
if case == "demo":
    from spherekit.cli import main
    main(["demo", "--out", work + "/demo", "--force"])
else:
    import spherekit as sk
    img = sk.io.read_image(work + "/photo.jpg", channel_axis=-1)
    faces = sk.projections.erp_to_cubemap(img, img.shape[0] // 2, channel_axis=-1)
print(json.dumps({"wall": time.perf_counter() - t0, "compiled": dict(counts), "seconds": dict(seconds)}), file=sys.stderr)
"""


def _photo(path: Path, H: int = 1024) -> None:
    """A 2:1 JPEG "photo" with gradients and texture (what a camera writes: uint8 RGB)."""
    import numpy as np
    from PIL import Image

    y, x = np.mgrid[0:H, 0:2 * H].astype(np.float32)
    rng = np.random.default_rng(0)
    img = np.stack([x / (2 * H), y / H, 0.5 + 0.5 * np.sin(x / 17.0) * np.cos(y / 23.0)], -1)
    img = np.clip(img + 0.05 * rng.standard_normal(img.shape, dtype=np.float32), 0, 1)
    Image.fromarray((img * 255).astype(np.uint8)).save(path, quality=90)


def run_case(case: str, cache: str, work: str) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", _CHILD, case, work], env=env, capture_output=True, text=True,
                       cwd=str(Path(__file__).resolve().parents[1]))
    wall = time.perf_counter() - t0
    if p.returncode:
        raise SystemExit(p.stderr)
    lines = p.stderr.strip().splitlines()
    res = json.loads(lines[-1])
    res["process_wall"] = wall
    res["notices"] = sum("compiling" in ln for ln in lines[:-1])
    res["notice_lines"] = [ln for ln in lines[:-1] if "compiling" in ln]
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", choices=("demo", "cubemap", "both"), default="both")
    args = ap.parse_args()
    cases = ("demo", "cubemap") if args.case == "both" else (args.case,)
    print(f"python {sys.version.split()[0]}, load average {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as work:
        _photo(Path(work) / "photo.jpg")
        for case in cases:
            with tempfile.TemporaryDirectory() as cache:
                first = run_case(case, cache, work)
                again = run_case(case, cache, work)
            n = sum(first["compiled"].values())
            print(f"{case}: first run {first['process_wall']:.1f} s wall, {n} specialisations compiled "
                  f"({len(first['compiled'])} kernels), compile notice printed {first['notices']}×; "
                  f"second run {again['process_wall']:.1f} s, {sum(again['compiled'].values())} compiled")
            for name, k in sorted(first["compiled"].items()):
                sec = first["seconds"].get(name)
                print(f"    {k:3d}  {name}" + (f"  ({sec:.1f} s)" if sec else ""))
            for ln in first["notice_lines"]:
                print(f"    notice: {ln}")
    print(f"load average after {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
