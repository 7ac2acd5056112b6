"""`spherekit flow` peak memory and time per model, and the flow forward against the official PriOr-RAFT code.

Run: python benchmarks/bench_flow_inference.py [--models raft prior-raft ...] [--size 512] [--iters 12]
                                               [--corr auto all-pairs] [--official-code DIR] [--threads 1]
                                               [--forward-size 256x512] [--repeats 5] [--no-memory]

Memory: each `(model, --corr)` runs `spherekit flow IMAGE1 IMAGE2 OUT --model M --corr C --iters N`
(random weights, CPU) in a fresh subprocess on a random `size x 2 size` pair (PNG), and reports
the process's peak resident set (`resource.getrusage(RUSAGE_SELF).ru_maxrss`: imports, compiled
kernels, the model and every tensor of the run) and its wall time. The target is <= 1 GB for every
registered model at 1024 x 512 with the default `--corr auto`; `--corr all-pairs` is the volume
path (the code before the on-demand lookup).

Forward time (`--official-code DIR`, a checkout of longliangLiu/PriOr-Flow; its `PriOr-RAFT/core`
is imported with `timm` and `omegaconf` stubbed and `.cuda()` made a no-op, random weights): `PriOr_RAFT.forward`
vs spherekit's `PriorRAFT(geometry="official")` and `geometry="spherical"`, `test_mode=True`,
`--forward-size`, `--iters` iterations, `--threads` CPU threads, under `torch.no_grad()`; the
repeats are interleaved and medians compared. Without `--official-code` only ours are timed.
Targets: official mode >= 1.5x faster than the official code; spherical <= 1.1x official mode.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import parse_size, set_threads, table  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent

_CHILD = r"""
import json, resource, sys, time
t = time.perf_counter()
from spherekit.cli.flow import main
code = main(sys.argv[1:])
print(json.dumps({"code": code, "s": time.perf_counter() - t,
                  "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}))
"""


def _pair(directory: Path, H: int) -> tuple[Path, Path]:
    import numpy as np
    from PIL import Image

    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (H, 2 * H, 3), dtype=np.uint8)
    a, b = directory / "a.png", directory / "b.png"
    Image.fromarray(img).save(a)
    Image.fromarray(np.roll(img, 4, axis=1)).save(b)
    return a, b


def flow_command_peak(model: str, corr: str, H: int, iters: int, threads: int | None) -> dict:
    """Peak RSS (MB) and wall time (s) of one `spherekit flow` run in a fresh process."""
    with tempfile.TemporaryDirectory() as tmp:
        a, b = _pair(Path(tmp), H)
        argv = [str(a), str(b), str(Path(tmp) / "f.flo"), "--model", model, "--iters", str(iters),
                "--device", "cpu", "--corr", corr]
        env = dict(os.environ)
        if threads is not None:
            env.update(OMP_NUM_THREADS=str(threads), NUMBA_NUM_THREADS=str(threads))
        res = subprocess.run([sys.executable, "-c", _CHILD, *argv], cwd=ROOT, env=env, capture_output=True,
                             text=True, check=False)
        lines = res.stdout.strip().splitlines()
        if res.returncode or not lines:
            return {"code": res.returncode, "error": res.stderr.strip().splitlines()[-1:]}
        return json.loads(lines[-1])


def _official_model(code_dir: Path):  # pragma: no cover - needs the official checkout
    """The official `PriOr_RAFT` with `timm` and `omegaconf` stubbed and `.cuda()` a no-op (random weights)."""
    import torch

    sys.modules.setdefault("timm", types.ModuleType("timm"))
    omegaconf = types.ModuleType("omegaconf")  # imported by the package's dataset loader, unused here
    omegaconf.OmegaConf = omegaconf.ListConfig = object  # type: ignore[attr-defined]
    sys.modules.setdefault("omegaconf", omegaconf)
    torch.Tensor.cuda = lambda self, *a, **k: self  # type: ignore[method-assign]
    torch.nn.Module.cuda = lambda self, *a, **k: self  # type: ignore[method-assign]
    sys.path.insert(0, str(code_dir / "PriOr-RAFT"))
    from core.prior_raft import PriOr_RAFT  # type: ignore[import-not-found]

    torch.manual_seed(0)
    return PriOr_RAFT(argparse.Namespace(mixed_precision=False, dropout=0.0, small=False,
                                         alternate_corr=False)).eval()


def forward_times(size: tuple[int, int], iters: int, repeats: int, code_dir: Path | None) -> dict[str, float]:
    """Median seconds per forward of the official code (if given) and ours, interleaved."""
    import torch

    from spherekit.flow import PriorRAFT

    H, W = size
    g = torch.Generator().manual_seed(0)
    im1 = torch.rand(1, 3, H, W, generator=g) * 255
    im2 = torch.roll(im1, 3, dims=-1)
    torch.manual_seed(0)
    ours = PriorRAFT(geometry="official").eval()
    models = {"official code": None, "ours, official mode": ours,
              "ours, spherical": PriorRAFT(geometry="spherical").eval()}
    models["ours, spherical"].load_state_dict(ours.state_dict())
    if code_dir is not None:
        models["official code"] = _official_model(code_dir)
        models["official code"].load_state_dict(ours.state_dict())
    else:
        del models["official code"]
    times: dict[str, list[float]] = {k: [] for k in models}
    with torch.no_grad():
        for m in models.values():
            m(im1, im2, iters=iters, test_mode=True)  # warm-up: grids, caches, kernels
        for r in range(repeats):
            for name in (list(models) if r % 2 == 0 else list(models)[::-1]):
                t = time.perf_counter()
                models[name](im1, im2, iters=iters, test_mode=True)
                times[name].append(time.perf_counter() - t)
    return {k: statistics.median(v) for k, v in times.items()}


def main(argv: list[str] | None = None) -> int:
    from spherekit.flow import list_models

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--models", nargs="*", default=None, help="registered models (default: all)")
    p.add_argument("--size", type=int, default=512, help="panorama height for the memory runs (W = 2H)")
    p.add_argument("--iters", type=int, default=12)
    p.add_argument("--corr", nargs="*", default=["all-pairs", "auto"], help="--corr modes to measure")
    p.add_argument("--threads", type=int, default=None, help="CPU threads (default: torch's)")
    p.add_argument("--official-code", type=Path, default=None, help="a checkout of longliangLiu/PriOr-Flow")
    p.add_argument("--forward-size", type=parse_size, default=(256, 512))
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--no-memory", action="store_true", help="skip the spherekit flow runs")
    p.add_argument("--no-forward", action="store_true", help="skip the forward timing")
    args = p.parse_args(argv)
    import platform

    import torch

    if args.threads is not None:
        set_threads(args.threads)
    print(f"{platform.processor() or platform.machine()}, torch {torch.__version__}, "
          f"{torch.get_num_threads()} threads")
    if not args.no_forward:
        ms = forward_times(args.forward_size, args.iters, args.repeats, args.official_code)
        base = ms.get("official code")
        rows = [(f"{args.forward_size[0]}x{args.forward_size[1]}", k, f"{v:.2f}",
                 f"{base / v:.2f}" if base else "") for k, v in ms.items()]
        print(table(rows, ("size", "PriOr-RAFT forward", "s (median)", "speed-up vs official code")))
        sph, off = ms["ours, spherical"], ms["ours, official mode"]
        print(f"spherical / official mode: {sph / off:.2f} (target <= 1.1)")
        if base:
            print(f"official code / official mode: {base / off:.2f} (target >= 1.5)")
        print()
    if not args.no_memory:
        rows = []
        for name in args.models or list_models():
            for corr in args.corr:
                r = flow_command_peak(name, corr, args.size, args.iters, args.threads)
                if r.get("code"):
                    rows.append((name, corr, "failed", str(r.get("error"))))
                else:
                    rows.append((name, corr, f"{r['peak_mb']:.0f}", f"{r['s']:.1f}"))
                print(f"  {name} --corr {corr}: {rows[-1][2]} MB, {rows[-1][3]} s", flush=True)
        print(table(rows, ("model", "--corr", f"peak RSS MB ({args.size}x{2 * args.size})", "wall s")))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
