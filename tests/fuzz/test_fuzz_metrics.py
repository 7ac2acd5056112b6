"""Fuzz: flow metrics, the accumulator and the visualisations with arbitrary flows, masks and options."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

import spherekit as sk
from spherekit.metrics import METRICS

from .arrays import arrays, mostly, scalars
from .contract import as_numpy, call, kind, same_library, shape

FLOW_SHAPES = mostly([(2, 4, 8), (1, 2, 4, 8), (3, 2, 2, 3), (0, 2, 4, 8)], [(3, 4, 8), (2, 0, 8), (4, 8), (2,)])


@st.composite
def pairs(draw):
    """Predicted and true flows: the same shape and library mostly, NaN/inf sprinkled in."""
    s = draw(FLOW_SHAPES)
    pred = draw(arrays(st.just(s)))
    gt = draw(mostly(arrays(st.just(s)), arrays(FLOW_SHAPES)))
    return pred, gt


def _pointwise_expectations(pred, gt, res, e) -> None:
    p, g = as_numpy(pred).astype(np.float64), as_numpy(gt).astype(np.float64)
    bad = ~(np.isfinite(p).all(axis=-3) & np.isfinite(g).all(axis=-3))
    assert not np.isfinite(as_numpy(res).astype(np.float64))[bad].any()  # non-finite in, never finite out
    assert not as_numpy(e)[np.isnan(as_numpy(res).astype(np.float64))].any() if kind(e) == "b" else True


@given(pairs(), mostly([False, True], ["yes", 1]), mostly(["sphere", "official", "torus"], ["pole", 3]))
def test_pointwise_metrics(pair, wrap, endpoint):
    pred, gt = pair
    e, err = call(sk.epe, pred, gt, wrap=wrap)
    if kind(pred) not in "iuf" or kind(gt) not in "iuf" or shape(pred) != shape(gt) or not same_library(pred, gt):
        assert err is not None
    if err is not None:
        return
    assert shape(e) == shape(pred)[:-3] + shape(pred)[-2:] and kind(e) == "f" and same_library(e, pred)
    s, err = call(sk.sepe, pred, gt, endpoint=endpoint)
    if err is None:
        assert shape(s) == shape(e)
        v = as_numpy(s).astype(np.float64)
        assert ((v[np.isfinite(v)] >= 0) & (v[np.isfinite(v)] <= math.pi + 1e-6)).all()
        _pointwise_expectations(pred, gt, s, s)
    out, err = call(sk.fl_outliers, pred, gt, wrap=wrap)
    assert err is None and shape(out) == shape(e) and kind(out) == "b"
    assert as_numpy(out)[np.isnan(as_numpy(e).astype(np.float64))].all()  # NaN is an outlier, never an inlier


@given(pairs(), mostly([None, "bool", "float"], ["int8", "shape"]),
       mostly([None, "default", "prior", "tanimg", "mpf", "spherekit"], ["nope", 3]),
       mostly([None, "rad", "deg"], ["px", 1]), mostly([None, "images", "pixels"], ["mean"]))
def test_flow_metrics_and_accumulator(pair, valid_kind, protocol, unit, aggregation):
    pred, gt = pair
    valid = None
    if valid_kind is not None:
        rng = np.random.default_rng(0)
        s = shape(pred)[:-3] + shape(pred)[-2:] if valid_kind != "shape" else (3, 3)
        v = rng.random(s)
        valid = v > 0.3 if valid_kind == "bool" else v.astype(np.float32) if valid_kind == "float" else (v * 3).astype(
            np.int8)
        if hasattr(pred, "detach"):
            import torch

            valid = torch.from_numpy(np.asarray(valid))
    r, err = call(sk.flow_metrics, pred, gt, valid=valid, protocol=protocol, unit=unit, aggregation=aggregation)
    if err is not None:
        return
    p, g = as_numpy(pred).astype(np.float64), as_numpy(gt).astype(np.float64)
    mask = np.isfinite(g).all(axis=-3) if valid is None else np.isfinite(g).all(axis=-3) & (as_numpy(valid) >= 0.5)
    assert r.counts["all"]["pixels"] <= mask.sum()
    bad_pred = (mask & ~np.isfinite(p).all(axis=-3)).any()
    for values in r.values.values():
        assert set(values) == set(METRICS)
        for metric in ("px1", "px3", "px5", "fl_all"):
            assert math.isnan(values[metric]) or 0.0 <= values[metric] <= 1.0
    if bad_pred and r.protocol.ignore_zero_gt is False and "all" in r.values:
        assert all(math.isnan(v) for v in r["all"].values())  # never a success counted from a NaN prediction
    acc = sk.FlowMetricAccumulator(protocol, unit=unit, aggregation=aggregation)
    acc.update(pred, gt, valid)
    np.testing.assert_array_equal(np.array(list(acc.compute().as_dict().values())),
                                  np.array(list(r.as_dict().values())))


@given(arrays(FLOW_SHAPES), mostly([None, 1.0, 5, np.float32(2.0)], [0.0, -1.0, np.nan, "3", True, [1.0]]))
def test_flow_to_color(flow, max_radius):
    res, err = call(sk.flow_to_color, flow, max_radius=max_radius)
    if err is not None:
        return
    assert shape(res) == shape(flow)[:-3] + (3,) + shape(flow)[-2:] and same_library(res, flow)
    assert str(res.dtype).replace("torch.", "") == "uint8"
    f = as_numpy(flow).astype(np.float64)
    black = ~np.isfinite(f).all(axis=-3)
    assert (np.moveaxis(as_numpy(res), -3, 0)[:, black] == 0).all()


@given(pairs(), mostly([1.0, 0.5], [0.0, np.nan, "1", None]), scalars())
def test_error_maps(pair, scale_px, bins):
    pred, gt = pair
    res, err = call(sk.viz.error_map, pred, gt, scale_px=scale_px)
    if err is None:
        assert shape(res) == shape(pred)[:-3] + (3,) + shape(pred)[-2:]
    res, err = call(sk.viz.error_by_latitude, pred, gt, bins=bins)
    if err is None:
        values, edges = res
        assert shape(edges) == (bins + 1,) and shape(values) == (bins,)
