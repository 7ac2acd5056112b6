"""Evaluate any registered flow model on flow datasets with spherekit's metrics (`spherekit evaluate`).

[`evaluate`][spherekit.flow.training.evaluation.evaluate] runs a model over sample dicts (the `spherekit.data`
format: `image1`, `image2` `([B,] 3, H, W)`, `flow` `([B,] 2, H, W)`,
optional `valid`) and summarises the errors with a
[`FlowMetricAccumulator`][spherekit.metrics.accumulator.FlowMetricAccumulator] under a named protocol
(`"prior"` reproduces the PriOr-Flow tables: 12 iterations, test mode).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sized
from typing import Any

import torch

from ...errors import InputError, InputTypeError
from ..inference import estimate_flow
from ..models.base import FlowModel

__all__ = ["build_dataset", "evaluate"]


def _batched(t: Any, dims: int, name: str) -> torch.Tensor:
    if not isinstance(t, torch.Tensor):
        raise InputTypeError(f"sample[{name!r}] must be a torch.Tensor, got {type(t).__name__}")
    return t[None] if t.dim() == dims else t


@torch.no_grad()
def evaluate(
    model: FlowModel,
    samples: Iterable[Mapping[str, Any]],
    *,
    iters: int = 12,
    protocol: Any = "prior",
    image_scale: float = 1.0,
    use_valid: bool | None = None,
    orthogonal: bool = False,
    limit: int | None = None,
    per_image: list[Any] | None = None,
    progress: bool = False,
) -> Any:
    """Summarise a model's flow errors over `samples`.

    Args:
        model: a `FlowModel` (e.g. `get_model("prior-raft")`; evaluated in eval mode on its own device).
        samples: iterable of sample dicts, single or batched (e.g. a dataset or a DataLoader).
        iters: refinement iterations (12 in the official evaluation).
        protocol: `spherekit.metrics` protocol name or object.
        image_scale: factor bringing the sample images to 0..255 (`255` for datasets
            built with the default `image_scale=1`).
        use_valid: pass the samples' `valid` masks to the metrics; default: not for
            `"prior"` (the official evaluation ignores them), yes otherwise.
        orthogonal: also score a dual-view model's second branch against the ground truth
            in view B (`flow_orthogonal` if the samples have it, else `flow` converted
            with the model's geometry and view).
        limit: stop after this many images.
        per_image: if a list, receives one [`FlowMetrics`][spherekit.metrics.accumulator.FlowMetrics] per image
            of the primitive branch (same protocol, valid masks as above), in order.
        progress: show a tqdm progress bar (per sample or batch).

    Returns:
        A [`FlowMetrics`][spherekit.metrics.accumulator.FlowMetrics], or `(primitive, orthogonal)`.
    """
    from spherekit.metrics import FlowMetricAccumulator

    if use_valid is None:
        use_valid = protocol != "prior"
    if orthogonal and not getattr(model, "dual_view", False):
        raise InputError(f"orthogonal=True needs a dual-view model (e.g. prior-raft), got {type(model).__name__}")
    acc = FlowMetricAccumulator(protocol)
    acc_b = FlowMetricAccumulator(protocol) if orthogonal else None
    seen = 0
    if progress:
        from tqdm.auto import tqdm

        total = limit if limit is not None else (len(samples) if isinstance(samples, Sized) else None)
        samples = tqdm(samples, total=total, desc="evaluate", dynamic_ncols=True)
    for sample in samples:
        im1 = _batched(sample["image1"], 3, "image1").float() * image_scale
        im2 = _batched(sample["image2"], 3, "image2").float() * image_scale
        gt = _batched(sample["flow"], 3, "flow").float()
        valid = sample.get("valid") if use_valid else None
        if valid is not None:
            valid = _batched(valid, 2, "valid")
        if limit is not None:
            take = max(0, limit - seen)
            im1, im2, gt = im1[:take], im2[:take], gt[:take]
            valid = None if valid is None else valid[:take]
            if take == 0:
                break
        out = estimate_flow(model, im1, im2, iters=iters, orthogonal=orthogonal)
        pred, pred_b = out if isinstance(out, tuple) else (out, None)
        acc.update(pred.cpu(), gt.cpu(), None if valid is None else valid.cpu())
        if acc_b is not None and pred_b is not None:
            if "flow_orthogonal" in sample:
                gt_b = _batched(sample["flow_orthogonal"], 3, "flow_orthogonal").float()[: gt.shape[0]]
                vb = sample.get("valid_orthogonal") if use_valid else None
                vb = None if vb is None else _batched(vb, 2, "valid_orthogonal")[: gt.shape[0]].cpu()
            else:
                gt_b, vb = model.orthogonal_ground_truth(gt, None if valid is None else valid.float())
                vb = vb.cpu() if use_valid else None
            acc_b.update(pred_b.cpu(), gt_b.cpu(), vb)
        seen += gt.shape[0]
        if limit is not None and seen >= limit:
            break
    if seen == 0:
        raise InputError("no samples to evaluate")
    if per_image is not None:
        per_image.extend(acc.per_image())
    return (acc.compute(), acc_b.compute()) if acc_b is not None else acc.compute()


def build_dataset(
    name: str,
    root: str | None,
    split: str,
    scene: str | None,
    orthogonal: bool = False,
    size: int = 256,
    length: int = 100,
    seed: int = 0,
) -> Any:
    """A registered `spherekit.data` dataset (`get_dataset`) for training and evaluation, images in 0..255.

    A dataset that reads files (`"mpf"`, `"flowscape"` or one added with `register_dataset`) gets
    `root`, `split`, `scene` (when given; else the dataset's default) and `orthogonal` (when true).
    One that reads no files gets those of `length`, `size` (`size x 2 size` panoramas) and `seed`
    its builder accepts; `"synthetic"` ([`SyntheticPanoramaDataset`][spherekit.data.dataset.SyntheticPanoramaDataset])
    is rendered at 1 sample per pixel with 64-px textures (fast), and `split` and `scene` do not apply to it.

    Returns:
        The dataset.

    Raises:
        InputError: an unknown dataset (the message lists the registered ones), a file dataset without
            `root`, or `scene` / `orthogonal` given to a dataset whose builder does not take them.
    """
    from spherekit.data import dataset_spec, get_dataset

    spec = dataset_spec(name)
    if spec.needs_root:
        if root is None:
            raise InputError(f"dataset {name!r} needs a root folder")
        options: dict[str, Any] = {"split": split, "image_scale": 255.0}
        if scene is not None:
            options["scene"] = scene
        if orthogonal:
            options["orthogonal"] = True
        accepted = _keywords(spec.factory)
        refused = sorted(k for k in ("scene", "orthogonal") if k in options and accepted is not None
                         and k not in accepted)
        if refused:
            raise InputError(f"dataset {name!r} takes no {' or '.join(refused)} option")
        return get_dataset(name, root, **options)
    if name == "synthetic":
        return get_dataset(name, length=length, size=(size, 2 * size), image_scale=255.0, seed=seed,
                           supersample=1, texture_size=64)
    wanted = {"length": length, "size": (size, 2 * size), "seed": seed, "image_scale": 255.0}
    accepted = _keywords(spec.factory)
    return get_dataset(name, **{k: v for k, v in wanted.items() if accepted is None or k in accepted})


def _keywords(factory: Any) -> set[str] | None:
    """The keyword names `factory` accepts, or None when it takes `**kwargs` (any name)."""
    import inspect

    params = inspect.signature(factory).parameters.values()
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return None
    return {p.name for p in params if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD,
                                                   inspect.Parameter.KEYWORD_ONLY)}


