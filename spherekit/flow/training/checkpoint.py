"""Load official checkpoints (PriOr-RAFT, RAFT, ...) into spherekit's flow models.

Accepted sources: a path (`torch.load` with `weights_only=True`) or an
in-memory mapping; a bare state dict or a training checkpoint holding it under
`"state_dict"`, `"model"` or `"model_state_dict"`; keys with any number of
`module.` (DataParallel) or `_orig_mod.` (`torch.compile`) prefixes.

Planar → dual-view (RAFT → PriOr-RAFT, the official `load_things_ckpt` used to
start training from FlyingThings weights): the model declares it
(`FlowModel.planar_transfer`): the encoders and `update_block` load directly,
and the primitive branch (`ODDC`) is copied from the planar `update_block`
except its dual-view motion encoder, which keeps its initialisation (reported
in `missing`, the expected outcome, not an error).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import torch
import torch.nn as nn

from ...errors import InputError, InputTypeError
from ..models.dual_view import DualViewFlowModel

__all__ = ["CheckpointError", "LoadReport", "load_checkpoint", "read_checkpoint", "unwrap_state_dict"]

_WRAPPER_KEYS = ("state_dict", "model", "model_state_dict")
_PREFIXES = ("module.", "_orig_mod.")


class CheckpointError(ValueError):
    """A file that is not a PyTorch checkpoint spherekit can read (`torch.save` of tensors and plain data)."""


def _gist(exc: BaseException) -> str:
    """torch.load's reason as `": <reason>"`, in a few words (its long advice about `weights_only` left out)."""
    text = " ".join(str(exc).split())
    marker = "WeightsUnpickler error:"
    if isinstance(exc, EOFError):
        text = "the file is empty or cut short"
    elif marker in text:
        text = text.split(marker, 1)[1].split(". ")[0].strip()
    elif not isinstance(exc, RuntimeError) or "weights_only" in text:
        text = ""  # e.g. IndexError or KeyError('101') of a text file: nothing worth saying
    return f": {text}" if text and len(text) <= 120 else ""


def read_checkpoint(path: str | os.PathLike, map_location: str | torch.device = "cpu",
                    weights_only: bool = True) -> Any:
    """`torch.load(path)`, with any file torch cannot read as one `CheckpointError` naming it.

    Args:
        path: a file written by `torch.save`.
        map_location: passed to `torch.load`.
        weights_only: passed to `torch.load` (tensors and plain data only; `False` for trusted files).

    Raises:
        CheckpointError: the file is not a torch checkpoint (a text file, an empty or truncated
            file, another format, or Python objects refused with `weights_only`).
        OSError: the file cannot be opened.
    """
    name = os.fspath(path)
    with open(name, "rb") as f:  # a missing or unreadable file: open()'s OSError, naming it
        try:
            with warnings.catch_warnings():  # torch's pickle warnings would add lines to a one-line error
                warnings.simplefilter("ignore")
                return torch.load(f, map_location=map_location, weights_only=weights_only)
        except OSError:
            raise
        except Exception as exc:  # noqa: BLE001 - torch.load raises IndexError, KeyError, EOFError, pickle errors...
            raise CheckpointError(f"{name} is not a PyTorch checkpoint (a torch.save file of tensors)"
                                  f"{_gist(exc)}") from exc


@dataclass
class LoadReport:
    """What [`load_checkpoint`][spherekit.flow.training.checkpoint.load_checkpoint] did.

    Attributes:
        loaded: model keys taken from the checkpoint under the same name.
        copied: `{model_key: checkpoint_key}` taken from another name (planar → dual-view).
        missing: model keys left at their current values.
        unexpected: checkpoint keys not used.
        mismatched: `{key: (checkpoint_shape, model_shape)}` skipped for their shape.
        source: `"dual-view"` or `"planar"` (what the checkpoint looks like).
    """

    loaded: list[str] = field(default_factory=list)
    copied: dict[str, str] = field(default_factory=dict)
    missing: list[str] = field(default_factory=list)
    unexpected: list[str] = field(default_factory=list)
    mismatched: dict[str, tuple[tuple[int, ...], tuple[int, ...]]] = field(default_factory=dict)
    source: str = "planar"


