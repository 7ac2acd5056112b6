"""The options and checks shared by the flow entry points (`spherekit flow`, `train`, `evaluate`).

`--model NAME` (any registered model), `--geometry`, `--view`, `--corr`, `--device`, the checkpoint
options and the size check, each reported as one line naming the option
(`spherekit.cli.CLIError`, exit code 2) before any heavy work.
"""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import torch

from ..flow.blocks.ondemand import CORR_BUDGET, check_corr_mode
from ..flow.models.registry import get_model, model_spec
from ..flow.training.checkpoint import CheckpointError, load_checkpoint
from ._common import CLIError, check_memory, progress_bar, require_file

__all__ = [
    "check_weights_option",
    "available_devices",
    "build_model",
    "check_device",
    "check_model_memory",
    "iteration_progress",
    "load_weights",
    "model_memory",
]

def build_model(args: argparse.Namespace, **options: Any) -> Any:
    """The model named by `add_model_arguments`' options (`CLIError` for a view given to a single-view model)."""
    if args.view is not None:
        if not model_spec(args.model).dual_view:
            raise CLIError(f"--view needs a dual-view model; --model {args.model} has a single view")
        options["view"] = args.view
    corr = getattr(args, "corr", None)
    if corr is not None:
        if "corr" not in model_spec(args.model).options:
            raise CLIError(f"--corr: --model {args.model} has no choice of cost lookup")
        options["corr"] = corr
    return get_model(args.model, geometry=args.geometry, **options)


def available_devices() -> list[str]:
    """The torch devices this machine can run on: `cpu`, then `cuda`, `cuda:0`, ... and `mps` where present."""
    devices = ["cpu"]
    if torch.cuda.is_available():
        devices += ["cuda"] + [f"cuda:{i}" for i in range(torch.cuda.device_count())]
    mps = getattr(torch.backends, "mps", None)
    if mps is not None and mps.is_available():
        devices.append("mps")
    return devices


def check_device(value: str | None, option: str = "--device") -> str:
    """The device `value` names (the default one for None), or `CLIError` listing the available devices.

    Examples:
        >>> check_device("cpu")
        'cpu'
    """
    if value is None:
        return "cuda" if torch.cuda.is_available() else "cpu"
    devices = available_devices()
    try:
        device = torch.device(value)
    except (RuntimeError, ValueError, TypeError):
        raise CLIError(f"{option} {value!r} is not a torch device; available: {', '.join(devices)}") from None
    name = str(device)
    if name in devices:
        return value
    if device.type == "cuda" and not torch.cuda.is_available():
        why = "this torch build has no CUDA support" if torch.version.cuda is None else "no CUDA GPU was found"
    elif device.type == "cuda":
        why = f"there are {torch.cuda.device_count()} CUDA device(s)"
    elif device.type == "cpu":
        why = "cpu takes no device index, pass cpu"
    else:
        why = f"{device.type!r} devices are not available here"
    raise CLIError(f"{option} {value}: {why}; available: {', '.join(devices)}")


def model_memory(H: int, W: int, *, batch: int = 1, dual_view: bool = True, training: bool = False,
                 corr: str = "auto") -> float:
    """Estimated peak memory in bytes of a RAFT-like model on `batch` pairs of `H x W` panoramas.

    The all-pairs cost volume grows with the square of the pixels (`(H W / 64)^2` entries of 4 bytes,
    plus its pyramid); the activations grow with the pixels (about 1.5 kB a pixel in inference, 15 kB
    in training with 12 iterations, measured on RAFT). A dual-view model holds two of each. With
    `corr="on-demand"` there is no volume; with `"auto"` (the models' default) the volumes take at
    most `spherekit.flow.blocks.ondemand.CORR_BUDGET`.
    """
    pixels = float(H) * float(W)
    views = 2 if dual_view else 1
    volumes = batch * views * 6.0 * (pixels / 64.0) ** 2
    if check_corr_mode(corr) == "on-demand":
        volumes = 0.0
    elif corr == "auto":
        volumes = min(volumes, float(CORR_BUDGET))
    return batch * views * (15_000.0 if training else 1_500.0) * pixels + volumes


def _device_memory(device: str) -> tuple[int | None, str]:
    dev = torch.device(device)
    if dev.type == "cuda":
        index = dev.index if dev.index is not None else torch.cuda.current_device()
        return int(torch.cuda.get_device_properties(index).total_memory), f"GPU {device}"
    return None, "this machine"  # check_memory's default: the physical memory


def check_model_memory(option: str, what: str, H: int, W: int, *, model: str, device: str, batch: int = 1,
                       training: bool = False, corr: str | None = None) -> None:
    """`CLIError` naming `option` when `model_memory` exceeds the memory of `device` (`corr`: `--corr`, None = auto)."""
    spec = model_spec(model)
    per_pixel = getattr(spec.cls, "bytes_per_pixel", None)  # a weight-free model's own measured figure
    needed = (batch * float(per_pixel) * H * W if per_pixel is not None
              else model_memory(H, W, batch=batch, dual_view=spec.dual_view, training=training, corr=corr or "auto"))
    available, where = _device_memory(device)
    check_memory(option, what, needed, available, where)


def check_weights_option(model: str, option: str, value: Any, *, required: bool) -> None:
    """`CLIError` for a checkpoint given to a weight-free model, or (`required`) none given to a learned one."""
    spec = model_spec(model)
    if not spec.learned and value is not None:
        raise CLIError(f"{option}: --model {model} is weight-free ({spec.description.split(' (')[0]}), it takes no "
                       "checkpoint")
    if spec.learned and value is None and required:
        raise CLIError(f"{option} is required for --model {model} (a learned model: its weights)")


def load_weights(model: Any, path: str | Path, option: str, name: str) -> Any:
    """`load_checkpoint(model, path)`, with a missing, unreadable or unfitting file as `CLIError` naming `option`."""
    p = require_file(path, option)
    try:
        return load_checkpoint(model, p)
    except CheckpointError as exc:
        raise CLIError(f"{option} {exc}") from exc
    except (KeyError, ValueError, TypeError) as exc:
        text = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
        raise CLIError(f"{option} {p} does not fit --model {name}: {text}") from exc


@contextlib.contextmanager
def iteration_progress(model: Any, iters: int, desc: str) -> Iterator[Any]:
    """A progress bar over the refinement iterations of `model` (on a terminal only; see `progress_bar`).

    The bar advances at every call of the model's `update_block` (once per iteration in the
    planar and the dual-view drivers); a model without one shows the bar without steps.
    """
    bar = progress_bar(iters, desc=desc, unit="iter")

    def step(*_: Any) -> None:  # a forward hook returning a value would replace the block's output
        bar.update(1)

    block = getattr(model, "update_block", None)
    hook = block.register_forward_hook(step) if isinstance(block, torch.nn.Module) else None
    try:
        yield bar
    finally:
        if hook is not None:
            hook.remove()
        bar.close()
