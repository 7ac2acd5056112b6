"""Audit of spherekit's public API under bad input and faults: `python tests/fuzz/audit.py [-v]`.

A catalogue of cases, each with its documented outcome: an error (the types a
spherekit check raises) or a result (checked by a rule: shape, dtype, values
equal to the plain-input result, NaN where the policy of docs/conventions.md
says). Every case is run and classified:

* clean error: the documented error, raised by spherekit's own checks, with a message;
* correct: a result that passes its rule (and left the inputs unchanged);
* silently wrong: a result where an error is documented, a result that fails its
  rule, or inputs modified in place;
* crash: any other exception (another type, one raised deep inside numpy, numba or
  torch, or an error where a result is documented), a killed or hung process.

Prints per category the counts tried / clean error / correct / silently wrong /
crash, and the cases that are wrong or crash (all cases with `-v`). Exit status 1
when any case is silently wrong or crashes.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import threading
import traceback
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import spherekit as sk  # noqa: E402
from spherekit import flowfields, io, regions, viz  # noqa: E402
from spherekit.sampling import MODES  # noqa: E402

try:
    import torch
except ImportError:  # pragma: no cover - the torch cases are skipped
    torch = None

PACKAGE = str(Path(sk.__file__).resolve().parent)
ERR = (ValueError, TypeError)
H, W = 8, 16
OUTCOMES = ("clean error", "correct", "silently wrong", "crash")


@dataclass
class Case:
    """One call and its documented outcome: `expect` is a tuple of error types, or a rule on the result."""

    category: str
    name: str
    fn: Callable[[], Any]
    expect: Any
    inputs: tuple = ()


def _snapshot(inputs: tuple) -> list:
    return [np.array(_np(a), copy=True) if _is_array(a) else None for a in inputs]


def _is_array(a: Any) -> bool:
    return isinstance(a, np.ndarray) or (torch is not None and isinstance(a, torch.Tensor))


def _np(a: Any) -> np.ndarray:
    if torch is not None and isinstance(a, torch.Tensor):
        t = a.detach()
        return (t.float() if t.dtype == torch.bfloat16 else t).cpu().numpy()
    return np.asarray(a)


def _raised_by_spherekit(exc: BaseException) -> bool:
    frames = traceback.extract_tb(exc.__traceback__)
    return bool(frames) and str(Path(frames[-1].filename).resolve()).startswith(PACKAGE)


def run(case: Case) -> tuple[str, str]:
    """`(outcome, detail)` of one case."""
    before = _snapshot(case.inputs)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = case.fn()
    except BaseException as exc:  # noqa: BLE001 - classified below
        if isinstance(exc, KeyboardInterrupt):
            raise
        detail = f"{type(exc).__name__}: {str(exc)[:160]}"
        if isinstance(case.expect, tuple) and isinstance(exc, case.expect) and str(exc) and (
                _raised_by_spherekit(exc) or isinstance(exc, MemoryError)):
            return "clean error", detail
        return "crash", detail
    if isinstance(case.expect, tuple):
        return "silently wrong", f"returned {type(result).__name__} where {case.expect} is documented"
    for b, a in zip(before, case.inputs, strict=False):
        if b is not None and not np.array_equal(b, _np(a), equal_nan=True):
            return "silently wrong", "an input was modified in place"
    try:
        ok = case.expect(result)
    except Exception as exc:  # noqa: BLE001 - a rule that cannot even be evaluated is a wrong result
        return "silently wrong", f"rule failed: {type(exc).__name__}: {exc}"
    return ("correct", "") if ok else ("silently wrong", "the result breaks its rule")


# ------------------------------------------------------------------ rules
def same_as(ref: Any, rtol: float = 0.0, atol: float = 0.0, dtype: Any = None) -> Callable[[Any], bool]:
    """The result equals `ref` (NaN where `ref` is NaN), with its shape (and `dtype` when given).

    `ref` may be a function computing the reference when the rule is first needed.
    """
    def rule(out: Any) -> bool:
        r = _np(ref() if callable(ref) else ref).astype(np.float64)
        o = _np(out).astype(np.float64)
        if dtype is not None and str(out.dtype) != str(dtype):
            return False
        return o.shape == r.shape and np.allclose(o, r, rtol=rtol, atol=atol, equal_nan=True)
    return rule


def shaped(shape: tuple, dtype: Any = None) -> Callable[[Any], bool]:
    def rule(out: Any) -> bool:
        return tuple(out.shape) == tuple(shape) and (dtype is None or str(out.dtype) == str(dtype))
    return rule


def nan_exactly(mask: np.ndarray) -> Callable[[Any], bool]:
    """NaN at `mask` (broadcast over leading dims), finite elsewhere."""
    def rule(out: Any) -> bool:
        o = _np(out).astype(np.float64)
        m = np.broadcast_to(mask, o.shape)
        return bool(np.isnan(o[m]).all() and np.isfinite(o[~m]).all())
    return rule


# ------------------------------------------------------------------ the catalogue
def _img(dtype: Any = np.float32, shape: tuple = (3, H, W)) -> np.ndarray:
    return np.random.default_rng(0).random(shape).astype(dtype)


def _flow(dtype: Any = np.float32, shape: tuple = (2, H, W)) -> np.ndarray:
    return np.random.default_rng(1).uniform(-2, 2, shape).astype(dtype)


def _pos() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(2)
    return rng.uniform(-2, W + 2, (4, 6)), rng.uniform(-2, H + 2, (4, 6))


def _big_endian(a: np.ndarray) -> np.ndarray:
    return a.astype(a.dtype.newbyteorder(">"))


#: image-taking functions: name → (callable of the image, positional extras)
def _image_functions() -> dict[str, Callable[[Any], Any]]:
    x, y = _pos()
    flow = _flow()
    return {
        "rotate_erp": lambda a: sk.rotate_erp(a, sk.R_ORTHO),
        "orthogonal_view": lambda a: sk.orthogonal_view(a),
        "primitive_view": lambda a: sk.primitive_view(a),
        "sample_erp": lambda a: sk.sample_erp(a, x, y),
        "SamplingGrid": lambda a: sk.SamplingGrid(x, y, (H, W))(a, "bicubic"),
        "warp_erp": lambda a: sk.warp_erp(a, flow if not (torch and isinstance(a, torch.Tensor))
                                          else torch.from_numpy(flow)),
        "erp_to_cubemap": lambda a: sk.erp_to_cubemap(a, 4),
        "erp_to_perspective": lambda a: sk.erp_to_perspective(a, fov_deg=90, size=4),
    }


#: flow-taking functions (one flow argument; the metrics compare it with a fixed ground truth)
def _flow_functions() -> dict[str, Callable[[Any], Any]]:
    g = _flow() * 0.5

    def like(f: Any) -> Any:  # (tensors: bfloat16 values, so that a bfloat16 call and its float32 twin agree)
        if torch is not None and isinstance(f, torch.Tensor):
            return torch.from_numpy(g).to(torch.bfloat16).to(f.dtype)
        return g.astype(f.dtype) if isinstance(f, np.ndarray) and f.dtype.kind == "f" else g
    return {
        "convert_flow": lambda f: sk.convert_flow(f, sk.R_ORTHO),
        "flow_to_orthogonal": lambda f: sk.flow_to_orthogonal(f),
        "flow_endpoints": lambda f: flowfields.flow_endpoints(f),
        "endpoint_rays": lambda f: flowfields.endpoint_rays(f),
        "wrap_flow": lambda f: flowfields.wrap_flow(f),
        "flow_to_angular_velocity": lambda f: flowfields.flow_to_angular_velocity(f),
        "epe": lambda f: sk.epe(f, like(f)),
        "sepe": lambda f: sk.sepe(f, like(f)),
        "fl_outliers": lambda f: sk.fl_outliers(f, like(f)),
        "mpf_rad": lambda f: sk.metrics.mpf_rad(f, like(f)),
        "flow_to_color": lambda f: sk.flow_to_color(f),
        "error_map": lambda f: viz.error_map(f, like(f)),
    }


def dtype_cases() -> Iterator[Case]:
    img, flow = _img(), _flow()
    for name, fn in _image_functions().items():
        ref = fn(img)
        for label, bad in (("complex", img.astype(np.complex64)), ("object", img.astype(object)),
                           ("str", img.astype(str)), ("bool", img > 0.5), ("datetime", img.astype("M8[s]"))):
            yield Case("dtypes", f"{name}({label} image)", lambda fn=fn, bad=bad: fn(bad), ERR)
        big = _big_endian(img)
        yield Case("dtypes", f"{name}(big-endian image)", lambda fn=fn, big=big: fn(big),
                   same_as(ref, dtype=np.dtype(np.float32)), (big,))
        f16 = img.astype(np.float16)
        yield Case("dtypes", f"{name}(float16 image)", lambda fn=fn, f16=f16: fn(f16),
                   same_as(lambda fn=fn, f16=f16: fn(f16.astype(np.float32)), atol=2e-3, dtype=np.dtype(np.float16)),
                   (f16,))
        u8 = (img * 255).astype(np.uint8)
        yield Case("dtypes", f"{name}(uint8 image)", lambda fn=fn, u8=u8: fn(u8),
                   same_as(lambda fn=fn, u8=u8: np.clip(np.floor(_np(fn(u8.astype(np.float64))) + 0.5), 0, 255),
                           atol=1.0, dtype=np.dtype(np.uint8)), (u8,))
        strided = np.ascontiguousarray(np.moveaxis(img, 0, -1))
        view = np.moveaxis(strided, -1, 0)
        yield Case("dtypes", f"{name}(channels-last view)", lambda fn=fn, view=view: fn(view), same_as(ref), (view,))
        if torch is not None:
            for tdt in (torch.bfloat16, torch.float16, torch.float64):
                t = torch.from_numpy(img).to(tdt)
                yield Case("dtypes", f"{name}(torch {tdt} image)", lambda fn=fn, t=t: fn(t),
                           same_as(lambda fn=fn, t=t: fn(t.float()), atol=2e-2 if tdt != torch.float64 else 1e-5,
                                   dtype=tdt), (t,))
            for tdt in (torch.uint8, torch.int16):  # rounded like the numpy integer images
                t = torch.from_numpy(img * 255).to(tdt)
                yield Case("dtypes", f"{name}(torch {tdt} image)", lambda fn=fn, t=t: fn(t),
                           same_as(lambda fn=fn, t=t: fn(t.numpy()), dtype=tdt), (t,))
            for tdt in (torch.complex64, torch.bool):
                t = torch.from_numpy(img).to(tdt)
                yield Case("dtypes", f"{name}(torch {tdt} image)", lambda fn=fn, t=t: fn(t), ERR)
    for name, fn in _flow_functions().items():
        ref = fn(flow)
        for label, bad in (("complex", flow.astype(np.complex128)), ("object", flow.astype(object)),
                           ("str", flow.astype(str)), ("bool", flow > 0)):
            yield Case("dtypes", f"{name}({label} flow)", lambda fn=fn, bad=bad: fn(bad), ERR)
        big = _big_endian(flow)
        yield Case("dtypes", f"{name}(big-endian flow)", lambda fn=fn, big=big: fn(big), same_as(ref, atol=1e-6),
                   (big,))
        ints = np.round(flow).astype(np.int16)  # the one flow rule: integer flows are exact pixel values
        yield Case("dtypes", f"{name}(int16 flow)", lambda fn=fn, ints=ints: fn(ints),
                   same_as(lambda fn=fn, ints=ints: fn(ints.astype(np.float64)), atol=1e-6), (ints,))
        if torch is not None:
            t = torch.from_numpy(flow).to(torch.bfloat16)
            yield Case("dtypes", f"{name}(torch bfloat16 flow)", lambda fn=fn, t=t: fn(t),
                       same_as(lambda fn=fn, t=t: fn(t.float()), rtol=2e-2, atol=2e-2), (t,))
    x, y = _pos()
    for label, conv in (("complex", lambda a: a + 0j), ("str", lambda a: a.astype(str)), ("bool", lambda a: a > 1),
                        ("object", lambda a: a.astype(object))):
        for fn_name, fn in (("sample_erp", lambda a: sk.sample_erp(img, a, y)),
                            ("SamplingGrid", lambda a: sk.SamplingGrid(a, y, (H, W))),
                            ("pixel_to_ray", lambda a: sk.pixel_to_ray(a, y, H, W)),
                            ("rotation_z", lambda a: sk.rotation_z(a)),
                            ("axis_angle_to_matrix", lambda a: sk.axis_angle_to_matrix(a[0, :3])),
                            ("euler_to_matrix", lambda a: sk.euler_to_matrix(a[0, :3], "zyx", frame="intrinsic")),
                            ("quaternion_to_matrix", lambda a: sk.quaternion_to_matrix(a[0, :4])),
                            ("check_rotation", lambda a: sk.check_rotation(a[:3, :3]))):
            yield Case("dtypes", f"{fn_name}({label} values)", lambda fn=fn, conv=conv: fn(conv(x)), ERR)
    bx = _big_endian(x)
    yield Case("dtypes", "SamplingGrid(big-endian positions)", lambda: sk.SamplingGrid(bx, _big_endian(y), (H, W))(img),
               same_as(sk.sample_erp(img, x, y)), (bx,))


def shape_cases() -> Iterator[Case]:
    img, flow = _img(), _flow()
    for name, fn in _image_functions().items():
        for label, bad in (("2-D", img[0]), ("1-D", img[0, 0]), ("0-D", np.float32(1.0)), ("H = 0", img[:, :0]),
                           ("W = 0", img[:, :, :0]), ("list", img.tolist()), ("None", None), ("a scalar", 3.0)):
            yield Case("shapes", f"{name}({label} image)", lambda fn=fn, bad=bad: fn(bad), ERR)
    for name, fn in _flow_functions().items():
        for label, bad in (("3 channels", np.zeros((3, H, W), np.float32)), ("1 channel", np.zeros((1, H, W))),
                           ("2-D", flow[0]), ("H = 0", flow[:, :0]), ("list", flow.tolist()), ("None", None)):
            yield Case("shapes", f"{name}({label} flow)", lambda fn=fn, bad=bad: fn(bad), ERR)
    x, y = _pos()
    pairs = [
        ("warp_erp(image and flow of different sizes)", lambda: sk.warp_erp(img, _flow(shape=(2, H, W + 1)))),
        ("warp_erp(batches that do not broadcast)", lambda: sk.warp_erp(_img(shape=(2, 3, H, W)),
                                                                        _flow(shape=(3, 2, H, W)))),
        ("warp_erp(numpy image, torch flow)", lambda: sk.warp_erp(img, torch.from_numpy(flow))),
        ("sample_erp(x and y of different shapes)", lambda: sk.sample_erp(img, x, y[:, :3])),
        ("sample_erp(1-D positions)", lambda: sk.sample_erp(img, x[0], y[0])),
        ("sample_erp(numpy x, torch y)", lambda: sk.sample_erp(img, x, torch.from_numpy(y))),
        ("SamplingGrid(image of another size)", lambda: sk.SamplingGrid(x, y, (H, W))(_img(shape=(3, H, W + 2)))),
        ("SamplingGrid(src_size (H,))", lambda: sk.SamplingGrid(x, y, (H,))),
        ("SamplingGrid(src_size (0, W))", lambda: sk.SamplingGrid(x, y, (0, W))),
        ("rotate_erp(R batch that does not broadcast)", lambda: sk.rotate_erp(_img(shape=(2, 3, H, W)),
                                                                              sk.random_rotation(3, seed=0))),
        ("rotate_erp(R of shape (3, 4))", lambda: sk.rotate_erp(img, np.eye(3, 4))),
        ("rotate_erp(out_size (4,))", lambda: sk.rotate_erp(img, sk.R_ORTHO, out_size=(4,))),
        ("rotate_erp(out_size (0, 4))", lambda: sk.rotate_erp(img, sk.R_ORTHO, out_size=(0, 4))),
        ("rotate_erp(out_size (-1, 4))", lambda: sk.rotate_erp(img, sk.R_ORTHO, out_size=(-1, 4))),
        ("rotate_erp(out= of another shape)", lambda: sk.rotate_erp(img, sk.R_ORTHO, out=np.empty((3, H, W + 1),
                                                                                                  np.float32))),
        ("rotate_erp(out= of another dtype)", lambda: sk.rotate_erp(img, sk.R_ORTHO,
                                                                    out=np.empty_like(img, np.float64))),
        ("rotate_erp(out= a list)", lambda: sk.rotate_erp(img, sk.R_ORTHO, out=[0.0])),
        ("epe(pred and gt of different shapes)", lambda: sk.epe(flow, flow[:, :, :4])),
        ("epe(numpy pred, torch gt)", lambda: sk.epe(flow, torch.from_numpy(flow))),
        ("flow_metrics(valid of another size)", lambda: sk.flow_metrics(flow, flow, valid=np.ones((H, W + 1), bool))),
        ("flow_metrics(valid complex)", lambda: sk.flow_metrics(flow, flow, valid=np.ones((H, W), complex))),
        ("write_flow(3-channel flow)", lambda: io.write_flow(os.path.join(tempfile.mkdtemp(), "a.flo"),
                                                             np.zeros((3, H, W)))),
        ("angle_between(vectors of length 2)", lambda: sk.metrics.angle_between(np.zeros(2), np.zeros(2))),
        ("band_means(masks of another size)", lambda: regions.band_means(np.zeros((H, W)), np.ones((2, H, 3), bool))),
    ]
    for name, fn in pairs:
        if torch is None and "torch" in name:
            continue
        yield Case("shapes", name, fn, ERR)


def empty_cases() -> Iterator[Case]:
    def e(*s):
        return np.zeros(s, np.float32)

    cases = [
        ("rotate_erp(batch 0)", lambda: sk.rotate_erp(e(0, 3, H, W), sk.R_ORTHO), (0, 3, H, W)),
        ("rotate_erp(C = 0)", lambda: sk.rotate_erp(e(0, H, W), sk.R_ORTHO), (0, H, W)),
        ("rotate_erp(R batch 0)", lambda: sk.rotate_erp(e(3, H, W), np.zeros((0, 3, 3))), (0, 3, H, W)),
        ("orthogonal_view(batch 0)", lambda: sk.orthogonal_view(e(0, 3, H, W)), (0, 3, H, W)),
        ("sample_erp(0 positions)", lambda: sk.sample_erp(e(3, H, W), e(0, 5), e(0, 5)), (3, 0, 5)),
        ("sample_erp(0 positions, bicubic uint8)", lambda: sk.sample_erp(np.zeros((3, H, W), np.uint8), e(2, 0),
                                                                         e(2, 0), "bicubic"), (3, 2, 0)),
        ("SamplingGrid(0 positions).prepare", lambda: sk.SamplingGrid(e(0, 3), e(0, 3), (H, W)).prepare().out_size,
         None),
        ("warp_erp(batch 0)", lambda: sk.warp_erp(e(0, 3, H, W), e(2, H, W)), (0, 3, H, W)),
        ("convert_flow(batch 0)", lambda: sk.convert_flow(e(0, 2, H, W), sk.R_ORTHO), (0, 2, H, W)),
        ("convert_flow(R batch 0)", lambda: sk.convert_flow(e(2, H, W), np.zeros((0, 3, 3))), (0, 2, H, W)),
        ("rotation_flow(Q batch 0)", lambda: sk.rotation_flow(np.zeros((0, 3, 3)), H, W), (0, 2, H, W)),
        ("flow_endpoints(batch 0)", lambda: flowfields.flow_endpoints(e(0, 2, H, W)), (0, 2, H, W)),
        ("endpoint_rays(batch 0)", lambda: flowfields.endpoint_rays(e(0, 2, H, W)), (0, 3, H, W)),
        ("epe(batch 0)", lambda: sk.epe(e(0, 2, H, W), e(0, 2, H, W)), (0, H, W)),
        ("sepe(batch 0)", lambda: sk.sepe(e(0, 2, H, W), e(0, 2, H, W)), (0, H, W)),
        ("fl_outliers(batch 0)", lambda: sk.fl_outliers(e(0, 2, H, W), e(0, 2, H, W)), (0, H, W)),
        ("flow_to_color(batch 0)", lambda: sk.flow_to_color(e(0, 2, H, W)), (0, 3, H, W)),
        ("check_rotation(0 matrices)", lambda: sk.check_rotation(np.zeros((0, 3, 3))), (0, 3, 3)),
        ("axis_angle_to_matrix(0 vectors)", lambda: sk.axis_angle_to_matrix(np.zeros((0, 3))), (0, 3, 3)),
        ("matrix_to_quaternion(0 matrices)", lambda: sk.matrix_to_quaternion(np.zeros((0, 3, 3))), (0, 4)),
        ("rotation_angle(0 matrices)", lambda: sk.rotation_angle(np.zeros((0, 3, 3))), (0,)),
        ("random_rotation(0)", lambda: sk.random_rotation(0), (0, 3, 3)),
        ("pixel_to_ray(0 positions)", lambda: sk.pixel_to_ray(e(0), e(0), H, W), (0, 3)),
        ("ray_to_pixel(0 rays)", lambda: sk.ray_to_pixel(e(0, 3), H, W)[0], (0,)),
    ]
    for name, fn, shape in cases:
        rule = (lambda out: tuple(out) == (0, 3)) if shape is None else shaped(shape)
        yield Case("empty inputs", name, fn, rule)

    def metrics_empty(out: Any) -> bool:
        return out.counts["all"] == {"images": 0, "pixels": 0} and all(math.isnan(v) for v in out.as_dict().values())

    yield Case("empty inputs", "flow_metrics(batch 0)", lambda: sk.flow_metrics(e(0, 2, H, W), e(0, 2, H, W)),
               metrics_empty)
    if torch is not None:
        t = torch.zeros
        yield Case("empty inputs", "rotate_erp(torch batch 0)", lambda: sk.rotate_erp(t(0, 3, H, W), sk.R_ORTHO),
                   shaped((0, 3, H, W)))
        yield Case("empty inputs", "sample_erp(torch, 0 positions)",
                   lambda: sk.sample_erp(t(3, H, W), t(0, 2), t(0, 2)), shaped((3, 0, 2)))
        yield Case("empty inputs", "convert_flow(torch batch 0)",
                   lambda: sk.convert_flow(t(0, 2, H, W), sk.R_ORTHO), shaped((0, 2, H, W)))


def nonfinite_cases() -> Iterator[Case]:
    img = _img(np.float64, (2, H, W))
    x, y = _pos()
    bad = np.zeros(x.shape, bool)
    specials = [(np.nan, 1.0), (1.0, np.inf), (-np.inf, 2.0), (1e20, 2.0), (2.0, -3e9), (2.0**24 + 2, 0.0)]
    xb, yb = x.copy(), y.copy()
    for k, (a, b) in enumerate(specials):
        xb.flat[k], yb.flat[k] = a, b
        bad.flat[k] = True
    kernels = ["numpy", "numba"] if sk.has_numba() else ["numpy"]
    for kernel in kernels + (["torch"] if torch is not None else []):
        for mode in MODES:
            for boundary in ("sphere", "planar"):
                src = torch.from_numpy(img) if kernel == "torch" else img
                yield Case("non-finite", f"SamplingGrid({kernel}, {mode}, {boundary}; bad positions)",
                           lambda src=src, mode=mode, boundary=boundary, kernel=kernel: sk.SamplingGrid(
                               xb, yb, (H, W), boundary=boundary)(src, mode, kernel=kernel), nan_exactly(bad), (xb, yb))
                yield Case("non-finite", f"SamplingGrid({kernel}, {mode}, {boundary}; uint8 image, bad positions)",
                           lambda src=src, mode=mode, boundary=boundary, kernel=kernel: sk.SamplingGrid(
                               xb, yb, (H, W), boundary=boundary)((src * 255).to(torch.uint8) if kernel == "torch"
                                                                  else (src * 255).astype(np.uint8), mode,
                                                                  kernel=kernel), ERR)
    flow = _flow(np.float64)
    fb = flow.copy()
    fb[0, 1, 2], fb[1, 3, 4], fb[0, 5, 6] = np.nan, np.inf, 1e30
    fbad = np.zeros((H, W), bool)
    fbad[1, 2] = fbad[3, 4] = fbad[5, 6] = True
    for mode in MODES:
        yield Case("non-finite", f"warp_erp({mode}; NaN/inf/huge flow)",
                   lambda mode=mode: sk.warp_erp(img, fb, mode=mode),
                   nan_exactly(fbad), (fb,))
        yield Case("non-finite", f"warp_erp({mode}; uint8 image, NaN flow)",
                   lambda mode=mode: sk.warp_erp((img * 255).astype(np.uint8), fb, mode=mode), ERR)
    imgn = img.copy()
    imgn[0, 2, 3] = np.nan
    for mode in MODES:
        ref = sk.rotate_erp(imgn, sk.R_ORTHO, mode=mode)
        yield Case("non-finite", f"rotate_erp({mode}; NaN pixel) kernels agree",
                   lambda mode=mode: sk.SamplingGrid.from_rotation(sk.R_ORTHO, H, W, dtype=np.float64)(
                       imgn, mode, kernel="numpy"), same_as(ref, atol=1e-9), (imgn,))
    g = _flow(np.float64, (2, 2, H, W))
    for label, value in (("NaN", np.nan), ("inf", np.inf)):
        p = g + 0.3
        p[1, 0, 0, 3] = value

        def all_nan_poles(out: Any) -> bool:
            return all(math.isnan(v) for v in out["all"].values()) and all(
                math.isnan(v) for v in out["poles"].values()) and all(math.isfinite(v) for v in out["equator"].values())
        yield Case("non-finite", f"flow_metrics({label} prediction)", lambda p=p: sk.flow_metrics(p, g),
                   all_nan_poles, (p,))
        acc = sk.FlowMetricAccumulator()
        yield Case("non-finite", f"FlowMetricAccumulator({label} prediction)",
                   lambda p=p, acc=acc: (acc.update(p, g), acc.compute())[1], all_nan_poles, (p,))
        yield Case("non-finite", f"fl_outliers({label} prediction)", lambda p=p: sk.fl_outliers(p, g)[1, 0, 3],
                   lambda out: bool(out))
        yield Case("non-finite", f"sepe({label} prediction)", lambda p=p: sk.sepe(p, g),
                   nan_exactly(np.isin(np.arange(2 * H * W).reshape(2, H, W), [H * W + 3])))
        valid = np.ones((2, H, W), bool)
        valid[1, 0, 3] = False
        yield Case("non-finite", f"flow_metrics({label} prediction, masked out)",
                   lambda p=p, valid=valid: sk.flow_metrics(p, g, valid=valid),
                   lambda out: all(math.isfinite(v) for v in out.as_dict().values()), (p,))
    huge = g.astype(np.float32)
    huge[0, 0, 0, 0] = 1e20
    yield Case("non-finite", "flow_metrics(huge finite float32 prediction)", lambda: sk.flow_metrics(huge, g.astype(
        np.float32)), lambda out: out["all"]["epe"] == math.inf and math.isfinite(out["equator"]["epe"]), (huge,))
    if torch is not None:
        p = torch.zeros(1, 2, 4, 8, dtype=torch.float64, requires_grad=True)

        def grad_of_epe() -> Any:
            sk.epe(p, torch.zeros(1, 2, 4, 8, dtype=torch.float64)).sum().backward()
            return p.grad
        yield Case("non-finite", "epe gradient at pred == gt", grad_of_epe, lambda gr: bool(torch.isfinite(gr).all()))
    yield Case("non-finite", "flow_to_color(NaN flow) is black there",
               lambda: sk.flow_to_color(fb)[:, 1, 2], lambda c: np.array_equal(_np(c), [0, 0, 0]), (fb,))
    yield Case("non-finite", "write/read .flo keeps NaN", lambda: _roundtrip(".flo", fb),
               same_as(fb.astype(np.float32)), (fb,))
    yield Case("non-finite", "check_rotation(NaN)", lambda: sk.check_rotation(np.full((3, 3), np.nan)), ERR)
    yield Case("non-finite", "quaternion_to_matrix(inf)",
               lambda: sk.quaternion_to_matrix(np.array([np.inf, 0, 0, 1.0])), ERR)


def _roundtrip(ext: str, flow: np.ndarray) -> np.ndarray:
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "f" + ext)
        io.write_flow(path, flow)
        return io.read_flow(path)


def option_cases() -> Iterator[Case]:
    img, flow = _img(), _flow()
    x, y = _pos()
    bad_strings = ["linear", "", None, 1, ["bilinear"]]
    for v in bad_strings:
        yield Case("options", f"rotate_erp(mode={v!r})", lambda v=v: sk.rotate_erp(img, sk.R_ORTHO, mode=v), ERR)
        yield Case("options", f"sample_erp(kernel={v!r})", lambda v=v: sk.sample_erp(img, x, y, kernel=v), ERR)
        yield Case("options", f"SamplingGrid(boundary={v!r})", lambda v=v: sk.SamplingGrid(x, y, (H, W), boundary=v),
                   ERR)
        yield Case("options", f"sepe(endpoint={v!r})", lambda v=v: sk.sepe(flow, flow, endpoint=v), ERR)
        yield Case("options", f"euler_to_matrix(frame={v!r})",
                   lambda v=v: sk.euler_to_matrix(np.zeros(3), "zyx", frame=v), ERR)
        if v is not None:  # (None: the default protocol)
            yield Case("options", f"flow_metrics(protocol={v!r})", lambda v=v: sk.flow_metrics(flow, flow, protocol=v),
                       ERR)
        yield Case("options", f"flow_to_angular_velocity(representation={v!r})",
                   lambda v=v: flowfields.flow_to_angular_velocity(flow, representation=v), ERR)
    for v in ("yes", 1, np.array([True]), None):
        yield Case("options", f"epe(wrap={v!r})", lambda v=v: sk.epe(flow, flow, wrap=v), ERR)
        yield Case("options", f"fl_outliers(wrap={v!r})", lambda v=v: sk.fl_outliers(flow, flow, wrap=v), ERR)
        yield Case("options", f"wrap_flow(across_poles={v!r})",
                   lambda v=v: flowfields.wrap_flow(flow, across_poles=v), ERR)
        yield Case("options", f"euler_to_matrix(degrees={v!r})",
                   lambda v=v: sk.euler_to_matrix(np.zeros(3), "zyx", frame="intrinsic", degrees=v), ERR)
        yield Case("options", f"quaternion_to_matrix(scalar_first={v!r})",
                   lambda v=v: sk.quaternion_to_matrix(np.array([1.0, 0, 0, 0]), scalar_first=v), ERR)
        yield Case("options", f"check_rotation(batch={v!r})", lambda v=v: sk.check_rotation(np.eye(3), batch=v), ERR)
        if v is not None:  # (None: the protocol's choice)
            yield Case("options", f"flow_metrics(area_weighted={v!r})",
                       lambda v=v: sk.flow_metrics(flow, flow, area_weighted=v), ERR)
    for v in (np.nan, -1.0, "1e-3", np.inf, 1j):
        yield Case("options", f"check_rotation(atol={v!r})", lambda v=v: sk.check_rotation(np.eye(3), atol=v), ERR)
        yield Case("options", f"random_rotation(max_angle={v!r})", lambda v=v: sk.random_rotation(max_angle=v), ERR)
        yield Case("options", f"flow_to_color(max_radius={v!r})", lambda v=v: sk.flow_to_color(flow, max_radius=v),
                   ERR)
        yield Case("options", f"error_map(scale_px={v!r})", lambda v=v: viz.error_map(flow, flow, scale_px=v), ERR)
        yield Case("options", f"fl_outliers(abs_px={v!r})", lambda v=v: sk.fl_outliers(flow, flow, abs_px=v), ERR)
        yield Case("options", f"flow_metrics(polar_lat_deg={v!r})",
                   lambda v=v: sk.flow_metrics(flow, flow, polar_lat_deg=v), ERR)
    for v in (0, -1, 2.5, "8", True, None, np.nan, 1j):
        for name, fn in (("pixel_area", lambda v: sk.pixel_area(v, W)), ("quadrature_weights",
                                                                          lambda v: sk.quadrature_weights(H, v)),
                         ("region_masks", lambda v: regions.region_masks(v, W)),
                         ("rotation_flow", lambda v: sk.rotation_flow(sk.R_ORTHO, v, W)),
                         ("wrap_x", lambda v: sk.wrap_x(x, v)), ("pixel_to_ray", lambda v: sk.pixel_to_ray(x, y, v, W)),
                         ("rotate_erp out_size", lambda v: sk.rotate_erp(img, sk.R_ORTHO, out_size=(v, 4))),
                         ("random_rotation n", lambda v: sk.random_rotation(v if v not in (0, None) else -2)),
                         ("error_by_latitude bins", lambda v: viz.error_by_latitude(flow, flow, bins=v)),
                         ("latitude_bands", lambda v: regions.latitude_bands(H, W, v))):
            yield Case("options", f"{name}({v!r})", lambda fn=fn, v=v: fn(v), ERR)
    for name, fn in (("read_flow(3)", lambda: io.read_flow(3)), ("read_flow(None)", lambda: io.read_flow(None)),
                     ("write_flow(1.5, flow)", lambda: io.write_flow(1.5, flow)),
                     ("read_flow('x.bmp')", lambda: io.read_flow("x.bmp")),
                     ("write_kitti_flow(out_of_range='wrap')",
                      lambda: io.write_kitti_flow(os.path.join(tempfile.mkdtemp(), "a.png"), flow,
                                                  out_of_range="wrap")),
                     ("write_png(compress_level=11)",
                      lambda: io.write_png(os.path.join(tempfile.mkdtemp(), "a.png"), np.zeros((3, 2, 2), np.uint8),
                                           compress_level=11)),
                     ("write_png(compress_level='1')",
                      lambda: io.write_png(os.path.join(tempfile.mkdtemp(), "a.png"), np.zeros((3, 2, 2), np.uint8),
                                           compress_level="1"))):
        yield Case("options", name, fn, ERR)
    from spherekit.data import make_scene, render_pair, render_view

    scene = make_scene(0, texture_size=16)
    for name, fn in (("render_pair(seed='a')", lambda: render_pair(4, 8, seed="a", texture_size=16)),
                     ("render_pair(seed=-1)", lambda: render_pair(4, 8, seed=-1, texture_size=16)),
                     ("render_pair(texture_size=2.5)", lambda: render_pair(4, 8, texture_size=2.5)),
                     ("render_pair(orthogonal_images='yes')",
                      lambda: render_pair(4, 8, texture_size=16, orthogonal_images="yes")),
                     ("render_pair(translation of 2 values)", lambda: render_pair(4, 8, translation=[0.1, 0.0],
                                                                                  texture_size=16)),
                     ("render_view(complex rotation)", lambda: render_view(scene, 4, 8, rotation=np.eye(3) + 0j)),
                     ("render_view(complex position)", lambda: render_view(scene, 4, 8, position=np.array([1j, 0, 0]))),
                     ("render_view(position 'origin')", lambda: render_view(scene, 4, 8, position="origin")),
                     ("render_view(NaN position)", lambda: render_view(scene, 4, 8, position=[np.nan, 0, 0])),
                     ("render_view(supersample=0)", lambda: render_view(scene, 4, 8, supersample=0)),
                     ("render_view(kernel=None)", lambda: render_view(scene, 4, 8, kernel=None))):
        yield Case("options", name, fn, ERR)
    p = os.path.join(tempfile.mkdtemp(), "b.flo")
    yield Case("options", "write_flow / read_flow with a bytes path",
               lambda: (io.write_flow(os.fsencode(p), flow), io.read_flow(os.fsencode(p)))[1], same_as(flow))


def rotation_cases() -> Iterator[Case]:
    flow64 = sk.rotation_flow(sk.rotation_z(0.2), H, W)
    img64 = _img(np.float64)
    for seed in range(10):
        R32 = sk.random_rotation(seed=seed).astype(np.float32)
        yield Case("rotations", f"convert_flow(float64 flow, float32 R #{seed})",
                   lambda R=R32: sk.convert_flow(flow64, R),
                   same_as(lambda R=R32: sk.convert_flow(flow64, R.astype(np.float64))))
        yield Case("rotations", f"rotate_erp(float64 image, float32 R #{seed})", lambda R=R32: sk.rotate_erp(img64, R),
                   same_as(lambda R=R32: sk.rotate_erp(img64, R.astype(np.float64)), atol=1e-12))
        yield Case("rotations", f"check_rotation(float32 R cast to float64 #{seed})",
                   lambda R=R32: sk.check_rotation(R.astype(np.float64)), same_as(R32.astype(np.float64)))
    bad = {"scaled": 1.01 * np.eye(3), "reflection": np.diag([1.0, 1.0, -1.0]), "zeros": np.zeros((3, 3)),
           "NaN": np.full((3, 3), np.nan), "shear": np.array([[1, 1e-3, 0], [0, 1, 0], [0, 0, 1.0]]),
           "(3, 4)": np.eye(3, 4), "(3,)": np.ones(3), "string": "identity", "None": None}
    for label, R in bad.items():
        for name, fn in (("rotate_erp", lambda R: sk.rotate_erp(img64, R)), ("convert_flow",
                                                                            lambda R: sk.convert_flow(flow64, R)),
                         ("rotation_flow", lambda R: sk.rotation_flow(R, H, W)),
                         ("SamplingGrid.from_rotation", lambda R: sk.SamplingGrid.from_rotation(R, H, W)),
                         ("to_scipy", lambda R: sk.to_scipy(R)), ("check_rotation", lambda R: sk.check_rotation(R))):
            yield Case("rotations", f"{name}({label} R)", lambda fn=fn, R=R: fn(R), ERR)
    yield Case("rotations", "check_rotation(list of lists)", lambda: sk.check_rotation(np.eye(3).tolist()),
               same_as(np.eye(3)))
    yield Case("rotations", "axis_angle_to_matrix(0j axis)", lambda: sk.axis_angle_to_matrix(np.array([0, 0, 1j])), ERR)
    yield Case("rotations", "quaternion_to_matrix(zero)", lambda: sk.quaternion_to_matrix(np.zeros(4)), ERR)
    if torch is not None:
        Rt = torch.tensor(sk.random_rotation(seed=3), requires_grad=True)
        yield Case("rotations", "rotate_erp(torch R with grad)", lambda: sk.rotate_erp(torch.from_numpy(img64), Rt),
                   same_as(sk.rotate_erp(img64, sk.random_rotation(seed=3)), atol=1e-9))


def file_cases() -> Iterator[Case]:
    d = Path(tempfile.mkdtemp())
    flow = _flow()
    good = {}
    for ext in io.FLOW_EXTENSIONS:
        p = d / f"good{ext}"
        io.write_flow(p, flow)
        good[ext] = p.read_bytes()
    for ext, data in good.items():
        variants = {"empty": b"", "truncated": data[: len(data) // 2], "header only": data[:12],
                    "one byte short": data[:-1], "one byte more": data + b"\0", "flipped magic": bytes([data[0] ^ 0xFF])
                    + data[1:], "random": np.random.default_rng(0).bytes(len(data)), "text": b"not a flow file\n" * 4}
        for label, blob in variants.items():
            p = d / f"{label.replace(' ', '_')}{ext}"
            p.write_bytes(blob)
            # a zip archive is read from its end: a byte appended after it leaves the array intact
            expect = same_as(flow) if (ext, label) == (".npz", "one byte more") else (io.FlowFileError,)
            yield Case("files", f"read_flow({ext}, {label})", lambda p=p: io.read_flow(p), expect)
        p = d / f"good{ext}"
        yield Case("files", f"read_flow({ext}, intact)", lambda p=p: io.read_flow(p),
                   same_as(flow, atol=1 / 128 if ext == ".png" else 0.0))
    for ext in (".flo", ".pfm"):
        data = bytearray(good[ext])
        if ext == ".flo":
            data[4:8] = np.int32(1 << 30).tobytes()  # width 2**30: a header that would allocate 8 GB
        else:
            data = bytearray(b"PF\n1073741824 1073741824\n-1.0\n") + data[data.index(b"-1") + 5:]
        p = d / f"huge_header{ext}"
        p.write_bytes(bytes(data))
        yield Case("files", f"read_flow({ext}, header declaring 2**30 columns)", lambda p=p: io.read_flow(p),
                   (io.FlowFileError,))
    yield Case("files", "read_flow(a directory)", lambda: io.read_flow(d / "sub.flo") if (d / "sub.flo").mkdir() is None
               else None, (IsADirectoryError, io.FlowFileError, PermissionError))
    yield Case("files", "read_flow(missing file)", lambda: io.read_flow(d / "missing.flo"), (FileNotFoundError,))


def fault_cases() -> Iterator[Case]:
    img = _img()
    ro = np.empty_like(img)
    ro.setflags(write=False)
    yield Case("faults", "rotate_erp(read-only out=)", lambda: sk.rotate_erp(img, sk.R_ORTHO, out=ro), ERR)
    buf = np.empty_like(img)
    yield Case("faults", "rotate_erp(out= the input itself)", lambda: sk.rotate_erp(buf.__setitem__(..., img) or buf,
                                                                                     sk.R_ORTHO, out=buf),
               same_as(sk.rotate_erp(img, sk.R_ORTHO)))
    for name, fn in (("quadrature_weights(100000, 200000)", lambda: sk.quadrature_weights(100_000, 200_000)),
                     ("pixel_area(10**6, 10**7)", lambda: sk.pixel_area(10**6, 10**7)),
                     ("region_masks(10**6, 10**7)", lambda: regions.region_masks(10**6, 10**7)),
                     ("rotation_grid(R, 10**6, 10**7)", lambda: sk.rotation_grid(sk.R_ORTHO, 10**6, 10**7))):
        yield Case("faults", f"{name} (too large: fails at once)", fn, (MemoryError, ValueError))
    R = sk.random_rotation(seed=4)
    img4 = _img(shape=(4, 3, 32, 64))
    flow = _flow(shape=(2, 32, 64))
    for name, fn, n in (("rotate_erp", lambda: sk.rotate_erp(img4, R), 8), ("convert_flow",
                                                                          lambda: sk.convert_flow(flow, R), 6)):
        ref = fn()
        yield Case("faults", f"{name} in {n} threads at once", lambda fn=fn, n=n: _in_threads(fn, n),
                   lambda outs, ref=ref: all(np.array_equal(o, ref) for o in outs), (img4, flow))
    yield Case("faults", "sampling a plane of 40000 × 65536 pixels (sparse file)", _huge_plane, lambda ok: ok is True)
    if hasattr(os, "fork") and sk.has_numba():
        probe = ROOT / "tests" / "fork_probe.py"
        for starter in ("rendering", "user-numba", "user-numba-first", "spherekit"):
            for child in ("pool",) + (("dataloader",) if torch is not None and starter == "rendering" else ()):
                yield Case("faults", f"forked {child} after {starter} started the thread pool",
                           lambda s=starter, c=child: _subprocess([str(probe), s, c]), lambda out: out == "ok")


def _in_threads(fn: Callable[[], Any], n: int) -> list:
    """The results of `n` threads calling `fn` at the same time."""
    outs: list = [None] * n
    ts = [threading.Thread(target=lambda i=i: outs.__setitem__(i, fn())) for i in range(n)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    return outs


def _huge_plane() -> bool:
    Hh, Wh = 40_000, 65_536
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "big.f32")
        with open(path, "wb") as f:
            f.truncate(Hh * Wh * 4)
        img = np.memmap(path, dtype=np.float32, mode="r+", shape=(1, Hh, Wh))
        img[0, 35_000, 60_000:60_002] = [5.0, 7.0]
        out = sk.sample_erp(img, np.array([[60_000.0, 60_000.5]]), np.array([[35_000.0, 35_000.0]]))
        ok = np.array_equal(out[0, 0], [5.0, 6.0])
        del img
    return ok


def _subprocess(args: list[str]) -> str:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), *sys.path]))
    try:
        res = subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=300, env=env)
    except subprocess.TimeoutExpired as exc:
        raise RuntimeError("the forked children hung (killed by GNU OpenMP?)") from exc
    if res.returncode:
        raise RuntimeError(f"exit status {res.returncode}: {res.stderr.strip().splitlines()[-1:]}")
    return res.stdout.strip()


# ------------------------------------------------------------------ issue 24, findings 8-17
#: image-taking functions with a `channel_axis` argument: name → callable of (image, channel_axis)
def _layout_functions() -> dict[str, Callable[[Any, int], Any]]:
    x, y = _pos()
    flow = _flow()
    faces = sk.erp_to_cubemap(_img(), 4)

    def warp(a: Any, c: int) -> Any:
        f = torch.from_numpy(flow) if torch is not None and isinstance(a, torch.Tensor) else flow
        return sk.warp_erp(a, f, channel_axis=c)
    return {
        "rotate_erp": lambda a, c: sk.rotate_erp(a, sk.R_ORTHO, channel_axis=c),
        "orthogonal_view": lambda a, c: sk.orthogonal_view(a, channel_axis=c),
        "primitive_view": lambda a, c: sk.primitive_view(a, channel_axis=c),
        "sample_erp": lambda a, c: sk.sample_erp(a, x, y, channel_axis=c),
        "SamplingGrid": lambda a, c: sk.SamplingGrid(x, y, (H, W))(a, "bicubic", channel_axis=c),
        "warp_erp": warp,
        "erp_to_cubemap": lambda a, c: sk.erp_to_cubemap(a, 4, channel_axis=c),
        "erp_to_perspective": lambda a, c: sk.erp_to_perspective(a, fov_deg=90, size=4, channel_axis=c),
        "cubemap_to_erp": lambda a, c: sk.cubemap_to_erp(faces if a is None else a, H, W, channel_axis=c),
    }


def layout_cases() -> Iterator[Case]:
    """Finding 3: a channels-first array passed as channels-last (and the reverse) is refused, not misread."""
    img = _img()
    faces = sk.erp_to_cubemap(img, 4)
    for name, fn in _layout_functions().items():
        chw = faces if name == "cubemap_to_erp" else img
        hwc = np.ascontiguousarray(np.moveaxis(chw, -3, -1))
        ref = fn(chw, -3)
        yield Case("layouts", f"{name}(channels-first image, channel_axis=-1)", lambda fn=fn, a=chw: fn(a, -1), ERR,
                   (chw,))
        yield Case("layouts", f"{name}(channels-last image, channel_axis=-3)", lambda fn=fn, a=hwc: fn(a, -3), ERR,
                   (hwc,))
        yield Case("layouts", f"{name}(channels-last image, channel_axis=-1)", lambda fn=fn, a=hwc: fn(a, -1),
                   same_as(np.moveaxis(_np(ref), -3, -1)), (hwc,))
        batch = np.stack([chw, chw[..., ::-1, :]])
        yield Case("layouts", f"{name}(batch of channels-first images, channel_axis=-1)",
                   lambda fn=fn, a=batch: fn(a, -1), ERR, (batch,))
        if torch is not None:
            t = torch.from_numpy(chw)
            yield Case("layouts", f"{name}(torch channels-first image, channel_axis=-1)", lambda fn=fn, t=t: fn(t, -1),
                       ERR, (t,))
        for c in (-2, 0, 1, "last", 1.0, True):
            yield Case("layouts", f"{name}(channel_axis={c!r})", lambda fn=fn, a=chw, c=c: fn(a, c), ERR)
        if name != "cubemap_to_erp":  # None: no channel axis, the planes of a batch (faces: the stack's own axis)
            yield Case("layouts", f"{name}(channel_axis=None)", lambda fn=fn, a=chw: fn(a, None),
                       same_as(lambda fn=fn, a=chw: np.squeeze(_np(fn(a[..., None, :, :], -3)), axis=-3)), (chw,))


def byte_order_cases() -> Iterator[Case]:
    """Finding 12: byte-swapped images keep their precision through every resampling entry point."""
    for dtype in (">f8", ">f4", ">u2", ">i2"):
        native = np.dtype(dtype).newbyteorder("=")
        scale = 1000 if native.kind in "iu" else 1
        img = (_img(np.float64) * scale).astype(native)
        faces = sk.erp_to_cubemap(img, 4)
        for name, fn in _layout_functions().items():
            src = faces if name == "cubemap_to_erp" else img
            ref = fn(src, -3)
            swapped = src.astype(np.dtype(dtype))
            yield Case("byte order", f"{name}({dtype} image)", lambda fn=fn, a=swapped: fn(a, -3),
                       same_as(ref, dtype=native), (swapped,))
            hwc = np.ascontiguousarray(np.moveaxis(swapped, -3, -1))
            yield Case("byte order", f"{name}({dtype} channels-last image)", lambda fn=fn, a=hwc: fn(a, -1),
                       same_as(np.moveaxis(_np(ref), -3, -1), dtype=native), (hwc,))
    img = _img(np.float64)
    for name, fn in _flow_functions().items():
        if name in ("epe", "sepe", "fl_outliers", "mpf_rad", "error_map", "flow_to_color"):
            continue  # (their big-endian float32 cases are in "dtypes")
        flow = _flow(np.float64)
        ref = fn(flow)
        big = _big_endian(flow)
        yield Case("byte order", f"{name}(>f8 flow)", lambda fn=fn, big=big: fn(big),
                   same_as(ref, dtype=np.asarray(ref).dtype), (big,))
    x, y = _pos()
    for kernel in ["numpy", "numba"] if sk.has_numba() else ["numpy"]:
        yield Case("byte order", f"sample_erp({kernel}, >f8 image and >f8 positions)",
                   lambda k=kernel: sk.sample_erp(_big_endian(img), _big_endian(x), _big_endian(y), kernel=k),
                   same_as(sk.sample_erp(img, x, y, kernel=kernel), dtype=np.dtype(np.float64)))
    yield Case("byte order", "rotate_erp(>f8 image, >f8 R)",
               lambda: sk.rotate_erp(_big_endian(img), _big_endian(sk.rotation_z(0.3))),
               same_as(sk.rotate_erp(img, sk.rotation_z(0.3)), dtype=np.dtype(np.float64)))


def _png_declaring(width: int, height: int) -> bytes:
    """A valid 2 x 2 RGB PNG whose IHDR (CRC fixed) declares `width x height` pixels."""
    import struct
    import zlib

    data = bytearray(_encoded(np.zeros((3, 2, 2), np.uint8), ".png"))
    data[16:24] = struct.pack(">II", width, height)
    data[29:33] = struct.pack(">I", zlib.crc32(bytes(data[12:29])))
    return bytes(data)


def _jpeg_declaring(width: int, height: int) -> bytes:
    """A valid 8 x 8 baseline JPEG whose frame header (SOF0) declares `width x height` pixels."""
    import struct

    data = bytearray(_encoded(np.zeros((3, 8, 8), np.uint8), ".jpg"))
    i = data.index(b"\xff\xc0")
    data[i + 5:i + 9] = struct.pack(">HH", height, width)
    return bytes(data)


def _encoded(image: np.ndarray, ext: str) -> bytes:
    """The bytes `io.write_image` writes for `image` as `ext`."""
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"a{ext}"
        io.write_image(path, image)
        return path.read_bytes()


def _cli(*argv: Any) -> tuple[int, str]:
    """`spherekit.cli.main(argv)` in this process: `(exit status, stderr)`."""
    import contextlib
    import io as stdio

    from spherekit.cli import main as cli_main

    err, out = stdio.StringIO(), stdio.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = cli_main([str(a) for a in argv])
    return code, err.getvalue()


def _user_error(*, absent: Path | None = None) -> Callable[[tuple[int, str]], bool]:
    """The CLI's user error: exit status 2, one line `spherekit …: error: …`, no traceback (and no `absent` output)."""
    def rule(res: tuple[int, str]) -> bool:
        code, err = res
        lines = err.strip().splitlines()
        return (code == 2 and len(lines) == 1 and lines[0].startswith("spherekit") and "error:" in lines[0]
                and (absent is None or not absent.exists()))
    return rule


