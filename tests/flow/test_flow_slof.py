"""SLOF's recipe: the rotated pair's flow is the analytic one, the consistency loss, the training option, slof-raft."""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import spherekit as sk  # noqa: E402
from spherekit.flow import RAFT, SLOFRAFT, get_model  # noqa: E402
from spherekit.flow.training.loop import TrainConfig, train  # noqa: E402
from spherekit.flow.training.slof import (  # noqa: E402
    SLOFRecipe,
    random_view_rotations,
    rotate_pair,
    rotation_consistency_loss,
)
from spherekit.flowfields import endpoint_rays, rotation_flow  # noqa: E402
from spherekit.metrics import sepe  # noqa: E402

H, W = 64, 128
# docs/flows.md: convert_flow of a rotation flow (up to 10 degrees) is off the analytic flow by at most 4.6e-4
# equatorial pixels at 64x128 (float64, bilinear): allowed twice that
CONVERT_BOUND_PX = 2 * 4.6e-4


def _pair(Q, B=1):
    """A camera rotation `Q` between frames: frame 2 = rotate_erp(frame 1, Q), its exact flow."""
    g = torch.Generator().manual_seed(0)
    im1 = torch.rand(B, 3, H, W, generator=g, dtype=torch.float64)
    im2 = sk.rotate_erp(im1, torch.from_numpy(Q))
    flow = torch.from_numpy(np.asarray(rotation_flow(Q, H, W)))[None].expand(B, -1, -1, -1).clone()
    return im1, im2, flow


def test_rotated_pair_has_the_analytic_flow_of_the_conjugated_motion():
    Q = sk.random_rotation(1, max_angle=math.radians(10.0), seed=1)[0]
    R = random_view_rotations(2, 180.0, np.random.default_rng(0))
    im1, im2, flow = _pair(Q, B=2)
    r1, r2, rflow, rvalid = rotate_pair(im1, im2, flow, None, R)
    for b in range(2):
        want = rotation_flow(R[b].T @ Q @ R[b], H, W)  # the same motion seen by the rotated camera
        err = sepe(rflow[b].numpy(), want) * W / (2 * math.pi)
        assert err.max() <= CONVERT_BOUND_PX
        # the frames are the rotated views of the frames (the same rotation for both)
        assert torch.equal(r1[b], sk.rotate_erp(im1[b], R[b])) and torch.equal(r2[b], sk.rotate_erp(im2[b], R[b]))
    assert rvalid.dtype == flow.dtype and bool((rvalid == 1).all())


def test_rotating_the_flow_is_not_resampling_its_values():
    """SLOF's code resamples the flow image: for a pitch the vectors themselves must turn (this is what catches it)."""
    Q = sk.rotation_z(math.radians(5.0))  # a pan: du = const, dv = 0
    R = sk.rotation_y(math.radians(90.0))[None]
    im1, im2, flow = _pair(Q)
    _, _, rflow, _ = rotate_pair(im1, im2, flow, None, R)
    resampled = sk.rotate_erp(flow, torch.from_numpy(R))
    want = rotation_flow(R[0].T @ Q @ R[0], H, W)
    assert (sepe(rflow[0].numpy(), want) * W / (2 * math.pi)).max() <= CONVERT_BOUND_PX
    assert (sepe(resampled[0].numpy(), want) * W / (2 * math.pi)).max() > 1.0


def test_invalid_ground_truth_is_never_read():
    Q = sk.random_rotation(1, max_angle=math.radians(5.0), seed=2)[0]
    im1, im2, flow = _pair(Q)
    valid = torch.ones(1, H, W, dtype=flow.dtype)
    valid[0, 20:30, 40:60] = 0
    flow[0, :, 20:30, 40:60] = float("nan")
    R = random_view_rotations(1, 90.0, np.random.default_rng(3))
    _, _, rflow, rvalid = rotate_pair(im1, im2, flow, valid, R)
    assert torch.isfinite(rflow).all()
    lost = (rvalid[0] == 0).numpy()
    hole = sk.rotate_erp((1 - valid)[:, None], torch.from_numpy(R), mode="nearest")[0, 0].numpy() == 1
    assert lost[hole].all()  # every pixel that sees the hole is dropped
    area = np.asarray(sk.pixel_weights(H, W))
    # and little more: the hole's bilinear rim (one pixel around a 10x20 hole at most doubles it)
    assert area[lost].sum() <= 2 * area[(valid[0] == 0).numpy()].sum()
    want = rotation_flow(R[0].T @ Q @ R[0], H, W)
    err = sepe(rflow[0].numpy(), want) * W / (2 * math.pi)
    assert err[rvalid[0].numpy() == 1].max() <= CONVERT_BOUND_PX


