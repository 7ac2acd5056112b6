"""One camera angle convention: `yaw_pitch_roll_to_matrix` and `view_rotation` (pitch up, yaw towards +longitude)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import spherekit as sk
from spherekit.projections import Perspective, erp_to_perspective

angle = st.floats(-170.0, 170.0, allow_nan=False)


def centre_lonlat(R: np.ndarray) -> tuple[float, float]:
    """Longitude and latitude (degrees) the view with rotation `R` looks at: its centre pixel's ray."""
    lon, lat = sk.ray_to_lonlat(np.asarray(R)[:, 0])
    return math.degrees(float(lon)), math.degrees(float(lat))


def test_pitch_looks_up_and_yaw_towards_increasing_longitude():
    assert centre_lonlat(sk.view_rotation(0, 20)) == pytest.approx((0.0, 20.0))
    assert centre_lonlat(sk.view_rotation(30, 0)) == pytest.approx((30.0, 0.0))
    assert centre_lonlat(sk.view_rotation(90, 20)) == pytest.approx((90.0, 20.0))
    # scipy's signs: euler_to_matrix's second zyx angle looks down
    R = sk.euler_to_matrix([90.0, 20.0, 0.0], "zyx", frame="intrinsic", degrees=True)
    assert centre_lonlat(R) == pytest.approx((90.0, -20.0))


@settings(max_examples=40, deadline=None)
@given(yaw=angle, pitch=st.floats(-89.0, 89.0), roll=angle)
def test_the_centre_is_at_yaw_pitch_whatever_the_roll(yaw, pitch, roll):
    R = sk.yaw_pitch_roll_to_matrix(yaw, pitch, roll, degrees=True)
    lon, lat = centre_lonlat(R)
    assert lat == pytest.approx(pitch, abs=1e-9)
    assert (lon - yaw + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=1e-7)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_roll_turns_the_camera_clockwise_seen_from_behind():
    """Positive roll: the camera's right direction tilts down, its up direction towards the old right."""
    R = sk.view_rotation(0, 0, 30)
    right, up = R[:, 1], R[:, 2]
    np.testing.assert_allclose(R[:, 0], [1, 0, 0], atol=1e-12)          # roll keeps the viewing direction
    assert right[2] == pytest.approx(-math.sin(math.radians(30)))       # right tilts down
    assert up[1] == pytest.approx(math.sin(math.radians(30)))           # up leans right
    # so the image content turns counter-clockwise: a point above the centre of the world moves left in the view
    cam = Perspective(65, 90, R=R)
    x, y, ok = cam.ray_to_pixel(np.array([1.0, 0.0, 0.5]))               # up from the view's centre, in the world
    assert bool(ok) and float(x) < 32 and float(y) < 32


def test_the_view_of_a_marked_panorama_is_centred_on_yaw_and_pitch():
    H, W = 90, 180
    lon, lat = sk.pixel_to_lonlat(*sk.pixel_grid(H, W), H, W)
    target = np.array(sk.lonlat_to_ray(np.radians(30.0), np.radians(20.0)))
    img = np.exp(-40 * (1 - np.asarray(sk.lonlat_to_ray(lon, lat)) @ target))[None]   # a bright spot
    view = erp_to_perspective(img, 60, 31, sk.view_rotation(30, 20), antialias=None)[0]
    assert np.unravel_index(np.argmax(view), view.shape) == (15, 15)


def test_view_rotation_is_the_scalar_degrees_form():
    np.testing.assert_allclose(sk.view_rotation(10, -20, 30),
                               sk.yaw_pitch_roll_to_matrix(10, -20, 30, degrees=True), atol=0)
    np.testing.assert_allclose(sk.view_rotation(0.1, 0.2, 0.3, degrees=False),
                               sk.yaw_pitch_roll_to_matrix(0.1, 0.2, 0.3, degrees=False), atol=0)
    expect = np.asarray(sk.rotation_z(0.1) @ sk.rotation_y(-0.2) @ sk.rotation_x(-0.3))
    np.testing.assert_allclose(sk.yaw_pitch_roll_to_matrix(0.1, 0.2, 0.3, degrees=False), expect, atol=1e-15)


def test_arrays_broadcast_and_torch_keeps_autograd():
    R = sk.yaw_pitch_roll_to_matrix(np.array([0.0, 30.0, 60.0]), 10.0, np.zeros((2, 1)), degrees=True)
    assert R.shape == (2, 3, 3, 3)
    np.testing.assert_allclose(R[1, 2], sk.view_rotation(60, 10), atol=1e-12)
    torch = pytest.importorskip("torch")
    yaw = torch.tensor(0.3, dtype=torch.float64, requires_grad=True)
    Rt = sk.yaw_pitch_roll_to_matrix(yaw, 0.1, 0.0, degrees=False)
    assert Rt.dtype == torch.float64
    Rt[1, 0].backward()                                                  # d/dyaw of cos(pitch) sin(yaw)
    assert yaw.grad.item() == pytest.approx(math.cos(0.1) * math.cos(0.3))


def test_nan_angles_give_nan():
    assert np.isnan(sk.yaw_pitch_roll_to_matrix(np.nan, 0.0, 0.0, degrees=True)).any()


@pytest.mark.parametrize("kwargs, error, match", [
    ({"yaw": "30", "pitch": 0}, TypeError, "yaw"),
    ({"yaw": 0, "pitch": True}, TypeError, "pitch"),
    ({"yaw": 0, "pitch": 0, "roll": np.array(["a"])}, TypeError, "roll"),
])
def test_bad_angles_raise(kwargs, error, match):
    with pytest.raises(error, match=match):
        sk.yaw_pitch_roll_to_matrix(**kwargs, degrees=True)


def test_degrees_is_required_and_boolean():
    with pytest.raises(TypeError):
        sk.yaw_pitch_roll_to_matrix(1.0, 2.0, 3.0)        # type: ignore[call-arg]
    with pytest.raises(TypeError, match="degrees"):
        sk.yaw_pitch_roll_to_matrix(1.0, 2.0, 3.0, degrees="yes")
    with pytest.raises(TypeError, match="yaw"):
        sk.view_rotation(float("nan"))