def image_file_cases() -> Iterator[Case]:
    """Finding 13: forged headers (decompression bombs) and mislabelled files, through read_image and the CLI."""
    d = Path(tempfile.mkdtemp())
    rgb = (_img(shape=(3, H, W)) * 255).astype(np.uint8)
    deep = (_img(shape=(1, H, W)) * 60000).astype(np.uint16)
    png, jpg, deep_png = _encoded(rgb, ".png"), _encoded(rgb, ".jpg"), _encoded(deep, ".png")
    blobs = {
        "PNG header declaring 100000 x 100000.png": _png_declaring(100_000, 100_000),
        "PNG header declaring 100000 x 100000.jpg": _png_declaring(100_000, 100_000),
        "PNG header declaring 2**31-1 x 1.png": _png_declaring(2**31 - 1, 1),
        "PNG header declaring 0 x 0.png": _png_declaring(0, 0),
        "JPEG header declaring 65500 x 65500.jpg": _jpeg_declaring(65_500, 65_500),
        "JPEG header declaring 65500 x 65500.png": _jpeg_declaring(65_500, 65_500),
        "JPEG header declaring 0 x 8.jpg": _jpeg_declaring(0, 8),
        "GIF named.png": b"GIF89a" + bytes(40),
        "text named.jpg": b"not an image\n" * 4,
        "empty.png": b"",
        "truncated PNG.png": png[: len(png) // 2],
        "truncated JPEG.jpg": jpg[: len(jpg) // 2],
        "PNG signature only.png": png[:8],
        "JPEG marker only.jpeg": jpg[:2],
        "flow file named.png": (_flow().tobytes()),
    }
    for label, blob in blobs.items():
        p = d / label.replace(" ", "_").replace("*", "")
        p.write_bytes(blob)
        yield Case("image files", f"read_image({label})", lambda p=p: io.read_image(p), (io.ImageFileError,))
        out = d / f"out-{p.stem}.png"
        yield Case("image files", f"spherekit rotate ({label})", lambda p=p, out=out: _cli("rotate", p, out,
                                                                                          "--yaw", "10"),
                   _user_error(absent=out))
    mislabelled = {"16-bit PNG named .jpg": (deep_png, ".jpg", ".png"),
                   "16-bit PNG named .jpeg": (deep_png, ".jpeg", ".png"),
                   "RGB PNG named .jpg": (png, ".jpg", ".png"), "JPEG named .png": (jpg, ".png", ".jpg")}
    for label, (blob, ext, true_ext) in mislabelled.items():
        stem = label.replace(" ", "_").replace(".", "")
        p, genuine = d / f"{stem}{ext}", d / f"{stem}-genuine{true_ext}"
        p.write_bytes(blob)
        genuine.write_bytes(blob)
        # the content decides: the same array, and the same CLI result, as the correctly named file
        yield Case("image files", f"read_image({label})", lambda p=p: io.read_image(p),
                   same_as(lambda g=genuine: io.read_image(g), dtype=io.read_image(genuine).dtype))
        yield Case("image files", f"spherekit rotate ({label})", lambda p=p: _rotated_by_cli(p),
                   same_as(lambda g=genuine: _rotated_by_cli(g), dtype=io.read_image(genuine).dtype))


def _rotated_by_cli(path: Path, yaw: str = "10") -> np.ndarray:
    """The image `spherekit rotate PATH OUT.png --yaw YAW` writes (an error if it exits non-zero)."""
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "out.png"
        code, err = _cli("rotate", path, out, "--yaw", yaw)
        if code:
            raise RuntimeError(f"exit status {code}: {err.strip()}")
        return io.read_image(out)


def stack_cases() -> Iterator[Case]:
    """Finding 15: ERPStack samples what sample_erp samples (NaN included) at huge and non-finite positions."""
    from spherekit.sampling import ERPStack, sample_erp_stack

    maps = torch.from_numpy(_img(np.float64, (2, 3, H, W)))
    specials = [np.nan, np.inf, -np.inf, 1e10, -1e10, 2.0**24 + 2, -(2.0**24) - 2, 2.0**24, 1e6, -0.5, 3.25]
    for label, (xs, ys) in {"x": (specials, [1.0] * len(specials)), "y": ([2.0] * len(specials), specials),
                            "both": (specials, specials[::-1])}.items():
        x = torch.tensor(xs, dtype=torch.float64).expand(2, -1)
        y = torch.tensor(ys, dtype=torch.float64).expand(2, -1)

        def ref(x: Any = x, y: Any = y) -> np.ndarray:  # (N, C, P): sample_erp of every plane at its own points
            return np.stack([sk.sample_erp(maps[n].numpy(), x[n, None].numpy(), y[n, None].numpy(), kernel="numpy")[:, 0]
                             for n in range(2)])
        # the positions (up to 2**24 px) are folded and wrapped in ~8 float64 operations in both paths, each off by
        # eps * 2**24 px at most; the values (in [0, 1]) move by at most 1 per px
        atol = 2 * 8 * np.finfo(np.float64).eps * 2.0**24
        yield Case("ERPStack", f"ERPStack.sample(huge and non-finite {label})",
                   lambda x=x, y=y: ERPStack(maps).sample(x, y), same_as(ref, atol=atol), (x, y))
        plane = torch.ones(len(specials), dtype=torch.long)
        yield Case("ERPStack", f"ERPStack.sample(huge and non-finite {label}, plane=)",
                   lambda x=x, y=y, plane=plane: ERPStack(maps).sample(x[0], y[0], plane=plane),
                   same_as(lambda ref=ref: ref()[1], atol=atol))
        yield Case("ERPStack", f"sample_erp_stack(huge and non-finite {label})",
                   lambda x=x, y=y: sample_erp_stack(maps, x, y), same_as(ref, atol=atol))
    for label, bad in (("0 planes", torch.zeros(0, 3, H, W)), ("0 planes, float64", torch.zeros(0, 1, H, W,
                                                                                              dtype=torch.float64)),
                       ("3-D maps", torch.zeros(3, H, W)), ("integer maps", torch.zeros(1, 3, H, W, dtype=torch.long)),
                       ("numpy maps", np.zeros((1, 3, H, W))), ("H = 0", torch.zeros(1, 3, 0, W))):
        yield Case("ERPStack", f"ERPStack({label})", lambda bad=bad: ERPStack(bad), ERR)
    yield Case("ERPStack", "sample_erp_stack(0 planes)",
               lambda: sample_erp_stack(torch.zeros(0, 1, H, W), torch.zeros(0, 3), torch.zeros(0, 3)), ERR)


def planar_cases() -> Iterator[Case]:
    """Finding 14: planar_on_sphere with bad confidences, low-precision model outputs and empty batches."""
    from spherekit.flow import planar_on_sphere
    from spherekit.projections import Cubemap

    S = 8
    cube = Cubemap(S)
    a = _img(np.float32, (1, 3, 16, 32)) * 255
    g = torch.Generator().manual_seed(5)
    flows = torch.randn(6, 2, S, S, generator=g)
    conf = torch.rand(6, S, S, generator=g)
    for backend in ("numpy", "torch"):
        wrap = (lambda t: t) if backend == "torch" else (lambda t: t.numpy())
        im = torch.from_numpy(a) if backend == "torch" else a
        for label, value in (("negative", -0.5), ("NaN", np.nan), ("inf", np.inf), ("-inf", -np.inf),
                             ("tiny negative", -1e-30)):
            c = conf.clone()
            c[2, 3:5, 3:5] = value
            yield Case("planar on sphere", f"planar_on_sphere({backend}, {label} confidence)",
                       lambda c=c, wrap=wrap, im=im: planar_on_sphere(lambda x, y: (wrap(flows), wrap(c)), im, im,
                                                                      cube), ERR)
        yield Case("planar on sphere", f"planar_on_sphere({backend}, zero confidence somewhere)",
                   lambda wrap=wrap, im=im: planar_on_sphere(lambda x, y: (wrap(flows), wrap(conf * 0)), im, im, cube),
                   lambda out: out[0].shape == (1, 2, 16, 32) and bool(np.isfinite(_np(out[0])).all()))
        empty = im[:0]
        yield Case("planar on sphere", f"planar_on_sphere({backend}, batch of 0)",
                   lambda empty=empty, wrap=wrap: planar_on_sphere(lambda x, y: wrap(flows[:0]), empty, empty, cube),
                   ERR)
        yield Case("planar on sphere", f"planar_on_sphere({backend}, model output of the wrong shape)",
                   lambda wrap=wrap, im=im: planar_on_sphere(lambda x, y: wrap(flows[:, :1]), im, im, cube), ERR)
        yield Case("planar on sphere", f"planar_on_sphere({backend}, confidence of the wrong shape)",
                   lambda wrap=wrap, im=im: planar_on_sphere(lambda x, y: (wrap(flows), wrap(conf[:, :4])), im, im,
                                                             cube), ERR)
    t = torch.from_numpy(a)
    for low in (torch.float16, torch.bfloat16):
        # the same values already raised to float32 by the model: the merge must be the same computation
        for with_conf in (False, True):
            def model(x: Any, y: Any, low: Any = low, float32: bool = False, with_conf: bool = with_conf) -> Any:
                f, c = flows.to(low), conf.to(low)
                f, c = (f.float(), c.float()) if float32 else (f, c)
                return (f, c) if with_conf else f
            ref = planar_on_sphere(lambda x, y, m=model: m(x, y, float32=True), t, t, cube)
            label = f"{str(low).split('.')[-1]} model output" + (" and confidence" if with_conf else "")
            yield Case("planar on sphere", f"planar_on_sphere(torch, {label})",
                       lambda m=model: planar_on_sphere(m, t, t, cube),
                       lambda out, ref=ref: out[0].dtype == torch.float32 and torch.equal(out[0], ref[0])
                       and torch.equal(out[1], ref[1]))
    yield Case("planar on sphere", "planar_on_sphere(numpy, float16 model output)",
               lambda: planar_on_sphere(lambda x, y: flows.numpy().astype(np.float16), a, a, cube)[0],
               same_as(lambda: planar_on_sphere(lambda x, y: flows.numpy().astype(np.float16).astype(np.float32), a, a,
                                                cube)[0], dtype=np.dtype(np.float32)))


def model_option_cases() -> Iterator[Case]:
    """Finding 16: model options out of range are refused at construction."""
    from spherekit.flow import get_model, list_models

    names = [n for n in ("raft", "prior-raft", "gma", "skflow") if n in list_models()]
    for name in names:
        for v in (-0.1, np.nan, 1.0, np.inf, -np.inf, 2, "0.1", True, None, 1j):
            yield Case("model options", f"get_model({name!r}, dropout={v!r})",
                       lambda name=name, v=v: get_model(name, dropout=v), ERR)
        for v in ("yes", 1, None, np.array([True])):
            yield Case("model options", f"get_model({name!r}, mixed_precision={v!r})",
                       lambda name=name, v=v: get_model(name, mixed_precision=v), ERR)
    yield Case("model options", "get_model('raft', dropout=0.25)", lambda: get_model("raft", dropout=0.25).fnet.dropout.p,
               lambda p: p == 0.25)
    yield Case("model options", "get_model('raft', dropout=0)", lambda: get_model("raft", dropout=0).fnet.dropout,
               lambda d: d is None)
    yield Case("model options", "get_model('no-such-model')", lambda: get_model("no-such-model"), ERR)


def checkpoint_cases() -> Iterator[Case]:
    """Finding 11: files that are not checkpoints, and training states with a bad step."""
    from spherekit.flow.training.checkpoint import CheckpointError, load_checkpoint, read_checkpoint
    from spherekit.flow.training.loop import resume_step

    d = Path(tempfile.mkdtemp())
    model = torch.nn.Linear(3, 2)
    good = d / "good.pth"
    torch.save(model.state_dict(), good)
    blob = good.read_bytes()
    files = {"text": b"step,loss\n1,0.5\n", "empty": b"", "garbage": bytes(range(256)) * 8,
             "truncated zip": blob[: len(blob) // 2], "one byte": blob[:1], "a PNG": _encoded(np.zeros((3, 2, 2),
                                                                                                  np.uint8), ".png"),
             "pickled object": _pickled_object(), "a .flo flow": _flow().tobytes()}
    for label, content in files.items():
        p = d / f"{label.replace(' ', '_')}.pth"
        p.write_bytes(content)
        yield Case("checkpoints", f"load_checkpoint({label})", lambda p=p: load_checkpoint(torch.nn.Linear(3, 2), p),
                   (CheckpointError,))
        yield Case("checkpoints", f"read_checkpoint({label})", lambda p=p: read_checkpoint(p), (CheckpointError,))
        yield Case("checkpoints", f"spherekit train --restore-ckpt ({label})",
                   lambda p=p: _cli("train", *_TRAIN_ARGS, "--save-dir", d / f"ck-{p.stem}", "--restore-ckpt", p),
                   _user_error(absent=d / f"ck-{p.stem}"))
    yield Case("checkpoints", "load_checkpoint(intact file)", lambda: load_checkpoint(torch.nn.Linear(3, 2), good).loaded,
               lambda keys: sorted(keys) == ["bias", "weight"])
    yield Case("checkpoints", "load_checkpoint(a missing file)", lambda: load_checkpoint(model, d / "missing.pth"),
               (FileNotFoundError,))
    for label, obj in (("a list", [1, 2]), ("non-tensor entries", {"weight": [1.0]}), ("int keys", {1: torch.zeros(1)}),
                       ("another model's weights", torch.nn.Linear(4, 2).state_dict())):
        p = d / f"{label.replace(' ', '_')}.pth"
        torch.save(obj, p)
        yield Case("checkpoints", f"load_checkpoint({label})", lambda p=p: load_checkpoint(torch.nn.Linear(3, 2), p),
                   ERR + (KeyError,))
    for step in (-5, "abc", 1.5, True, None, 3, 10**6, torch.tensor(1.0), torch.tensor([1, 2]), np.float64(1.0)):
        state = {"model": {}, "optimizer": {}, "scheduler": {}, "scaler": {}, "step": step}
        yield Case("checkpoints", f"resume_step(state at step {step!r}, steps=3)",
                   lambda state=state: resume_step(state, 3), ERR)
        p = d / f"state-{len(list(d.iterdir()))}.pth"
        torch.save(state, p)
        yield Case("checkpoints", f"spherekit train --resume (state at step {step!r})",
                   lambda p=p: _cli("train", *_TRAIN_ARGS, "--steps", "3", "--save-dir", d / f"ck-{p.stem}",
                                    "--resume", p),
                   _user_error(absent=d / f"ck-{p.stem}"))
    for step in (0, 2, np.int64(1), torch.tensor(2)):
        state = {"model": {}, "optimizer": {}, "scheduler": {}, "scaler": {}, "step": step}
        yield Case("checkpoints", f"resume_step(state at step {step!r}, steps=3)",
                   lambda state=state: resume_step(state, 3), lambda s, step=step: s == int(step))
    yield Case("checkpoints", "resume_step(state without 'step')",
               lambda: resume_step({"model": {}, "optimizer": {}}, 3), ERR)


#: the command line of a 1-step training run on synthetic data (the cases stop it in its checks)
_TRAIN_ARGS = ("--dataset", "synthetic", "--size", "64", "--iters", "1", "--batch-size", "1", "--device", "cpu",
               "--steps", "1")


def _pickled_object() -> bytes:
    """A torch.save file of a Python object that `weights_only` refuses (a class outside its allowed globals)."""
    import fractions
    import io as stdio

    buf = stdio.BytesIO()
    torch.save({"weight": fractions.Fraction(1, 3)}, buf)
    return buf.getvalue()


def write_cases() -> Iterator[Case]:
    """Findings 9-10: an interrupted writer leaves the old file; concurrent writers never silently overwrite."""
    from spherekit._files import OutputExistsError, atomic_path, exclusive_outputs

    flow = _flow()
    img = (_img() * 255).astype(np.uint8)
    writers: dict[str, Callable[[Path], Any]] = {
        ".flo": lambda p: io.write_flow(p, flow), ".pfm": lambda p: io.write_flow(p, flow),
        ".npy": lambda p: io.write_flow(p, flow), ".png": lambda p: io.write_image(p, img),
        ".jpg": lambda p: io.write_image(p, img), "kitti .png": lambda p: io.write_kitti_flow(p, flow),
    }
    if torch is not None:
        writers[".pth"] = lambda p: _save_state(p)
    for label, write in writers.items():
        ext = label.split()[-1]
        yield Case("writes", f"{label} writer interrupted (Ctrl-C) mid-write",
                   lambda write=write, ext=ext: _interrupted(write, ext), lambda names, ext=ext: names == ["out" + ext])
        yield Case("writes", f"{label} writer failing mid-write (disk full)",
                   lambda write=write, ext=ext: _interrupted(write, ext, OSError(28, "No space left on device")),
                   lambda names, ext=ext: names == ["out" + ext])
        if ext != ".pth":  # (a run's own state.pth is rewritten at every save: replace=True by design)
            yield Case("writes", f"two exclusive {label} writers at once",
                       lambda write=write, ext=ext: _racing_writers(write, ext), lambda ok: ok is True)
    d = Path(tempfile.mkdtemp())
    (d / "o.png").write_bytes(b"someone else's")

    def exclusive() -> None:
        with exclusive_outputs(), atomic_path(d / "o.png") as tmp:
            tmp.write_bytes(b"mine")
    yield Case("writes", "exclusive write onto an existing file", exclusive, (OutputExistsError,))
    yield Case("writes", "... leaves the existing file", lambda: ((d / "o.png").read_bytes(), sorted(os.listdir(d))),
               lambda res: res == (b"someone else's", ["o.png"]))
    if hasattr(os, "fork"):
        yield Case("writes", "two `spherekit rotate a.png o.png` processes at once", _racing_cli,
                   lambda ok: ok is True)


def _save_state(path: Path) -> None:
    from spherekit._files import atomic_path

    with atomic_path(path, replace=True) as tmp:
        torch.save({"step": 1, "model": torch.nn.Linear(40, 40).state_dict()}, tmp)


def _interrupted(write: Callable[[Path], Any], ext: str, error: BaseException | None = None) -> list[str]:
    """The folder after `write(out<ext>)` is interrupted at its first `write` call (over an old `out<ext>`).

    The old file must stay as it was: the result is the folder's listing, `None` if the old file changed.
    """
    import builtins

    with tempfile.TemporaryDirectory() as d:
        target = Path(d) / f"out{ext}"
        target.write_bytes(b"the old file")
        real_open = builtins.open
        exc = error if error is not None else KeyboardInterrupt()

        class Cut:
            def __init__(self, f: Any) -> None:
                self.f = f

            def write(self, data: Any) -> Any:
                self.f.write(bytes(memoryview(data))[:10])
                raise exc

            def __getattr__(self, name: str) -> Any:
                return getattr(self.f, name)

            def __enter__(self) -> Any:
                return self

            def __exit__(self, *a: Any) -> None:
                self.f.close()

        def cut_open(file: Any, mode: str = "r", *args: Any, **kwargs: Any) -> Any:
            f = real_open(file, mode, *args, **kwargs)
            return Cut(f) if ("w" in mode or "+" in mode) and str(file).startswith(d) else f

        patched = [(builtins, "open", real_open)]
        try:
            from PIL import Image

            real_save = Image.Image.save

            def cut_save(self: Any, fp: Any, *args: Any, **kwargs: Any) -> None:
                with real_open(fp, "wb") as f:
                    f.write(b"\x89PNG half")
                raise exc
            Image.Image.save = cut_save  # type: ignore[method-assign]
            patched.append((Image.Image, "save", real_save))
        except ImportError:
            pass
        if torch is not None:
            real_torch_save = torch.save

            def cut_torch_save(obj: Any, f: Any, *args: Any, **kwargs: Any) -> None:
                real_torch_save(obj, f, *args, **kwargs)
                with real_open(f, "r+b") as fh:
                    fh.truncate(100)
                raise exc
            torch.save = cut_torch_save
            patched.append((torch, "save", real_torch_save))
        builtins.open = cut_open
        try:
            write(target)
        except BaseException as got:  # noqa: BLE001 - the interrupt this case raised, and only that one
            if got is not exc:
                raise
        else:
            raise RuntimeError("the writer was not interrupted (it wrote without `open`?)")
        finally:
            for owner, name, real in patched:
                setattr(owner, name, real)
        if target.read_bytes() != b"the old file":
            return None  # type: ignore[return-value]
        return sorted(os.listdir(d))


def _racing_writers(write: Callable[[Path], Any], ext: str) -> bool:
    """Two threads write the same new file exclusively, released together: one wins, one gets OutputExistsError.

    True when exactly that happened and the file is the winner's, whole.
    """
    from spherekit._files import OutputExistsError, exclusive_outputs

    with tempfile.TemporaryDirectory() as d:
        target = Path(d) / f"out{ext}"
        barrier = threading.Barrier(2)
        results: list[Any] = [None, None]

        def one(i: int) -> None:
            with exclusive_outputs():
                barrier.wait()
                try:
                    write(target)
                    results[i] = "wrote"
                except OutputExistsError as exc:
                    results[i] = exc
        _in_threads_indexed(one, 2)
        wrote = [r for r in results if r == "wrote"]
        lost = [r for r in results if isinstance(r, OutputExistsError)]
        if len(wrote) != 1 or len(lost) != 1:
            return False
        with tempfile.TemporaryDirectory() as d2:
            alone = Path(d2) / f"out{ext}"
            write(alone)
            return sorted(os.listdir(d)) == [target.name] and target.read_bytes() == alone.read_bytes()


def _in_threads_indexed(fn: Callable[[int], Any], n: int) -> None:
    ts = [threading.Thread(target=fn, args=(i,)) for i in range(n)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()


def _racing_cli() -> bool:
    """Two `spherekit rotate a.png o.png` processes (other yaws) at once.

    True when one exits 0, the other exits 2 with one line, and o.png is the winner's result, whole.
    """
    with tempfile.TemporaryDirectory() as d:
        src, dst = Path(d) / "a.png", Path(d) / "o.png"
        io.write_image(src, (_img() * 255).astype(np.uint8))
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), *sys.path]))
        yaws = ("10", "200")
        procs = [subprocess.Popen([sys.executable, "-m", "spherekit", "rotate", str(src), str(dst), "--yaw", yaw],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
                 for yaw in yaws]
        results = [(p.wait(timeout=300), p.stderr.read() if p.stderr else "") for p in procs]
        codes = [c for c, _ in results]
        if sorted(codes) != [0, 2]:
            raise RuntimeError(f"exit statuses {codes}: {[e for _, e in results]}")
        loser_err = results[codes.index(2)][1]
        ref = _rotated_by_cli(src, yaws[codes.index(0)])
        return len(loser_err.strip().splitlines()) == 1 and np.array_equal(io.read_image(dst), ref)


CATEGORIES = {
    "dtypes": dtype_cases, "shapes": shape_cases, "empty inputs": empty_cases, "non-finite": nonfinite_cases,
    "options": option_cases, "rotations": rotation_cases, "files": file_cases, "faults": fault_cases,
    "layouts": layout_cases, "byte order": byte_order_cases, "image files": image_file_cases, "writes": write_cases,
}
if torch is not None:
    CATEGORIES.update({"ERPStack": stack_cases, "planar on sphere": planar_cases, "model options": model_option_cases,
                       "checkpoints": checkpoint_cases})


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-v", "--verbose", action="store_true", help="list every case and its outcome")
    p.add_argument("--category", choices=list(CATEGORIES), action="append", help="run only these categories")
    args = p.parse_args(argv)
    rows, problems = [], []
    for category in args.category or list(CATEGORIES):
        counts = dict.fromkeys(OUTCOMES, 0)
        for case in CATEGORIES[category]():
            outcome, detail = run(case)
            counts[outcome] += 1
            if args.verbose or outcome in ("silently wrong", "crash"):
                problems.append(f"  [{outcome}] {category}: {case.name}" + (f" — {detail}" if detail else ""))
        rows.append((category, sum(counts.values()), *counts.values()))
        print(f"{category}: {rows[-1][1:]}", file=sys.stderr, flush=True)  # (progress: the run is long)
    head = ("category", "tried", *OUTCOMES)
    widths = [max(len(str(r[i])) for r in [head, *rows]) for i in range(len(head))]
    total = ("total", *(sum(r[i] for r in rows) for i in range(1, len(head))))
    for r in [head, *rows, total]:
        cells = enumerate(zip(r, widths, strict=True))
        print("  ".join(str(v).ljust(w) if i == 0 else str(v).rjust(w) for i, (v, w) in cells))
    if problems:
        print("\n" + "\n".join(problems))
    return 1 if total[4] or total[5] else 0


if __name__ == "__main__":
    sys.exit(main())
