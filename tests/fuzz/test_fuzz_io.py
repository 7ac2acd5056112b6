"""Fuzz: flow files written from arbitrary arrays read back exactly; arbitrary bytes read as a clean error."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from spherekit.io import FLOW_EXTENSIONS, FlowFileError, read_flow, write_flow

from .arrays import arrays, mostly
from .contract import as_numpy, call, kind, shape

SHAPES = mostly([(2, 3, 4), (2, 1, 1), (2, 5, 2)], [(3, 4, 4), (2, 0, 3), (1, 2, 3, 4), (2,)])


@given(arrays(SHAPES, scale=100.0), st.sampled_from(FLOW_EXTENSIONS))
def test_write_then_read(flow, ext):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"f{ext}"
        _, err = call(write_flow, path, flow)
        if kind(flow) not in "iuf" or len(shape(flow)) != 3 or shape(flow)[0] != 2 or 0 in shape(flow):
            assert err is not None
        if err is not None:
            assert not path.exists() or ext == ".png"
            return
        back, err = call(read_flow, path)
        assert err is None and back.shape == shape(flow) and back.dtype == np.float32
    want = as_numpy(flow).astype(np.float32)
    if ext == ".png":  # KITTI: 1/64 px, non-finite pixels invalid (NaN)
        fin = np.isfinite(want).all(axis=0)
        np.testing.assert_array_equal(np.isnan(back).any(axis=0), ~fin)
        np.testing.assert_allclose(back[:, fin], want[:, fin], atol=1 / 128 + 1e-6)
    else:
        np.testing.assert_array_equal(back, want)


MAGICS = [b"", b"PIEH", b"PF\n", b"\x93NUMPY", b"\x89PNG\r\n\x1a\n", b"PK\x03\x04"]


@given(st.binary(max_size=200), st.sampled_from(FLOW_EXTENSIONS), st.sampled_from(MAGICS))
def test_arbitrary_bytes_are_a_clean_error(data, ext, magic):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"f{ext}"
        path.write_bytes(magic + data)
        res, err = call(read_flow, path)
    if err is not None:
        assert isinstance(err, FlowFileError)
    else:
        assert res.ndim == 3 and res.shape[0] == 2 and res.dtype == np.float32
