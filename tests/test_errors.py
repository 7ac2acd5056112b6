"""The error taxonomy: user errors are `InputError` / `InputTypeError`, checked from the source."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

import spherekit as sk
from spherekit.errors import InputError, InputTypeError, SpherekitError

PACKAGE = Path(sk.__file__).resolve().parent

#: Source that may raise a bare `ValueError` / `TypeError`, each with its reason (none: every user
#: error of the package is an `InputError` / `InputTypeError`).
ALLOWED: dict[str, str] = {}

_BARE = ("ValueError", "TypeError")


def bare_raises(source: str) -> list[tuple[int, str]]:
    """`(line, name)` of every `raise ValueError...` / `raise TypeError...` statement in `source`."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Raise) or node.exc is None:
            continue
        exc = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
        if isinstance(exc, ast.Name) and exc.id in _BARE:
            found.append((node.lineno, exc.id))
    return sorted(found)


def _allowed(rel: str) -> bool:
    return any(rel == k or (k.endswith("/") and rel.startswith(k)) for k in ALLOWED)


def test_the_core_raises_no_bare_value_or_type_error():
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if _allowed(rel):
            continue
        found += [f"spherekit/{rel}:{line}: raise {name}" for line, name in bare_raises(path.read_text("utf-8"))]
    assert not found, ("user errors are InputError / InputTypeError, internal failures RuntimeError or assert:\n"
                       + "\n".join(found))


def test_the_bare_raise_check_finds_what_it_looks_for():
    planted = ("def f(x):\n"
               "    if x:\n"
               "        raise ValueError('bad')\n"
               "    raise TypeError\n"
               "def g():\n"
               "    try:\n"
               "        pass\n"
               "    except KeyError as e:\n"
               "        raise ValueError('x') from e\n"
               "    raise InputError('fine')\n")
    assert bare_raises(planted) == [(3, "ValueError"), (4, "TypeError"), (9, "ValueError")]


def test_every_allow_list_entry_exists():
    for key in ALLOWED:
        assert (PACKAGE / key).exists(), f"allow-list entry {key!r} names nothing in spherekit/"


def test_the_classes_subclass_the_builtins_and_are_exported():
    assert issubclass(InputError, SpherekitError) and issubclass(InputError, ValueError)
    assert issubclass(InputTypeError, SpherekitError) and issubclass(InputTypeError, TypeError)
    assert not issubclass(SpherekitError, (ValueError, TypeError))
    assert (sk.SpherekitError, sk.InputError, sk.InputTypeError) == (SpherekitError, InputError, InputTypeError)
    assert {"SpherekitError", "InputError", "InputTypeError"} <= set(sk.__all__)


def test_file_errors_are_input_errors():
    assert issubclass(sk.FlowFileError, InputError)


@pytest.mark.parametrize("call, kind", [
    (lambda: sk.pixel_to_lonlat(np.zeros(2), np.zeros(2), 0, 8), InputError),          # _array.check_number
    (lambda: sk.pixel_to_lonlat("a", np.zeros(2), 4, 8), InputTypeError),              # _array.check_array
    (lambda: sk.check_rotation(np.full((3, 3), np.nan)), InputError),                  # rotations
    (lambda: sk.epe(np.zeros((2, 4, 8)), np.zeros((2, 4, 6))), InputError),            # metrics
    (lambda: sk.region_masks(4, 8, polar_lat_deg=95.0), InputError),                   # regions
    (lambda: sk.Perspective(8, fov_deg="wide"), InputTypeError),                        # projections
    (lambda: sk.write_flow("x.unknown", np.zeros((2, 4, 8), np.float32)), InputError),  # io
])
def test_user_errors_of_each_layer_are_input_errors(call, kind, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(kind):
        call()
