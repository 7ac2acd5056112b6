"""The official fixtures that travel with the repository, and how missing ones are reported."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import REPO, fixture_path

SMALL = ["geometry_vectors.npz", "prior_raft_state_dict_manifest.tsv", "gma_state_dict_manifest.tsv",
         "skflow_state_dict_manifest.tsv", "official_measurements.txt", "pwc_state_dict_manifest.tsv",
         "mpf_fusion_state_dict_manifest.tsv"]


@pytest.mark.parametrize("name", SMALL)
def test_small_fixtures_travel_with_the_repository(name):
    p = REPO / "tests" / "fixtures" / name
    assert p.is_file() and fixture_path(name) == p
    assert f"`{name}`" in (REPO / "tests" / "fixtures" / "README.md").read_text()  # provenance is documented


@pytest.mark.parametrize("name, entries", [("prior_raft_state_dict_manifest.tsv", 217),
                                           ("gma_state_dict_manifest.tsv", 185),
                                           ("skflow_state_dict_manifest.tsv", 245),
                                           ("pwc_state_dict_manifest.tsv", 128),
                                           ("mpf_fusion_state_dict_manifest.tsv", 118)])
def test_manifests_are_complete(name, entries):
    lines = fixture_path(name).read_text().splitlines()
    rows = [line.split("\t") for line in lines if line.strip() and not line.startswith("#")][1:]
    assert len(rows) == entries
    assert all(len(r) == 3 for r in rows)


def test_geometry_vectors_shapes():
    with np.load(fixture_path("geometry_vectors.npz")) as f:
        assert f["in_image"].shape == (1, 3, 32, 64) and f["rotation_A2B"].shape == (3, 3)


def test_missing_fixture_skips_with_its_name_outside_ci(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="no_such_fixture.npz"):
        fixture_path("no_such_fixture.npz")


def test_missing_fixture_fails_under_ci(monkeypatch):
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="no_such_fixture.npz"):
        fixture_path("no_such_fixture.npz")