def unwrap_state_dict(obj: Any) -> dict[str, torch.Tensor]:
    """Find the state dict in a checkpoint object and strip `module.` / `_orig_mod.` prefixes."""
    if not isinstance(obj, Mapping):
        raise InputTypeError(f"checkpoint must be a mapping (state dict or training checkpoint), got {type(obj).__name__}")
    for k in _WRAPPER_KEYS:
        if k in obj and isinstance(obj[k], Mapping):
            obj = obj[k]
            break
    out: dict[str, torch.Tensor] = {}
    for key, value in obj.items():
        if not isinstance(key, str):
            raise InputTypeError(f"state-dict keys must be str, got {type(key).__name__}")
        k = key
        changed = True
        while changed:
            changed = False
            for p in _PREFIXES:
                if k.startswith(p):
                    k, changed = k[len(p):], True
        if not isinstance(value, torch.Tensor):
            raise InputTypeError(f"state-dict entry {key!r} must be a tensor, got {type(value).__name__}")
        if k in out:
            raise InputError(f"checkpoint key {key!r} collides with another key after removing prefixes")
        out[k] = value
    return out


def load_checkpoint(
    model: nn.Module,
    path_or_state_dict: str | os.PathLike | Mapping[str, Any],
    strict: bool = True,
    map_location: str | torch.device = "cpu",
    weights_only: bool = True,
) -> LoadReport:
    """Load official weights into `model` (any `nn.Module`; a `FlowModel` may declare a planar transfer).

    Args:
        model: the model to fill in place.
        path_or_state_dict: a checkpoint file or an already loaded mapping.
        strict: raise `KeyError` on missing / unexpected keys and `ValueError` on
            shape mismatches (for a planar checkpoint in a dual-view model, the primitive
            branch's motion encoder may be missing).
        map_location: passed to `torch.load`.
        weights_only: passed to `torch.load`; set `False` only for trusted files
            whose training state holds arbitrary Python objects.

    Returns:
        A [`LoadReport`][spherekit.flow.training.checkpoint.LoadReport].

    Raises:
        CheckpointError: a file that is not a torch checkpoint (`read_checkpoint`).
        TypeError: the checkpoint holds no state dict of tensors.
        KeyError: with `strict`, keys missing or unexpected.
        ValueError: with `strict`, tensors of other shapes.

    Examples:
        >>> from spherekit.flow import PriorRAFT, load_checkpoint
        >>> model = PriorRAFT()
        >>> report = load_checkpoint(model, model.state_dict())
        >>> len(report.loaded), report.missing
        (217, [])
    """
    if isinstance(path_or_state_dict, (str, os.PathLike)):
        obj = read_checkpoint(path_or_state_dict, map_location=map_location, weights_only=weights_only)
    else:
        obj = path_or_state_dict
    ckpt = unwrap_state_dict(obj)
    own = model.state_dict()
    transfer: tuple[str, str, str] | None = getattr(model, "planar_transfer", None)  # (model, checkpoint, kept) prefixes
    primitive = (transfer or DualViewFlowModel.planar_transfer or ("ODDC.",))[0]
    dual_ckpt = any(k.startswith(primitive) for k in ckpt)
    # the transfer that applies: a planar checkpoint loaded into a model that declares one
    planar = transfer if transfer is not None and not dual_ckpt and any(k.startswith(transfer[1]) for k in ckpt) else None
    report = LoadReport(source="dual-view" if dual_ckpt else "planar")
    new_state: dict[str, torch.Tensor] = {}
    used: set[str] = set()
    for key, cur in own.items():
        src = key
        kept = planar is not None and bool(planar[2]) and key.startswith(planar[2])  # left at initialisation
        if planar is not None and key not in ckpt and key.startswith(planar[0]) and not kept:
            src = planar[1] + key[len(planar[0]):]
        if src not in ckpt:
            report.missing.append(key)
            continue
        val = ckpt[src]
        if tuple(val.shape) != tuple(cur.shape):
            report.mismatched[key] = (tuple(val.shape), tuple(cur.shape))
            continue
        new_state[key] = val.to(dtype=cur.dtype)
        used.add(src)
        if src == key:
            report.loaded.append(key)
        else:
            report.copied[key] = src
    report.unexpected = [k for k in ckpt if k not in used]
    if strict:
        if report.mismatched:
            k, (a, b) = next(iter(report.mismatched.items()))
            raise InputError(f"checkpoint shape mismatch for {len(report.mismatched)} key(s), e.g. {k!r}: "
                             f"checkpoint {a}, model {b}")
        missing = [k for k in report.missing if not (planar is not None and planar[2] and k.startswith(planar[2]))]
        if missing or report.unexpected:
            raise KeyError(f"checkpoint does not match the model: missing {missing[:5]}"
                           f"{' ...' if len(missing) > 5 else ''} ({len(missing)}), unexpected "
                           f"{report.unexpected[:5]}{' ...' if len(report.unexpected) > 5 else ''} "
                           f"({len(report.unexpected)})")
    model.load_state_dict(new_state, strict=False)
    return report
