"""Optical-flow networks for ERP panoramas: PriOr-RAFT and RAFT (official-checkpoint compatible), by name.

Public API:
    * `get_model(name, geometry=..., **options)`, `list_models()`, `register_model(name)` — the
      model registry (`"raft"`, `"gma"`, `"skflow"`, `"prior-raft"`, `"prior-gma"`, `"prior-skflow"`);
    * `PriorRAFT` — dual-view PriOr-RAFT, `geometry="spherical" | "official"`, `view="x90" | "x45" | "y90"`;
    * `PriorGMA`, `PriorSKFlow` — the same dual-branch design on GMA's and SKFlow's parts;
    * `RAFT`, `GMA`, `SKFlow` — the planar baselines, same geometry switch;
    * `FlowModel`, `IterativeFlowModel`, `DualViewFlowModel`, `FlowOutput` — the model interface and
      the two drivers new models are built on; `PlanarParts` (`GlobalMotionParts`, `SKFlowParts`) —
      a planar model's parts, declared once for both drivers; `prior_variant(X)` — the PriOr
      version of a planar model `X` (see `docs/models.md`);
    * `Geometry`, `SphericalGeometry`, `OfficialRAFTGeometry`, `OfficialPriorGeometry`, `View` — the geometries;
    * `DCCL`, `ODDCMotionEncoder`, `SKODDCMotionEncoder` — PriOr's cost lookup and dual-view motion encoders;
    * `load_checkpoint` — official checkpoints, planar → dual-view transfer;
    * `sequence_loss`, `prior_sequence_loss`, `orthogonal_ground_truth` — the training losses (Eq. 17–18);
    * `planar_on_sphere` — any planar flow model (`adapters`: spherekit's networks, torchvision's RAFT) run on
      tangent images, cubemap faces or perspective views and merged on the sphere; registered as
      `"tanimg-raft"` and `"cubemap-raft"` (`TanImgRAFT`, `CubemapRAFT`; see `docs/planar-on-sphere.md`);
    * `cyclic_flow`, `fuse_cyclic` — PanoFlow's cyclic flow estimation around the seam, for any estimator;
      `PanoFlowRAFT` (`"panoflow-raft"`) — RAFT with it at inference (see `docs/baselines.md`);
    * `TanImgDIS`, `ERPDIS` — OpenCV's DIS (weight-free) on tangent images and on the wrapped panorama,
      registered as `"tanimg-dis"` (the default of `spherekit flow`) and `"erp-dis"` (`docs/baselines.md`);
    * `SphereNetRAFT` (`"spherenet-raft"`: `SphereConv2d` encoders) and `SLOFRAFT` (`"slof-raft"`:
      `SLOFRecipe` training) — two of the paper's comparison methods (see `docs/baselines.md`);
    * `estimate_flow` (any panorama size), `evaluate` (spherekit metrics), `train` / `TrainConfig` (the
      official recipe); their command lines are `spherekit flow` / `evaluate` / `train`
      (`spherekit.cli`), each with `--model NAME`.

Layout: `geometry/` (the `Geometry` interface, the spherical and the official geometries, the
resolver), `blocks/` (encoders, correlation, update blocks, attention, DCCL, ODDC), `models/`
(the interface, the planar and dual-view drivers, the registered networks, planar-on-sphere),
`training/` (losses, checkpoints, the training loop, evaluation) and `inference` (`estimate_flow`).
"""

from .blocks.dccl import DCCL, DCCLPyramids
from .blocks.oddc import ODDCMotionEncoder
from .blocks.skflow import SKODDCMotionEncoder
from .blocks.sphere_conv import SphereConv2d, to_sphere_conv
from .cyclic import cyclic_flow, fuse_cyclic
from .geometry import GEOMETRIES, resolve_geometry
from .geometry.base import VIEWS, Geometry, View, resolve_view
from .geometry.official import OfficialPriorGeometry, OfficialRAFTGeometry
from .geometry.spherical import SphericalGeometry
from .inference import estimate_flow
from .models.adapters import FlowModelAdapter, TorchvisionRAFTAdapter, as_planar_model, torchvision_raft
from .models.base import FlowModel, FlowOutput
from .models.dis import ERPDIS, DISPlanarModel, TanImgDIS
from .models.dual_view import DualViewFlowModel, prior_variant
from .models.gma import GMA
from .models.iterative import IterativeFlowModel
from .models.mpf import MPFPWC
from .models.panoflow import PanoFlowRAFT
from .models.parts import GlobalMotionParts, PlanarParts, SKFlowParts
from .models.planar_on_sphere import CubemapRAFT, PlanarOnSphereModel, TanImgRAFT, planar_on_sphere, render_views
from .models.prior_gma import PriorGMA
from .models.prior_raft import PriorRAFT, PriorRAFTOutput
from .models.prior_skflow import PriorSKFlow
from .models.pwc import PWCNet
from .models.raft import RAFT
from .models.registry import ModelSpec, get_model, list_models, model_spec, register_model
from .models.skflow import SKFlow
from .models.slof_raft import SLOFRAFT
from .models.spherenet_raft import SphereNetParts, SphereNetRAFT
from .training.checkpoint import LoadReport, load_checkpoint
from .training.evaluation import evaluate
from .training.loop import TrainConfig, train
from .training.loss import orthogonal_ground_truth, prior_sequence_loss, sequence_loss
from .training.slof import SLOFRecipe

__all__ = [
    "get_model", "list_models", "register_model", "model_spec", "ModelSpec",
    "PriorRAFT", "PriorRAFTOutput", "PriorGMA", "PriorSKFlow", "RAFT", "GMA", "SKFlow",
    "FlowModel", "FlowOutput", "IterativeFlowModel", "DualViewFlowModel",
    "PlanarParts", "GlobalMotionParts", "SKFlowParts", "prior_variant",
    "Geometry", "SphericalGeometry", "OfficialRAFTGeometry", "OfficialPriorGeometry", "View", "GEOMETRIES", "VIEWS",
    "resolve_geometry", "resolve_view", "DCCL", "DCCLPyramids", "ODDCMotionEncoder", "SKODDCMotionEncoder",
    "load_checkpoint", "LoadReport", "sequence_loss", "prior_sequence_loss", "orthogonal_ground_truth",
    "estimate_flow", "evaluate", "train", "TrainConfig",
    "planar_on_sphere", "render_views", "PlanarOnSphereModel", "TanImgRAFT", "CubemapRAFT",
    "FlowModelAdapter", "TorchvisionRAFTAdapter", "as_planar_model", "torchvision_raft",
    "PanoFlowRAFT", "cyclic_flow", "fuse_cyclic",
    "TanImgDIS", "ERPDIS", "DISPlanarModel",
    "SphereNetRAFT", "SphereNetParts", "SphereConv2d", "to_sphere_conv", "SLOFRAFT", "SLOFRecipe",
    "PWCNet", "MPFPWC",
]
