"""The options the flow commands (`spherekit flow`, `train`, `evaluate`) declare, without importing torch.

`spherekit flow --help` builds its parser from these static names (each kept equal to the library's
by a test), so the help of a model command costs no torch import; the commands import torch when
they run.
"""

from __future__ import annotations

import argparse
import sys

__all__ = [
    "CORR_BUDGET_MIB",
    "CORR_MODE_NAMES",
    "DEFAULT_MODEL",
    "FIT_NAMES",
    "GEOMETRY_NAMES",
    "MODEL_NAMES",
    "VIEW_NAMES",
    "WEIGHT_FREE_MODEL",
    "add_device_argument",
    "add_model_arguments",
    "model_names",
]

MODEL_NAMES: tuple[str, ...] = (
    "cubemap-raft", "erp-dis", "gma", "mpf-pwc", "panoflow-raft", "prior-gma", "prior-raft", "prior-skflow", "pwc",
    "raft", "skflow", "slof-raft", "spherenet-raft", "tanimg-dis", "tanimg-raft",
)
"""The registered flow models, `spherekit.flow.list_models()`, named without importing torch (for `--help`)."""

GEOMETRY_NAMES: tuple[str, ...] = ("spherical", "official")
"""`spherekit.flow.GEOMETRIES`"""
VIEW_NAMES: tuple[str, ...] = ("x90", "x45", "y90")
"""the named second views of the dual-view models, `tuple(spherekit.flow.VIEWS)`"""
FIT_NAMES: tuple[str, ...] = ("resize", "pad")
"""`spherekit.flow.inference.FITS`"""
CORR_MODE_NAMES: tuple[str, ...] = ("auto", "all-pairs", "on-demand")
"""`spherekit.flow.blocks.ondemand.CORR_MODES`"""
CORR_BUDGET_MIB = 256
"""`spherekit.flow.blocks.ondemand.CORR_BUDGET` in MiB"""

DEFAULT_MODEL = "prior-raft"
"""the model of the flow commands given a checkpoint and no `--model`"""
WEIGHT_FREE_MODEL = "tanimg-dis"
"""the model of `spherekit flow` without `--model` and `--checkpoint` (weight-free: it works with no weights)"""


def model_names() -> list[str]:
    """The models `--model` accepts: `MODEL_NAMES`, and any registered since if `spherekit.flow` is loaded.

    Returns:
        The names, sorted.
    """
    names = set(MODEL_NAMES)
    registry = sys.modules.get("spherekit.flow.models.registry")
    if registry is not None:  # models registered in this process (register_model) are choices too
        names.update(registry.list_models())
    return sorted(names)


def add_model_arguments(parser: argparse.ArgumentParser, default: str | None = DEFAULT_MODEL,
                        default_help: str | None = None) -> None:
    """Add `--model` (a registered name), `--geometry`, `--view` and `--corr`.

    `default` is `--model`'s default (`None`: the command picks one, `default_help` says which).
    """
    parser.add_argument("--model", choices=model_names(), default=default, metavar="NAME",
                        help=f"a registered model: {', '.join(model_names())} (spherekit.flow.list_models(); "
                             f"what each is: spherekit.flow.model_spec(NAME).description) "
                             f"(default: {default_help or default})")
    parser.add_argument("--geometry", choices=GEOMETRY_NAMES, default="spherical",
                        help="the model's geometry (default: spherical)")
    parser.add_argument("--view", choices=VIEW_NAMES, default=None,
                        help="second view of a dual-view model (default: the model's, x90)")
    parser.add_argument("--corr", choices=CORR_MODE_NAMES, default=None,
                        help="cost lookups: all-pairs volumes, on-demand (RAFT's alternate correlation: less "
                             "memory, more time) or auto (default: all-pairs while the volumes fit "
                             f"{CORR_BUDGET_MIB} MiB, the finest levels on demand beyond)")


def add_device_argument(parser: argparse.ArgumentParser) -> None:
    """Add `--device` (default: `cuda` when available, else `cpu`); `check_device` validates it."""
    parser.add_argument("--device", default=None,
                        help="torch device, e.g. cpu, cuda, cuda:1 (default: cuda when available, else cpu)")
