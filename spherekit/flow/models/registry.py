"""The model registry: models by name (the ptlflow / timm convention).

`get_model("prior-raft", geometry="official")` builds a registered model;
`list_models()` names them; `register_model("name")` decorates a
`spherekit.flow.models.base.FlowModel` subclass to add one. Names are lower case,
words joined by hyphens (`raft`, `prior-raft`). The command-line entry points
(`spherekit train / evaluate / flow --model NAME`) resolve their models here.
"""

from __future__ import annotations

import inspect
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from ...errors import InputError, InputTypeError

__all__ = ["ModelSpec", "get_model", "list_models", "model_spec", "register_model"]

_NAME = re.compile(r"^[a-z0-9]+(-[a-z0-9]+)*$")
T = TypeVar("T")


@dataclass(frozen=True)
class ModelSpec:
    """A registered model: its `name`, the class that builds it, a one-line `description`, whether it is dual-view."""

    name: str
    cls: type
    description: str
    dual_view: bool

    @property
    def learned(self) -> bool:
        """Whether the model has weights to train or load (`FlowModel.learned`; False for `"tanimg-dis"`)."""
        return bool(getattr(self.cls, "learned", True))

    @property
    def options(self) -> tuple[str, ...]:
        """The keyword options of the model's constructor (besides `geometry`)."""
        params = inspect.signature(self.cls).parameters
        return tuple(p for p in params if p not in ("self", "geometry")
                     and params[p].kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY))


_REGISTRY: dict[str, ModelSpec] = {}


def register_model(name: str, *, description: str = "") -> Callable[[type[T]], type[T]]:
    """Class decorator: register a `FlowModel` subclass under `name` (lower case, hyphens).

    The class must accept `geometry=` (and its other options) as keyword arguments.

    Returns:
        The decorator; it returns the class unchanged.

    Raises:
        ValueError: a malformed name, or a name already taken by another class.
        TypeError: the class is not a `FlowModel`.
    """
    if not isinstance(name, str) or not _NAME.match(name):
        raise InputError(f"model names are lower case words joined by hyphens (e.g. 'prior-raft'), got {name!r}")

    def decorate(cls: type[T]) -> type[T]:
        from .base import FlowModel

        if not (isinstance(cls, type) and issubclass(cls, FlowModel)):
            raise InputTypeError(f"register_model needs a FlowModel subclass, got {cls!r}")
        old = _REGISTRY.get(name)
        same = old is not None and (old.cls.__module__, old.cls.__qualname__) == (cls.__module__, cls.__qualname__)
        if old is not None and not same:
            raise InputError(f"model name {name!r} is already registered for {old.cls.__module__}.{old.cls.__qualname__}")
        doc = (cls.__doc__ or "").strip().splitlines()
        _REGISTRY[name] = ModelSpec(name, cls, description or (doc[0] if doc else ""), bool(cls.dual_view))
        return cls

    return decorate


def list_models() -> list[str]:
    """The registered model names, sorted.

    Returns:
        The names, sorted.

    Examples:
        >>> from spherekit.flow import list_models
        >>> {"raft", "prior-raft"} <= set(list_models())
        True
    """
    return sorted(_REGISTRY)


def model_spec(name: str) -> ModelSpec:
    """The `ModelSpec` of a registered model (`ValueError` naming the registered ones otherwise).

    Returns:
        The model's registry entry.
    """
    if name not in _REGISTRY:
        raise InputError(f"unknown model {name!r}; registered models: {', '.join(list_models())}")
    return _REGISTRY[name]


def get_model(name: str, geometry: Any = "spherical", **options: Any) -> Any:
    """Build the registered model `name` with `geometry` and its constructor `options`.

    Args:
        name: a name from `list_models()`.
        geometry: `"spherical"`, `"official"` or a `Geometry` instance.
        **options: the model's keyword options (e.g. `view="x45"`, `mixed_precision=True`).

    Returns:
        The model (a `FlowModel`), in training mode like any new `nn.Module`.

    Raises:
        ValueError: unknown model name.
        TypeError: an option the model does not take (the message lists those it takes).

    Examples:
        >>> from spherekit.flow import get_model
        >>> model = get_model("prior-raft", geometry="official")
        >>> type(model).__name__, model.geometry.name, model.view.name
        ('PriorRAFT', 'official', 'x90')
    """
    spec = model_spec(name)
    unknown = sorted(set(options) - set(spec.options))
    if unknown:
        raise InputTypeError(f"model {name!r} takes the options {spec.options}, got unknown {unknown}")
    return spec.cls(geometry=geometry, **options)
