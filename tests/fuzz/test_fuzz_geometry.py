"""Fuzz: rotations, coordinates, areas, regions and flow fields with arbitrary arrays and options."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

import spherekit as sk
from spherekit import flowfields, regions

from .arrays import arrays, mostly, rotations
from .contract import as_numpy, call, kind, same_library, shape

SIZES = mostly([1, 2, 4, 5, 8], [0, -1, 2.5, True, "4", None, np.int64(3)])


def _float_result(res, *inputs) -> None:
    """A floating result of the inputs' array type; torch keeps its floating dtype, numpy gets float32/64."""
    assert kind(res) == "f" and same_library(res, inputs[0])


@given(mostly(arrays(st.sampled_from([(3,), (2, 3), (0, 3), (4, 2, 3)])), arrays()),
       mostly(arrays(st.sampled_from([(3,), (2, 3), (0, 3)])), arrays()),
       st.sampled_from(["zyx", "xyz", "zyz", "abc", 3]), st.sampled_from(["intrinsic", "extrinsic", None]),
       st.sampled_from([False, True]))
def test_rotation_constructors(rotvec, angles, axes, frame, degrees):
    for fn, args, tail in ((sk.axis_angle_to_matrix, (rotvec,), (3,)), (sk.rotation_z, (angles,), ()),
                           (sk.euler_to_matrix, (angles, axes), (3,))):
        kw = {"frame": frame, "degrees": degrees} if fn is sk.euler_to_matrix else {}
        res, err = call(fn, *args, **kw)
        if kind(args[0]) not in "iuf":
            assert err is not None
        if err is not None:
            continue
        _float_result(res, args[0])
        lead = shape(args[0])[:len(shape(args[0])) - len(tail)]
        assert shape(res) == lead + (3, 3)
        R = as_numpy(res).astype(np.float64)
        ok = np.isfinite(R).all(axis=(-2, -1))
        err_orth = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1), initial=0.0,
                                                                      where=ok[..., None, None])
        assert (err_orth[ok] < 1e-2).all()  # finite inputs give rotations (low-precision inputs: roughly)


@given(rotations(), mostly([None, 1e-3, 0.0], [np.nan, -1.0, "x", np.inf]))
def test_check_rotation_and_converters(R, atol):
    res, err = call(sk.check_rotation, R, atol=atol)
    if err is None:
        assert shape(res) == shape(R) and kind(res) == "f"
        for fn, tail in ((sk.matrix_to_quaternion, (4,)), (sk.matrix_to_axis_angle, (3,)), (sk.rotation_angle, ())):
            out, err2 = call(fn, res)
            assert err2 is None and shape(out) == shape(R)[:-2] + tail
            assert np.isfinite(as_numpy(out)).all()
    for fn in (sk.matrix_to_quaternion, sk.rotation_angle):
        out, err = call(fn, R)
        if err is None:
            assert shape(out)[:len(shape(R)) - 2] == shape(R)[:-2]


@given(mostly([None, 0, 3], [-1, 2.5, "2", True]), mostly([None, 0.0, 0.5, 3.0], [np.nan, -0.1, "1", np.inf]),
       st.integers(0, 5))
def test_random_rotation(n, max_angle, seed):
    res, err = call(sk.random_rotation, n, max_angle=max_angle, seed=seed)
    if err is not None:
        return
    assert shape(res) == ((3, 3) if n is None else (n, 3, 3))
    R = res.reshape(-1, 3, 3)
    np.testing.assert_allclose(np.swapaxes(R, -1, -2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    if max_angle is not None:
        assert (sk.rotation_angle(R) <= max_angle + 1e-12).all()


@given(mostly(arrays(st.sampled_from([(4,), (2, 3), (0,), ()])), arrays()), SIZES, SIZES)
def test_coordinates(x, H, W):
    res, err = call(sk.pixel_to_ray, x, x, H, W)
    if kind(x) not in "iuf":
        assert err is not None
    if err is None:
        assert shape(res) == shape(x) + (3,) and kind(res) == "f"
        back, err2 = call(sk.ray_to_pixel, res, H, W)
        assert err2 is None and shape(back[0]) == shape(x)
        xb = as_numpy(back[0]).astype(np.float64)
        fin = np.isfinite(xb)
        assert ((xb[fin] >= -0.5 - 1e-6) & (xb[fin] < W - 0.5 + 1e-3)).all()
    res, err = call(sk.wrap_x, x, W)
    if err is None:
        v = as_numpy(res).astype(np.float64)
        fin = np.isfinite(v)
        assert shape(res) == shape(x) and ((v[fin] >= -0.5) & (v[fin] < W - 0.5 + 1e-3)).all()


@given(SIZES, SIZES, mostly([None, np.float32, "float64"], [np.int32, "x", complex]), st.sampled_from([None, 0, 1]))
def test_areas_and_regions(H, W, dtype, like):
    if like == 1:
        import torch

        like, dtype = torch.zeros(1), None
    for fn in (sk.pixel_area, sk.pixel_weights, sk.quadrature_weights):
        res, err = call(fn, H, W, like=like, dtype=dtype)
        if err is None:
            assert shape(res) == (H, W) and kind(res) == "f"
            total = 1.0 if fn is sk.pixel_weights else 4 * np.pi
            assert abs(float(as_numpy(res).astype(np.float64).sum()) - total) < 1e-2
    res, err = call(regions.region_masks, H, W)
    if err is None:
        assert set(res) == set(regions.REGIONS) and all(shape(m) == (H, W) and kind(m) == "b" for m in res.values())


@st.composite
def flows(draw):
    s = draw(mostly(st.sampled_from([(2, 4, 8), (3, 2, 1, 5), (0, 2, 4, 8), (2, 2, 3)]),
                    st.sampled_from([(3, 4, 8), (2, 0, 8), (2,), (4, 8)])))
    return draw(arrays(st.just(s)))


@given(flows(), rotations(), mostly(["nearest", "bilinear", "bicubic"], ["cubic", None]),
       mostly([False, True], ["yes", 1, None]))
def test_flow_fields(flow, R, mode, flag):
    for fn, kw, channels in ((flowfields.flow_endpoints, {}, 2), (flowfields.endpoint_rays, {}, 3),
                             (flowfields.wrap_flow, {"across_poles": flag}, 2),
                             (flowfields.flow_to_angular_velocity, {}, 2),
                             (flowfields.angular_velocity_to_flow, {}, 2)):
        res, err = call(fn, flow, **kw)
        if kind(flow) not in "iuf":
            assert err is not None
        if err is None:
            assert shape(res) == shape(flow)[:-3] + (channels,) + shape(flow)[-2:] and kind(res) == "f"
            assert same_library(res, flow)
            fin = np.isfinite(as_numpy(flow).astype(np.float64)).all(axis=-3)
            assert np.isfinite(as_numpy(res).astype(np.float64)).all(axis=-3)[fin].all() or fn is not (
                flowfields.endpoint_rays)
    res, err = call(sk.convert_flow, flow, R, mode=mode)
    if err is None:
        assert shape(res) == tuple(np.broadcast_shapes(shape(flow)[:-3], shape(R)[:-2])) + shape(flow)[-3:]
        assert kind(res) == "f" and same_library(res, flow)
