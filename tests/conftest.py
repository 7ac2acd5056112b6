"""Shared test configuration: hypothesis profiles and the official fixtures."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci", max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
settings.register_profile("dev", max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

REPO = Path(__file__).resolve().parents[1]
#: where official fixtures are looked for, in order: the small ones travel with the repository
#: (tests/fixtures, see its README); the large model fixtures live beside the checkout or where
#: SPHEREKIT_FIXTURES points.
FIXTURE_DIRS = [REPO / "tests" / "fixtures"] + (
    [Path(os.environ["SPHEREKIT_FIXTURES"])] if os.environ.get("SPHEREKIT_FIXTURES") else []
) + [REPO.parent / "shared" / "fixtures"]


def fixture_path(name: str) -> Path:
    """Path of an official fixture file.

    A missing fixture skips the test with the file's name and the folders searched; under CI
    (the ``CI`` environment variable set) it fails instead, so parity tests never pass by skipping.
    """
    for d in FIXTURE_DIRS:
        if (d / name).is_file():
            return d / name
    where = ", ".join(str(d) for d in FIXTURE_DIRS)
    msg = f"official fixture {name!r} not found in {where} (set SPHEREKIT_FIXTURES to its folder)"
    if os.environ.get("CI"):
        pytest.fail(msg)
    pytest.skip(msg)


@pytest.fixture(scope="session")
def geometry_fixture() -> dict[str, np.ndarray]:
    with np.load(fixture_path("geometry_vectors.npz")) as f:
        return {k: f[k] for k in f.files}


def torch_or_skip():
    return pytest.importorskip("torch")


def devices() -> list[str]:
    """CPU always; CUDA when present (GPU tests are skipped, never failing, without one)."""
    out = ["cpu"]
    try:
        import torch

        if torch.cuda.is_available():
            out.append("cuda")
    except ImportError:
        pass
    return out


@pytest.fixture
def small_planar_views(monkeypatch):
    """Planar-on-sphere models (`tanimg-raft`, `cubemap-raft`) built by name use few, small views.

    Their registered views (80 tangent images, or 6 faces of 256 px) cost tens of times a test
    panorama's pixels; tests that run every registered model through the command line use the
    smallest views the planar RAFT accepts instead (20 tangent images / 6 faces of 128 px).
    """
    pytest.importorskip("torch")
    from spherekit.flow import CubemapRAFT, TanImgRAFT
    from spherekit.projections import Cubemap, TangentImages

    monkeypatch.setattr(TanImgRAFT, "default_projection", staticmethod(lambda: TangentImages(128, level=0)))
    monkeypatch.setattr(CubemapRAFT, "default_projection", staticmethod(lambda: Cubemap(128)))
