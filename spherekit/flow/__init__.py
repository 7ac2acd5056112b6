"""Optical-flow networks for ERP panoramas: PriOr-RAFT, RAFT, GMA, SKFlow (official-checkpoint compatible).

Public API:
    * :class:`PriorRAFT` — dual-view PriOr-RAFT, ``geometry="spherical" | "official"``;
    * :class:`RAFT` — the RAFT baseline, same geometry switch;
    * `GMA`, `SKFlow` — the GMA and SKFlow planar baselines, same geometry switch;
    * :class:`DCCL`, :class:`ODDC` — PriOr-RAFT's cost lookup and update cell;
    * :func:`load_checkpoint` — official / RAFT checkpoints into either model;
    * :func:`sequence_loss`, :func:`prior_sequence_loss` — the training losses (Eq. 17–18);
    * :func:`estimate_flow` (any panorama size), :func:`evaluate` (spherekit metrics),
      :func:`train` / :class:`TrainConfig` (the official recipe); command-line entry points
      ``spherekit flow`` / ``evaluate`` / ``train`` (``infer.main``, ``evaluate.main``, ``train.main``).
"""

from .checkpoint import LoadReport, load_checkpoint
from .dccl import DCCL, OfficialCrossView
from .gma import GMA
from .infer import estimate_flow
from .loss import orthogonal_ground_truth, pixel_weights, prior_sequence_loss, sequence_loss
from .oddc import ODDC, ODDCMotionEncoder
from .prior_raft import PriorRAFT, PriorRAFTOutput
from .raft import RAFT
from .skflow import SKFlow

__all__ = [
    "PriorRAFT", "PriorRAFTOutput", "RAFT", "GMA", "SKFlow", "DCCL", "OfficialCrossView", "ODDC", "ODDCMotionEncoder",
    "load_checkpoint", "LoadReport", "sequence_loss", "prior_sequence_loss", "orthogonal_ground_truth",
    "pixel_weights", "estimate_flow", "evaluate", "train", "TrainConfig",
]

# The entry-point modules load on first use, so that ``python -m spherekit.flow.train`` (and ``evaluate``)
# does not import them twice (runpy's warning about a module already in sys.modules).
_LAZY = {"evaluate": ("evaluate", "evaluate"), "train": ("train", "train"), "TrainConfig": ("train", "TrainConfig")}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        module, _ = _LAZY[name]
        mod = importlib.import_module(f"{__name__}.{module}")
        # importing the submodule bound its name (``train``) to the module: bind the public objects instead
        for key, (m, attr) in _LAZY.items():
            if m == module:
                globals()[key] = getattr(mod, attr)
        return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
