"""Optical-flow networks for ERP panoramas: PriOr-RAFT and RAFT (official-checkpoint compatible), by name.

Public API:
    * `get_model(name, geometry=..., **options)`, `list_models()`, `register_model(name)` — the
      model registry (`"raft"`, `"gma"`, `"skflow"`, `"prior-raft"`, `"prior-gma"`, `"prior-skflow"`);
    * `PriorRAFT` — dual-view PriOr-RAFT, `geometry="spherical" | "official"`, `view="x90" | "x45" | "y90"`;
    * `PriorGMA`, `PriorSKFlow` — the same dual-branch design on GMA and SKFlow (`PriorGlobalMotionModel`);
    * `RAFT`, `GMA`, `SKFlow` — the planar baselines, same geometry switch;
    * `FlowModel`, `IterativeFlowModel`, `DualViewFlowModel`, `FlowOutput` — the model interface and
      the two drivers new models are built on (see `docs/models.md`);
    * `Geometry`, `SphericalGeometry`, `OfficialRAFTGeometry`, `OfficialPriorGeometry`, `View` — the geometries;
    * `DCCL`, `ODDC` — PriOr-RAFT's cost lookup and update cell;
    * `load_checkpoint` — official checkpoints, planar → dual-view transfer;
    * `sequence_loss`, `prior_sequence_loss`, `orthogonal_ground_truth` — the training losses (Eq. 17–18);
    * `planar_on_sphere` — any planar flow model (`adapters`: spherekit's networks, torchvision's RAFT) run on
      tangent images, cubemap faces or perspective views and merged on the sphere; registered as
      `"tanimg-raft"` and `"cubemap-raft"` (`TanImgRAFT`, `CubemapRAFT`; see `docs/planar-on-sphere.md`);
    * `estimate_flow` (any panorama size), `evaluate` (spherekit metrics), `train` / `TrainConfig` (the
      official recipe); command-line entry points `spherekit flow` / `evaluate` / `train`
      (`infer.main`, `evaluate.main`, `train.main`), each with `--model NAME`.
"""

import sys
import types

from .adapters import FlowModelAdapter, TorchvisionRAFTAdapter, as_planar_model, torchvision_raft
from .checkpoint import LoadReport, load_checkpoint
from .dccl import DCCL, DCCLPyramids
from .dual_view import DualViewFlowModel
from .geometry import GEOMETRIES, VIEWS, Geometry, View, resolve_geometry, resolve_view
from .gma import GMA, GlobalMotionModel
from .infer import estimate_flow
from .iterative import IterativeFlowModel
from .loss import orthogonal_ground_truth, prior_sequence_loss, sequence_loss
from .model import FlowModel, FlowOutput
from .oddc import ODDC, ODDCMotionEncoder
from .official_geometry import OfficialPriorGeometry, OfficialRAFTGeometry
from .planar import CubemapRAFT, PlanarOnSphereModel, TanImgRAFT, planar_on_sphere, render_views
from .prior_gma import PriorGlobalMotionModel, PriorGMA
from .prior_raft import PriorRAFT, PriorRAFTOutput
from .prior_skflow import PriorSKFlow, SKODDCMotionEncoder
from .raft import RAFT
from .registry import ModelSpec, get_model, list_models, model_spec, register_model
from .skflow import SKFlow
from .spherical import SphericalGeometry

__all__ = [
    "get_model", "list_models", "register_model", "model_spec", "ModelSpec",
    "PriorRAFT", "PriorRAFTOutput", "PriorGMA", "PriorSKFlow", "PriorGlobalMotionModel", "RAFT", "GMA", "SKFlow",
    "GlobalMotionModel", "FlowModel", "FlowOutput", "IterativeFlowModel", "DualViewFlowModel",
    "Geometry", "SphericalGeometry", "OfficialRAFTGeometry", "OfficialPriorGeometry", "View", "GEOMETRIES", "VIEWS",
    "resolve_geometry", "resolve_view", "DCCL", "DCCLPyramids", "ODDC", "ODDCMotionEncoder", "SKODDCMotionEncoder",
    "load_checkpoint", "LoadReport", "sequence_loss", "prior_sequence_loss", "orthogonal_ground_truth",
    "estimate_flow", "evaluate", "train", "TrainConfig",
    "planar_on_sphere", "render_views", "PlanarOnSphereModel", "TanImgRAFT", "CubemapRAFT",
    "FlowModelAdapter", "TorchvisionRAFTAdapter", "as_planar_model", "torchvision_raft",
]

# The entry-point modules load on first use, so that `python -m spherekit.flow.train` (and `evaluate`)
# does not import them twice (runpy's warning about a module already in sys.modules).
_LAZY = {"evaluate": ("evaluate", "evaluate"), "train": ("train", "train"), "TrainConfig": ("train", "TrainConfig")}


def _bind_public(module: types.ModuleType) -> None:
    """Bind the public objects of the entry-point submodule `module` (the function `train`, not the module)."""
    for key, (m, attr) in _LAZY.items():
        if f"{__name__}.{m}" == module.__name__:
            globals()[key] = getattr(module, attr)


class _FlowPackage(types.ModuleType):
    """This package's module type: importing `spherekit.flow.train` (or `evaluate`) by any route binds the
    package attribute to the function, never to the submodule the import system would set there."""

    def __setattr__(self, name: str, value: object) -> None:
        if isinstance(value, types.ModuleType) and name in _LAZY and value.__name__ == f"{__name__}.{name}":
            _bind_public(value)
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _FlowPackage


def __getattr__(name: str) -> object:
    if name in _LAZY:
        import importlib

        _bind_public(importlib.import_module(f"{__name__}.{_LAZY[name][0]}"))
        return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
