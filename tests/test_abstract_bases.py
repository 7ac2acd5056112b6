"""The extension points are abstract: a subclass that leaves out a required part fails when built."""

from __future__ import annotations

import pytest

from spherekit.sampling import GridSampler


def test_a_grid_must_implement_the_sampler_interface():
    class Half(GridSampler):
        def apply(self, image, mode="bilinear", *, kernel="auto", out=None, layout=None):
            return image

    with pytest.raises(TypeError, match="abstract"):
        Half()


def test_a_planar_on_sphere_model_must_name_its_views():
    pytest.importorskip("torch")
    from spherekit.flow import PlanarOnSphereModel

    class NoViews(PlanarOnSphereModel):
        pass

    with pytest.raises(TypeError, match="default_projection"):
        NoViews()
