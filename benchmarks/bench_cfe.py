"""Cyclic flow estimation (PanoFlow's CFE) measured: a trained RAFT on yaw pairs whose motion crosses the seam.

    python benchmarks/bench_cfe.py --checkpoint RAFT.pth [--height 64] [--pairs 16] [--iters 4]

`RAFT.pth`: a spherekit RAFT state dict (e.g. an ablation job's `final.pth`). The pairs are
`spherekit.data.render_pair` scenes (`mixed` room / objects, seeds 0..pairs-1) with a pure camera
yaw of ±10°, ±20°, ±30° and ±45° (cycled; every pixel moves horizontally, those near the seam across
it) and no translation. Each row scores one model and inference mode with the PriOr-Flow protocol
(EPE in px, SEPE in mrad, `spherekit.metrics`) over all pixels and over the pixels whose exact
motion crosses the seam (their endpoint `x + u` leaves `[-0.5, W - 0.5)`):

* `spherical`: the weights as trained (circular padding, seamless cost lookups);
* `planar`: the same weights with `geometry="official"` (RAFT's zero padding and planar lookups,
  what PanoFlow's RAFT is), on pairs rendered at twice the height (its smallest size is 128 rows).

Each with no wrapper, with CFE `center` fusion (spherekit's default) and CFE `min` (PanoFlow's code).
Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import set_threads

YAWS = (10.0, -20.0, 30.0, -45.0, -10.0, 20.0, -30.0, 45.0)


def pairs(height: int, count: int) -> list[dict[str, Any]]:
    import numpy as np

    from spherekit.data import render_pair
    from spherekit.projections import view_rotation

    out = []
    for i in range(count):
        yaw = YAWS[i % len(YAWS)]
        s = render_pair(height, 2 * height, rotation=view_rotation(yaw=yaw), seed=i,
                        scene="room" if i % 2 else "objects", supersample=1, texture_size=64)
        out.append({"image1": 255.0 * s["image1"], "image2": 255.0 * s["image2"], "flow": s["flow"],
                    "yaw": yaw})
        assert np.isfinite(s["flow"]).all()
    return out


def crossing(flow: Any) -> Any:
    """Pixels `(H, W)` whose motion `(2, H, W)` crosses the seam: `x + u` outside `[-0.5, W - 0.5)`."""
    import numpy as np

    W = flow.shape[-1]
    end = np.arange(W)[None, :] + flow[0]
    return (end < -0.5) | (end >= W - 0.5)


def evaluate(model: Any, data: Sequence[dict[str, Any]], iters: int, cfe: str | None) -> dict[str, float]:
    import numpy as np
    import torch

    import spherekit.metrics as skm
    from spherekit.flow import cyclic_flow

    model.eval()
    endpoint = skm.FlowMetricAccumulator("prior").protocol.endpoint
    epe_all, epe_x, sepe_all, sepe_x = [], [], [], []
    for s in data:
        a, b = (torch.from_numpy(np.ascontiguousarray(s[k]))[None].float() for k in ("image1", "image2"))

        def est(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
            return model(x, y, iters=iters, test_mode=True)[1]

        with torch.no_grad():
            pred = (est(a, b) if cfe is None else cyclic_flow(est, a, b, fusion=cfe))[0].numpy()
        gt = s["flow"]
        e = np.asarray(skm.epe(pred, gt), np.float64)
        se = 1e3 * np.asarray(skm.sepe(pred, gt, endpoint=endpoint), np.float64)
        m = crossing(gt)
        epe_all.append(e.mean())
        sepe_all.append(se.mean())
        epe_x.append(e[m].mean())
        sepe_x.append(se[m].mean())
    return {"epe": float(np.mean(epe_all)), "epe_seam": float(np.mean(epe_x)),
            "sepe": float(np.mean(sepe_all)), "sepe_seam": float(np.mean(sepe_x))}


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", required=True, help="a spherekit RAFT state dict (.pth)")
    p.add_argument("--height", type=int, default=64, help="ERP height of the spherical rows (planar: twice)")
    p.add_argument("--pairs", type=int, default=16)
    p.add_argument("--iters", type=int, default=4)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args(argv)
    set_threads(args.threads)
    from spherekit.flow import get_model, load_checkpoint

    print(f"{args.pairs} yaw pairs (yaw {', '.join(f'{y:+.0f}' for y in YAWS[:args.pairs])} deg), "
          f"{args.iters} iterations; EPE px, SEPE mrad; 'seam': pixels whose motion crosses the seam\n")
    print("| model | geometry | size | CFE | EPE | EPE seam | SEPE | SEPE seam |")
    print("|---|---|---|---|---|---|---|---|")
    for geometry, height in (("spherical", args.height), ("official", 2 * args.height)):
        model = get_model("raft", geometry=geometry)
        load_checkpoint(model, args.checkpoint)
        data = pairs(height, args.pairs)
        for cfe in (None, "center", "min"):
            r = evaluate(model, data, args.iters, cfe)
            print(f"| RAFT | {geometry} | {height}x{2 * height} | {cfe or 'none'} | {r['epe']:.3f} | "
                  f"{r['epe_seam']:.3f} | {r['sepe']:.2f} | {r['sepe_seam']:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