def test_consistency_loss_is_minus_one_for_consistent_flows_and_higher_otherwise():
    Q = sk.random_rotation(1, max_angle=math.radians(10.0), seed=4)[0]
    R = random_view_rotations(1, 180.0, np.random.default_rng(5))
    f = torch.from_numpy(np.asarray(rotation_flow(Q, H, W)))[None]
    f_rot = torch.from_numpy(np.asarray(rotation_flow(R[0].T @ Q @ R[0], H, W)))[None]
    good = rotation_consistency_loss(f, f_rot, R)
    # b = a + e with |e| <= sqrt(HW) CONVERT_BOUND_PX (in equatorial px), |a| = sqrt(HW) rms motion: the relative
    # error rho <= CONVERT_BOUND_PX / rms, and 1 - cos <= rho^2 / 2
    motion = np.asarray(endpoint_rays(f[0].numpy())) - np.moveaxis(np.asarray(sk.erp_rays(H, W)), -1, 0)
    rms_px = float(np.sqrt((motion ** 2).sum(axis=0).mean())) * W / (2 * math.pi)
    assert abs(float(good) + 1.0) <= 0.5 * (CONVERT_BOUND_PX / rms_px) ** 2
    bad = rotation_consistency_loss(f, f, R)  # not brought back: the flow of another motion
    assert float(bad) > -0.9
    a = f.clone().requires_grad_(True)
    b = f_rot.clone().requires_grad_(True)
    rotation_consistency_loss(a, b, R).backward()
    assert a.grad is not None and b.grad is not None and torch.isfinite(a.grad).all()


def test_random_view_rotations_follow_slof_s_ranges():
    R = random_view_rotations(50, 30.0, np.random.default_rng(6))
    assert R.shape == (50, 3, 3)
    assert np.allclose(R @ np.swapaxes(R, -1, -2), np.eye(3), atol=1e-12)
    # three angles in [0, 30] degrees compose to at most 3 * 30 degrees
    assert float(np.max(sk.rotation_angle(R))) <= math.radians(90.0) + 1e-12


def _samples(n: int, h: int = 64, w: int = 128) -> list[dict]:
    g = torch.Generator().manual_seed(0)
    out = []
    for _ in range(n):
        im1 = torch.rand(1, 3, h, w, generator=g)
        out.append({"image1": im1, "image2": im1.roll(2, -1),
                    "flow": torch.stack([torch.full((h, w), 2.0), torch.zeros(h, w)])[None],
                    "valid": torch.ones(1, h, w)})
    return out


@pytest.mark.parametrize("name, slof, expect", [("raft", SLOFRecipe(weight=0.5), True), ("slof-raft", None, True),
                                                ("slof-raft", False, False), ("raft", None, False)])
def test_training_option_runs_the_siamese_branch(name, slof, expect):
    torch.manual_seed(0)
    model = get_model(name)
    seen: list[dict] = []
    cfg = TrainConfig(steps=1, iters=1, image_scale=255.0, slof=slof)
    train(model, _samples(1), cfg, callback=lambda step, m: seen.append(m))
    assert math.isfinite(seen[0]["loss"])
    assert ("slof_consistency" in seen[0]) == expect
    if expect:
        assert -1.0 <= seen[0]["slof_consistency"] <= 1.0


def test_slof_raft_is_raft_with_the_recipe():
    assert isinstance(get_model("slof-raft"), RAFT) and SLOFRAFT.training_recipe == SLOFRecipe()
    assert getattr(RAFT, "training_recipe", None) is None


@pytest.mark.parametrize("kwargs, err", [(dict(weight=-1.0), ValueError), (dict(weight=float("nan")), TypeError),
                                         (dict(max_angle_deg=0.0), ValueError), (dict(max_angle_deg=400), ValueError),
                                         (dict(augment=1), TypeError), (dict(weight=True), TypeError)])
def test_bad_recipes_are_refused(kwargs, err):
    with pytest.raises(err):
        SLOFRecipe(**kwargs)


def test_bad_training_option_is_refused():
    with pytest.raises(TypeError, match="slof must be"):
        TrainConfig(slof="yes")  # type: ignore[arg-type]
