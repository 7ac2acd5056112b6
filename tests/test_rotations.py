"""Rotation constructors, converters and validation."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import spherekit as sk
from spherekit import strategies as sks


def test_r_ortho_matches_contract_and_fixture(geometry_fixture):
    np.testing.assert_array_equal(sk.R_ORTHO, [[1, 0, 0], [0, 0, 1], [0, -1, 0]])
    np.testing.assert_allclose(sk.rotation_x(-math.pi / 2), sk.R_ORTHO, atol=1e-15)
    np.testing.assert_allclose(geometry_fixture["rotation_A2B"], sk.R_ORTHO, atol=1e-7)
    np.testing.assert_allclose(geometry_fixture["rotation_B2A"], sk.R_ORTHO.T, atol=1e-7)
    with pytest.raises(ValueError):
        sk.R_ORTHO[0, 0] = 2.0


def test_axis_rotations_follow_right_hand_rule():
    np.testing.assert_allclose(sk.rotation_z(math.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(sk.rotation_x(math.pi / 2) @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(sk.rotation_y(math.pi / 2) @ [0, 0, 1], [1, 0, 0], atol=1e-15)
    assert sk.rotation_z(np.zeros((4, 2))).shape == (4, 2, 3, 3)


@given(st.lists(st.floats(-10, 10, allow_nan=False), min_size=3, max_size=3))
def test_axis_angle_matches_scipy_and_round_trips(v):
    v = np.array(v)
    R = sk.axis_angle_to_matrix(v)
    np.testing.assert_allclose(R, Rotation.from_rotvec(v).as_matrix(), atol=1e-12)
    R2 = sk.axis_angle_to_matrix(sk.matrix_to_axis_angle(R))
    np.testing.assert_allclose(R2, R, atol=1e-9)


def test_axis_angle_small_angles_accurate():
    v = np.array([1e-9, -2e-9, 3e-10])
    np.testing.assert_allclose(sk.axis_angle_to_matrix(v), Rotation.from_rotvec(v).as_matrix(), atol=1e-18)
    np.testing.assert_allclose(sk.matrix_to_axis_angle(sk.axis_angle_to_matrix(v)), v, rtol=1e-6)


@given(sks.rotations())
def test_quaternion_round_trip_and_scipy_order(R):
    q = sk.matrix_to_quaternion(R)
    assert q[0] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-12
    np.testing.assert_allclose(sk.quaternion_to_matrix(q), R, atol=1e-12)
    qs = sk.matrix_to_quaternion(R, scalar_first=False)
    ref = Rotation.from_matrix(R).as_quat()
    ref = ref if ref[3] >= 0 else -ref
    np.testing.assert_allclose(qs, ref, atol=1e-9)
    np.testing.assert_allclose(sk.quaternion_to_matrix(qs, scalar_first=False), R, atol=1e-12)


@pytest.mark.parametrize("axes", ["xyz", "zyx", "zxz", "yxy"])
@pytest.mark.parametrize("frame", ["extrinsic", "intrinsic"])
def test_euler_matches_scipy(axes, frame):
    angles = np.array([0.3, -1.1, 2.0])
    seq = axes if frame == "extrinsic" else axes.upper()
    np.testing.assert_allclose(sk.euler_to_matrix(angles, axes, frame=frame), Rotation.from_euler(seq, angles).as_matrix(),
                               atol=1e-12)
    np.testing.assert_allclose(sk.euler_to_matrix(np.degrees(angles), axes, frame=frame, degrees=True),
                               Rotation.from_euler(seq, angles).as_matrix(), atol=1e-12)


def test_euler_order_in_words():
    # extrinsic "xz": rotate about world x first, then world z
    a, b = 0.4, 0.9
    R = sk.euler_to_matrix([a, 0.0, b], "xyz", frame="extrinsic")
    np.testing.assert_allclose(R, sk.rotation_z(b) @ sk.rotation_x(a), atol=1e-15)
    R = sk.euler_to_matrix([a, 0.0, b], "xyz", frame="intrinsic")
    np.testing.assert_allclose(R, sk.rotation_x(a) @ sk.rotation_z(b), atol=1e-15)


def test_scipy_interop_batched():
    R = sk.random_rotation(5, seed=0)
    assert R.shape == (5, 3, 3)
    np.testing.assert_allclose(sk.from_scipy(sk.to_scipy(R)), R, atol=1e-12)
    with pytest.raises(TypeError, match="scipy.spatial.transform.Rotation"):
        sk.from_scipy(R)


def test_random_rotation_max_angle():
    R = sk.random_rotation(50, max_angle=0.1, seed=1)
    assert np.all(sk.rotation_angle(R) <= 0.1 + 1e-12)
    sk.check_rotation(R)


def test_rotation_angle_tiny():
    assert sk.rotation_angle(sk.rotation_x(1e-9)) == pytest.approx(1e-9, rel=1e-6)
    assert sk.rotation_angle(sk.rotation_x(math.pi)) == pytest.approx(math.pi)


def test_torch_rotations_keep_grad():
    torch = pytest.importorskip("torch")
    v = torch.tensor([0.1, 0.2, -0.3], dtype=torch.float64, requires_grad=True)
    R = sk.axis_angle_to_matrix(v)
    np.testing.assert_allclose(R.detach().numpy(), sk.axis_angle_to_matrix(v.detach().numpy()), atol=1e-14)
    R.sum().backward()
    assert torch.all(torch.isfinite(v.grad))
    q = sk.matrix_to_quaternion(R.detach())
    np.testing.assert_allclose(q.numpy(), sk.matrix_to_quaternion(R.detach().numpy()), atol=1e-14)
    assert sk.rotation_z(torch.zeros(2)).shape == (2, 3, 3)


@pytest.mark.parametrize(
    "R, exc, match",
    [
        (np.eye(3)[:2], ValueError, r"R must have shape \(\.\.\., 3, 3\)"),
        (np.diag([1.0, 1.0, 1.1]), ValueError, "not orthonormal"),
        (np.diag([1.0, 1.0, -1.0]), ValueError, "determinant -1"),
        (np.full((3, 3), np.nan), ValueError, "NaN"),
        (np.eye(3).astype(complex), TypeError, "real"),
        ("eye", TypeError, "numpy array or a torch tensor"),
    ],
)
def test_check_rotation_errors(R, exc, match):
    with pytest.raises(exc, match=match):
        sk.check_rotation(R)


def test_check_rotation_accepts_official_float32_matrix(geometry_fixture):
    sk.check_rotation(geometry_fixture["rotation_A2B"])
    with pytest.raises(ValueError, match=r"shape \(3, 3\)"):
        sk.check_rotation(np.stack([np.eye(3)] * 2), batch=False)


def test_euler_and_quaternion_errors():
    with pytest.raises(ValueError, match="axes must be three letters"):
        sk.euler_to_matrix(np.zeros(3), "xyw", frame="extrinsic")
    with pytest.raises(ValueError, match="frame must be"):
        sk.euler_to_matrix(np.zeros(3), "xyz", frame="static")
    with pytest.raises(TypeError):
        sk.euler_to_matrix(np.zeros(3), "xyz")  # frame is required on purpose
    with pytest.raises(ValueError, match="non-zero"):
        sk.quaternion_to_matrix(np.zeros(4))
