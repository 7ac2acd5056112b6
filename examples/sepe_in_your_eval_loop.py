"""SEPE (and EPE by region) in your own evaluation loop, with a streaming accumulator.

Replace ``batches()`` with your data loader and ``predict()`` with your model:
``FlowMetricAccumulator.update`` takes numpy arrays or torch tensors (on any
device) of shape ``(B, 2, H, W)``, and ``compute()`` gives the same numbers as
one call on the whole dataset, however it was split into batches. The protocol
names every choice (units, aggregation, endpoint rule, regions), so the numbers
are comparable with the paper you name.

    python examples/sepe_in_your_eval_loop.py
    python examples/sepe_in_your_eval_loop.py --size 16 --steps 2     # tiny, for CI
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator

import numpy as np

import spherekit as sk
from spherekit.flowfields import rotation_flow
from spherekit.metrics import FlowMetricAccumulator, epe, flow_metrics, sepe


def batches(n_batches: int, batch_size: int, H: int, W: int, seed: int = 0) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Stand-in for a data loader: ground-truth flows of random camera rotations, with a validity mask."""
    for b in range(n_batches):
        Q = sk.random_rotation(batch_size, max_angle=np.radians(10.0), seed=seed + b)  # (B, 3, 3)
        gt = np.asarray(rotation_flow(Q, H, W), dtype=np.float32)                        # (B, 2, H, W)
        valid = np.ones((batch_size, H, W), dtype=bool)
        valid[:, :, : W // 16] = False  # e.g. a region without ground truth
        yield gt, valid


def predict(gt: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Stand-in for a model: the ground truth with 0.5 px noise."""
    return gt + rng.normal(0.0, 0.5, gt.shape).astype(np.float32)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=128, help="ERP height (width 2H)")
    parser.add_argument("--steps", type=int, default=8, help="number of batches")
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--protocol", default="prior", choices=("prior", "mpf", "tanimg", "spherekit", "default"))
    args = parser.parse_args(argv)
    H, W = args.size, 2 * args.size
    rng = np.random.default_rng(0)

    acc = FlowMetricAccumulator(args.protocol)  # or FlowMetricAccumulator("prior", unit="deg", area_weighted=True)
    all_pred, all_gt, all_valid = [], [], []
    for step, (gt, valid) in enumerate(batches(args.steps, args.batch_size, H, W)):
        pred = predict(gt, rng)
        acc.update(pred, gt, valid)                 # a few numbers per image are kept, not the flows
        if step == 0:                               # per-pixel maps, e.g. to log an error image
            angle = sepe(pred, gt)                  # (B, H, W) radians: geodesic angle between endpoint rays
            pixels = epe(pred, gt)                  # (B, H, W) pixels
            print(f"batch 0: mean SEPE {np.degrees(angle[valid]).mean():.3f} deg, "
                  f"mean EPE {pixels[valid].mean():.3f} px")
        all_pred.append(pred), all_gt.append(gt), all_valid.append(valid)

    result = acc.compute()
    print(f"{acc.n_images} images, protocol {result.protocol.name!r} (SEPE in {result.protocol.unit}):")
    print(result)
    # streaming equals one call on everything, bit for bit
    once = flow_metrics(np.concatenate(all_pred), np.concatenate(all_gt), valid=np.concatenate(all_valid),
                        protocol=args.protocol)
    assert once.values == result.values
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
