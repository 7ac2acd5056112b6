"""The model options shared by the flow entry points (`spherekit train`, `evaluate`, `flow`): `--model NAME` and co."""

from __future__ import annotations

import argparse
from typing import Any

from .geometry import GEOMETRIES, VIEWS
from .registry import get_model, list_models, model_spec

__all__ = ["add_model_arguments", "build_model"]


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """Add `--model` (a registered name), `--geometry` and `--view` (the second view of dual-view models)."""
    parser.add_argument("--model", choices=list_models(), default="prior-raft",
                        help="a registered model (spherekit.flow.list_models())")
    parser.add_argument("--geometry", choices=GEOMETRIES, default="spherical")
    parser.add_argument("--view", choices=tuple(VIEWS), default=None,
                        help="second view of a dual-view model (default: the model's, x90)")


def build_model(parser: argparse.ArgumentParser, args: argparse.Namespace, **options: Any) -> Any:
    """The model named by `add_model_arguments`' options (`parser.error` for a view given to a planar model)."""
    if args.view is not None:
        if not model_spec(args.model).dual_view:
            parser.error(f"--view needs a dual-view model; {args.model!r} has a single view")
        options["view"] = args.view
    return get_model(args.model, geometry=args.geometry, **options)
