"""The shared core helpers: periodic wraps, `check_flow`, `rotation_like`, the angle tables."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import spherekit as sk
from spherekit._array import check_flow, const_like
from spherekit._periodic import wrap_centered, wrap_column, wrap_into
from spherekit._tables import column_table, row_table
from spherekit.rotations import rotation_like

finite = st.floats(-1e6, 1e6, allow_nan=False)


@given(finite, st.integers(1, 4096))
def test_wrap_centered_range_and_congruence(v, W):
    w = float(wrap_centered(np.array([v]), float(W))[0])
    assert -W / 2 <= w < W / 2
    k = (v - w) / W
    assert abs(k - round(k)) < 1e-9 * max(1.0, abs(v) / W)


@given(st.integers(1, 4096), st.floats(0.0, 1.0, exclude_max=True))
def test_wraps_leave_values_in_range_unchanged_bit_for_bit(W, t):
    inside = np.array([-W / 2 + t * W])
    inside = inside[inside < W / 2]
    np.testing.assert_array_equal(wrap_centered(inside, float(W)), inside)
    col = np.array([-0.5 + t * W])
    col = col[col < W - 0.5]
    np.testing.assert_array_equal(wrap_column(col, W), col)


def test_wraps_at_the_boundaries_and_nan():
    W = 8
    np.testing.assert_array_equal(wrap_centered(np.array([4.0, -4.0, 12.0, -12.0]), W), [-4.0, -4.0, -4.0, -4.0])
    np.testing.assert_array_equal(wrap_column(np.array([7.5, -0.5, -1.0]), W), [-0.5, -0.5, 7.0])
    out = wrap_into(np.array([np.nan, np.inf]), 0.0, 2.0)
    assert np.isnan(out).all()
    np.testing.assert_array_equal(sk.wrap_x(np.array([7.5, 8.0]), W), [-0.5, 0.0])


def test_wrap_torch_matches_numpy():
    torch = pytest.importorskip("torch")
    v = np.random.default_rng(0).uniform(-100, 100, 64)
    np.testing.assert_array_equal(wrap_centered(torch.from_numpy(v), 16.0).numpy(), wrap_centered(v, 16.0))


def test_check_flow_one_rule():
    f = check_flow(np.zeros((2, 3, 4), np.int16))
    assert f.dtype == np.float64
    assert check_flow(np.zeros((2, 3, 4), np.float16)).dtype == np.float32
    g = np.zeros((2, 3, 4), np.float32)
    assert check_flow(g) is g
    with pytest.raises(TypeError, match="flow must be a real floating or integer array, got dtype bool"):
        check_flow(np.zeros((2, 3, 4), bool))
    with pytest.raises(TypeError, match="gt must be a numpy array or a torch tensor, got list"):
        check_flow([[[0.0]]], "gt")
    with pytest.raises(ValueError, match=r"flow must have shape \(\.\.\., 2, H, W\) \(channel 0 = du, 1 = dv\), "
                                         r"got shape \(3, 3, 4\)"):
        check_flow(np.zeros((3, 3, 4)))
    with pytest.raises(ValueError, match=r"flow must have shape \(\.\.\., 2, 5, 4\)"):
        check_flow(np.zeros((2, 3, 4)), size=(5, 4))
    with pytest.raises(ValueError, match="flow must have non-empty H and W"):
        check_flow(np.zeros((2, 0, 4)))
    with pytest.raises(ValueError, match="flow must have at least 3 dimensions"):
        check_flow(np.zeros((2, 4)))


def test_every_flow_argument_follows_the_one_rule():
    """Integers accepted, booleans rejected with the argument's name, by every family of flow functions."""
    f_int = np.zeros((2, 4, 8), np.int32)
    f_bool = np.zeros((2, 4, 8), bool)
    for fn in (sk.wrap_flow, sk.flow_to_orthogonal, lambda f: sk.epe(f, f), lambda f: sk.sepe(f, f),
               lambda f: sk.resample_flow(f, sk.ERP(4, 8), sk.ERP(4, 8))):
        out = fn(f_int)
        first = out[0] if isinstance(out, tuple) else out
        assert np.all(np.asarray(first) == 0)
        with pytest.raises(TypeError, match=r"(flow|pred) must be a real floating or integer array, got dtype bool"):
            fn(f_bool)


def test_rotation_like_moves_type_device_and_dtype():
    R = sk.rotation_z(0.3)
    assert rotation_like(R) is not None and rotation_like(R).dtype == np.float64
    assert rotation_like(R.tolist(), dtype=np.float32).dtype == np.float32
    with pytest.raises(ValueError, match="Q is not orthonormal"):
        rotation_like(2 * R, name="Q")
    with pytest.raises(ValueError, match=r"R must have shape \(3, 3\)"):
        rotation_like(np.stack([R, R]), batch=False)
    torch = pytest.importorskip("torch")
    like = torch.zeros(2, dtype=torch.float32)
    Rt = rotation_like(R, like)
    assert torch.is_tensor(Rt) and Rt.dtype == torch.float64 and Rt.device == like.device
    assert rotation_like(R, like, dtype=like.dtype).dtype == torch.float32
    Rg = torch.tensor(R, requires_grad=True)
    assert rotation_like(Rg, like).requires_grad                   # a tensor keeps its graph
    back = rotation_like(Rg, np.zeros(1))
    assert isinstance(back, np.ndarray) and np.array_equal(back, R)
    rotation_like(sk.R_ORTHO, like)                                # read-only constants are copied


def test_angle_tables_match_the_coordinates_and_are_cached_read_only():
    lat, c, s = row_table(6)
    np.testing.assert_array_equal(lat, sk.row_latitudes(6))
    np.testing.assert_array_equal(c, np.cos(sk.row_latitudes(6)))
    np.testing.assert_array_equal(s, np.sin(sk.row_latitudes(6)))
    lon, cl, sl = column_table(8)
    np.testing.assert_array_equal(lon, sk.column_longitudes(8))
    np.testing.assert_array_equal(sl, np.sin(lon))
    assert row_table(6) is row_table(6)
    with pytest.raises(ValueError, match="read-only"):
        lat[0] = 0.0
    np.testing.assert_allclose(sk.area.row_areas(6, 8).sum() * 8, 4 * math.pi, rtol=1e-14)


def test_const_like_copies_into_the_callers_type():
    t = const_like(row_table(4)[1], np.zeros(1, np.float32))
    assert t.dtype == np.float32 and t.flags.writeable
    torch = pytest.importorskip("torch")
    tt = const_like(row_table(4)[1], torch.zeros(1, dtype=torch.float64))
    assert torch.is_tensor(tt) and tt.dtype == torch.float64
