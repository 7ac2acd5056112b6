"""SphereConv2d: nn.Conv2d on the equator rows, planar weights load, gradients, the seam, bad input."""

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from spherekit.flow.blocks.encoders import BasicEncoder
from spherekit.flow.blocks.sphere_conv import SphereConv2d, to_sphere_conv

EPS32 = float(torch.finfo(torch.float32).eps)


@pytest.mark.parametrize("k, s, d", [(3, 1, 1), (3, 2, 1), (7, 2, 1), (5, 1, 2)])
def test_equator_row_equals_nn_conv2d_with_the_seam_wrapped(k, s, d):
    """H = 9: row 4 is the equator, where the kernel's taps are the pixel grid (output row 4 / s)."""
    torch.manual_seed(0)
    H, W, C, Co = 9, 18, 4, 5
    conv = SphereConv2d(C, Co, k, stride=s, padding=d * (k - 1) // 2, dilation=d)
    x = torch.randn(2, C, H, W)
    with torch.no_grad():
        got = conv(x)[:, :, 4 // s]
        p = d * (k - 1) // 2
        want = F.conv2d(F.pad(x, (p, p, 0, 0), mode="circular"), conv.weight, conv.bias, s, (p, 0), d)[:, :, 4 // s]
    assert got.shape == want.shape == (2, Co, -(-W // s))
    # tap positions reach grid_sample rounded to float32 in normalised units and scaled back by (W + 1) / 2: a few
    # eps (W + 1) pixels; bilinear moves a value by that times a neighbour difference (<= 2 max|x|), plus its own
    # rounding; the convolution then sums C k^2 products (accumulation <= C k^2 eps sum|w||x|)
    wsum = conv.weight.abs().sum(dim=(1, 2, 3)).max().item()
    tol = wsum * x.abs().max().item() * EPS32 * (8 * (W + 1) + 8 + 2 * C * k * k)
    assert (got - want).abs().max().item() <= tol


def test_one_by_one_kernel_is_nn_conv2d():
    torch.manual_seed(1)
    conv = SphereConv2d(3, 4, 1, stride=2)
    x = torch.randn(1, 3, 8, 16)
    with torch.no_grad():
        assert torch.equal(conv(x), F.conv2d(x, conv.weight, conv.bias, 2))


def test_rolling_the_panorama_by_whole_output_columns_rolls_the_output():
    """A pan by `s m` input columns is a rotation about the axis: the sphere kernel commutes with it."""
    torch.manual_seed(2)
    conv = SphereConv2d(2, 3, 3, stride=2, padding=1)
    x = torch.randn(1, 2, 8, 16)
    with torch.no_grad():
        a = conv(torch.roll(x, -6, dims=-1))
        b = torch.roll(conv(x), -3, dims=-1)
    wsum = conv.weight.abs().sum(dim=(1, 2, 3)).max().item()
    assert (a - b).abs().max().item() <= wsum * x.abs().max().item() * EPS32 * (8 * 17 + 8 + 2 * 2 * 9)


def test_gradients_match_finite_differences():
    torch.manual_seed(3)
    conv = SphereConv2d(2, 3, 3, stride=2, padding=1).double()
    x = torch.randn(1, 2, 6, 12, dtype=torch.float64, requires_grad=True)
    w = conv.weight.detach().clone().requires_grad_(True)
    b = conv.bias.detach().clone().requires_grad_(True)

    def f(t, w, b):
        return torch.func.functional_call(conv, {"weight": w, "bias": b}, (t,))

    assert torch.autograd.gradcheck(f, (x, w, b))


def test_planar_weights_load_and_the_swap_keeps_every_key_and_tensor():
    torch.manual_seed(4)
    enc = BasicEncoder(output_dim=32, norm_fn="instance")
    before = {k: v.clone() for k, v in enc.state_dict().items()}
    to_sphere_conv(enc)
    after = enc.state_dict()
    assert list(after) == list(before)
    assert all(torch.equal(after[k], before[k]) for k in before)
    assert isinstance(enc.conv1, SphereConv2d) and isinstance(enc.layer2[0].conv1, SphereConv2d)
    assert not isinstance(enc.layer2[0].downsample[0], SphereConv2d)  # 1x1: reads the pixel itself
    assert not isinstance(enc.conv2, SphereConv2d)
    planar = nn.Conv2d(3, 4, 3, padding=1)
    sphere = SphereConv2d(3, 4, 3, padding=1)
    sphere.load_state_dict(planar.state_dict())
    assert torch.equal(sphere.weight, planar.weight)


def test_nan_in_gives_nan_where_the_kernel_reads_it():
    conv = SphereConv2d(1, 1, 3, padding=1)
    x = torch.zeros(1, 1, 8, 16)
    x[0, 0, 4, 0] = float("nan")
    with torch.no_grad():
        out = conv(x)[0, 0]
    assert out[4, 0].isnan() and out[4, 15].isnan() and out[3, 1].isnan()  # across the seam too
    assert not out[4, 8].isnan()


@pytest.mark.parametrize("kwargs, match", [
    (dict(kernel_size=2), "odd kernel_size"),
    (dict(kernel_size=(3, 5)), "square integer kernel_size"),
    (dict(kernel_size=3, padding=0), "padding=1"),
    (dict(kernel_size=3, dilation=2, padding=1), "padding=2"),
    (dict(kernel_size=3, stride=(1, 2)), "square integer stride"),
])
def test_bad_settings_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SphereConv2d(2, 2, **kwargs)


def test_bad_input_is_refused():
    conv = SphereConv2d(2, 2, 3)
    with pytest.raises(TypeError, match="floating"):
        conv(torch.zeros(1, 2, 8, 16, dtype=torch.int64))
    with pytest.raises(ValueError, match=r"\(N, 2, H, W\)"):
        conv(torch.zeros(1, 3, 8, 16))
    with pytest.raises(ValueError, match=r"\(N, 2, H, W\)"):
        conv(torch.zeros(2, 8, 16))
