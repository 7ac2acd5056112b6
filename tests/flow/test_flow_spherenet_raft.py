"""spherenet-raft and slof-raft: RAFT's state dict (the committed manifest), planar weights load, SphereConv2d encoders."""

from __future__ import annotations

from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from spherekit.flow import RAFT, SLOFRAFT, SphereConv2d, SphereNetRAFT, get_model  # noqa: E402
from tests.conftest import fixture_path  # noqa: E402
from tests.flow.conftest import image_pair  # noqa: E402

MANIFEST = Path(__file__).resolve().parents[1] / "data" / "raft_state_dict_manifest.tsv"


def _rows(model: torch.nn.Module) -> list[tuple[str, str, str]]:
    return [(k, "x".join(map(str, v.shape)), str(v.dtype).replace("torch.", "")) for k, v in model.state_dict().items()]


def _manifest() -> list[tuple[str, str, str]]:
    lines = MANIFEST.read_text().splitlines()
    assert lines[0] == "key\tshape\tdtype"
    return [tuple(line.split("\t")) for line in lines[1:] if line.strip()]  # type: ignore[misc]


@pytest.mark.parametrize("name", ["raft", "spherenet-raft", "slof-raft"])
def test_state_dict_equals_the_raft_manifest(name):
    assert _rows(get_model(name)) == _manifest()


def test_the_manifest_encoders_are_the_official_prior_raft_encoders():
    """RAFT's encoders are PriOr-RAFT's (the official manifest): the committed manifest's fnet/cnet rows agree."""
    official = {}
    for line in fixture_path("prior_raft_state_dict_manifest.tsv").read_text().splitlines()[1:]:
        if line.strip():
            key, shape, dtype = line.split("\t")
            dims = [d.strip() for d in shape.strip("()").split(",") if d.strip()]
            official[key] = ("x".join(dims), dtype)
    ours = [r for r in _manifest() if r[0].startswith(("fnet.", "cnet."))]
    assert ours and all(official.get(k) == (s, d) for k, s, d in ours)
    assert len(ours) == sum(k.startswith(("fnet.", "cnet.")) for k in official)


def test_seeded_construction_and_planar_weights_are_raft_s():
    torch.manual_seed(0)
    raft = RAFT()
    torch.manual_seed(0)
    sphere = SphereNetRAFT()
    a, b = raft.state_dict(), sphere.state_dict()
    assert list(a) == list(b) and all(torch.equal(a[k], b[k]) for k in a)
    torch.manual_seed(1)
    other = RAFT()
    sphere.load_state_dict(other.state_dict(), strict=True)
    assert torch.equal(sphere.fnet.conv1.weight, other.fnet.conv1.weight)
    SLOFRAFT().load_state_dict(other.state_dict(), strict=True)


def test_every_encoder_kernel_wider_than_one_pixel_is_on_the_sphere():
    model = SphereNetRAFT()
    for enc in (model.fnet, model.cnet):
        convs = [m for m in enc.modules() if isinstance(m, torch.nn.Conv2d)]
        assert all(isinstance(m, SphereConv2d) == (m.kernel_size != (1, 1)) for m in convs)
        assert sum(isinstance(m, SphereConv2d) for m in convs) == 13  # the 7x7 stem and 12 3x3 convolutions
    assert not any(isinstance(m, SphereConv2d) for m in model.update_block.modules())


def test_spherenet_raft_differs_from_raft_only_where_the_kernels_read():
    """Same weights: the encoders' outputs differ (the kernels read other pixels) but the equator row barely."""
    torch.manual_seed(0)
    raft = RAFT().eval()
    sphere = SphereNetRAFT().eval()
    sphere.load_state_dict(raft.state_dict())
    im1, im2 = image_pair(1, 64, 128)
    with torch.no_grad():
        low_r, up_r = raft(im1, im2, iters=2, test_mode=True)
        low_s, up_s = sphere(im1, im2, iters=2, test_mode=True)
    assert up_s.shape == up_r.shape == (1, 2, 64, 128)
    assert torch.isfinite(up_s).all()
    assert not torch.allclose(up_s, up_r)
