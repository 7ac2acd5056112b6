"""Optical-flow networks for ERP panoramas: PriOr-RAFT and RAFT (official-checkpoint compatible), by name.

Public API:
    * `get_model(name, geometry=..., **options)`, `list_models()`, `register_model(name)` — the
      model registry (`"raft"`, `"gma"`, `"skflow"`, `"prior-raft"`);
    * `PriorRAFT` — dual-view PriOr-RAFT, `geometry="spherical" | "official"`, `view="x90" | "x45" | "y90"`;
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
from .prior_raft import PriorRAFT, PriorRAFTOutput
from .raft import RAFT
from .skflow import SKFlow
from .registry import ModelSpec, get_model, list_models, model_spec, register_model
from .spherical import SphericalGeometry
from .adapters import FlowModelAdapter, TorchvisionRAFTAdapter, as_planar_model, torchvision_raft
from .planar import CubemapRAFT, PlanarOnSphereModel, TanImgRAFT, planar_on_sphere, render_views

__all__ = [
    "get_model", "list_models", "register_model", "model_spec", "ModelSpec",
    "PriorRAFT", "PriorRAFTOutput", "RAFT", "GMA", "SKFlow", "GlobalMotionModel", "FlowModel", "FlowOutput", "IterativeFlowModel", "DualViewFlowModel",
    "Geometry", "SphericalGeometry", "OfficialRAFTGeometry", "OfficialPriorGeometry", "View", "GEOMETRIES", "VIEWS",
    "resolve_geometry", "resolve_view", "DCCL", "DCCLPyramids", "ODDC", "ODDCMotionEncoder",
    "load_checkpoint", "LoadReport", "sequence_loss", "prior_sequence_loss", "orthogonal_ground_truth",
    "estimate_flow", "evaluate", "train", "TrainConfig",
    "planar_on_sphere", "render_views", "PlanarOnSphereModel", "TanImgRAFT", "CubemapRAFT",
    "FlowModelAdapter", "TorchvisionRAFTAdapter", "as_planar_model", "torchvision_raft",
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
