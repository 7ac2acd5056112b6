"""`SamplingGrid`: precomputed source positions, applied to any number of images.

A grid holds, for every output pixel, the continuous source pixel position
`(x, y)` it reads (the pixel-centre rule of [Pixels, angles, rays][pixels-angles-rays]), already
canonicalised for the source's boundary: for ERP sources (`boundary="sphere"`)
positions beyond a pole are reflected across it (`y → −1 − y` or
`2H − 1 − y` with `x → x + W/2`) and columns are wrapped into `[0, W)`.
Two float arrays are all it stores (8 bytes per output pixel in float32); the
kernels derive neighbours and weights on the fly.

Kernels (`kernel=` argument; `"auto"` picks the fastest correct one):

* `"numba"` — compiled, multi-threaded, for numpy arrays and CPU tensors that
  need no gradient (numba, a core dependency, imported on first use);
* `"numpy"` — the reference implementation, always available;
* `"torch"` — `grid_sample` on a sphere-padded image, differentiable with
  respect to the image and the positions, any device.

All three implement the same rules (see `spherekit._rules`) and
agree to float rounding, non-finite values included: a position that is NaN,
infinite or beyond `±MAX_POSITION` px samples NaN (the grid marks it once, at
construction; integer images raise `ValueError` there), and NaN pixel values
propagate to every output that reads them.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, cast

import numpy as np

from .._array import (
    REAL,
    ImageLayout,
    array_namespace,
    as_float,
    check_array,
    check_choice,
    check_image,
    check_positions,
    check_size,
    dtype_kind,
    image_layout,
    is_torch,
    native,
)
from .._compiled import kernels, warn_numpy_fallback
from .._rules import MAX_POSITION, check_boundary, check_mode
from ..errors import InputError, InputTypeError
from ..typing import Array, Boundary, ChannelAxis, DType, Kernel, Mode, RotationLike
from . import _numpy
from .stack import canonical_positions


def _kernels():
    """The compiled kernel module (imported on first use), or None without numba."""
    return kernels("spherekit.sampling._numba")


__all__ = ["GridSampler", "SamplingGrid", "sample_erp", "has_numba", "KERNELS"]

KERNELS = ("auto", "numba", "numpy", "torch")


def has_numba() -> bool:
    """True when the compiled kernel is available (numba is installed; it is a core dependency).

    Returns:
        Whether the compiled (numba) kernels load; the numpy reference kernels run otherwise.
    """
    return _kernels() is not None


class GridSampler(ABC):
    """What every sampling grid offers: `SamplingGrid` and `spherekit.projections.TiledSamplingGrid`.

    A grid reads images of size `src_size` at fixed source positions and returns images of
    size `out_size`; calling it handles the image layout (`channel_axis`) and `out=`, and
    `apply` samples a channels-first image. Subclasses implement `apply`, `out_size`,
    `batch_shape`, `nbytes`, `prepare` and the position arrays `x`, `y`.
    """

    src_size: tuple[int, int]
    """`(H, W)` of the images this grid reads"""
    boundary: str
    """how positions outside the source behave (`"sphere"`, `"planar"`, or `"tiles"` for tiled layouts)"""
    x: Any
    """source column positions `(*gbatch, Ho, Wo)`"""
    y: Any
    """source row positions `(*gbatch, Ho, Wo)`"""

    @property
    @abstractmethod
    def out_size(self) -> tuple[int, int]:
        """`(Ho, Wo)` of the images this grid produces."""

    @property
    @abstractmethod
    def batch_shape(self) -> tuple[int, ...]:
        """Leading batch dimensions of the grid (`()` for a single grid)."""

    @property
    @abstractmethod
    def nbytes(self) -> int:
        """Memory held by the positions, in bytes."""

    @abstractmethod
    def prepare(self, mode: Mode = "bilinear") -> GridSampler:
        """Precompute the compiled kernel's plan for `mode` now; returns the grid itself."""

    @abstractmethod
    def apply(self, image: Array, mode: Mode = "bilinear", *, kernel: Kernel = "auto", out: Any = None,
              layout: ImageLayout | None = None) -> Any:
        """`__call__` for a channels-first `image (*batch, C, H, W)` and `out`, without a layout conversion."""

    def __call__(self, image: Array, mode: Mode = "bilinear", *, kernel: Kernel = "auto", out: Any = None,
                 channel_axis: ChannelAxis = -3) -> Any:
        """Sample `image (*batch, C, H, W)` → `(*batch', C, Ho, Wo)` (or the same in the layout `channel_axis` names).

        Args:
            image: numpy array or torch tensor, floating or integer.
            mode: `"nearest"`, `"bilinear"` or `"bicubic"`.
            kernel: `"auto"`, `"numba"`, `"numpy"` or `"torch"` (see module docs).
            out: optional destination of the result's shape (in the `channel_axis` layout), dtype and
                array type (and device); it is filled and returned. Reusing one buffer across calls saves
                the allocation and first-touch page faults of a new output (up to ~10% of a large batched
                rotation). Not with autograd.
            channel_axis: `-3` (default) for `(..., C, H, W)` images, `-1` for channels-last
                `(..., H, W, C)` (read in place, as fast), `None` for single-channel `(..., H, W)`;
                results and `out` follow the same layout ([Image layout][image-layout]).

        Examples:
            >>> import numpy as np, spherekit as sk
            >>> grid = sk.SamplingGrid.from_rotation(sk.R_ORTHO, 16, 32)
            >>> img = np.ones((3, 16, 32), dtype=np.float32); buf = np.empty_like(img)
            >>> grid(img, out=buf) is buf, float(buf.min())
            (True, 1.0)
            >>> grid(np.ones((16, 32, 3)), channel_axis=-1).shape
            (16, 32, 3)
        """
        img, layout = image_layout(image, channel_axis, size=self.src_size, size_of="for this grid")
        return layout.restore(self.apply(img, mode, kernel=kernel, out=layout.out_view(out), layout=layout), out)


class SamplingGrid(GridSampler):
    """Source positions for an output grid, reusable across images.

    Args:
        x: source column positions, shape `(*gbatch, Ho, Wo)` (numpy or torch).
        y: source row positions, same shape and array type as `x`.
        src_size: `(H, W)` of the images this grid reads.
        boundary: `"sphere"` for ERP sources (seam wrap, pole reflection) or
            `"planar"` for flat images (edge clamp within half a pixel, zero beyond).

    Applying a grid to an image `(*batch, C, H, W)` gives
    `(*broadcast(batch, gbatch), C, Ho, Wo)` of the image's array type, device
    and dtype (integer images are rounded, not truncated; non-native numpy byte
    order gives native order; float16/bfloat16 are computed in float32).
    `channel_axis=-1` reads and returns channels-last `(..., H, W, C)` images
    (in place, no transpose) and `channel_axis=None` single-channel `(..., H, W)`
    ones. A numpy result is laid out in memory like the image's planes: a
    channels-last array seen as `(..., C, H, W)` (`np.moveaxis(img, -1, -3)`)
    gives a result of the same kind.

    Positions that are NaN, infinite or beyond `±MAX_POSITION` (2**24) px in
    either coordinate are stored as NaN and sample NaN in every mode and kernel;
    an integer image cannot hold NaN, so sampling one with such a grid raises
    `ValueError`. Empty positions (`Ho` or `Wo` = 0) give empty results.

    Examples:
        >>> import numpy as np, spherekit as sk
        >>> grid = sk.SamplingGrid.from_rotation(sk.R_ORTHO, 32, 64)
        >>> frames = np.random.default_rng(0).random((5, 3, 32, 64), dtype=np.float32)
        >>> grid(frames).shape
        (5, 3, 32, 64)
    """

    #: whether some positions are NaN (they sample NaN): False, True, or None (not looked at yet)
    _invalid: bool | None = None

    def __init__(
        self, x: Array, y: Array, src_size: tuple[int, int], *, boundary: Boundary = "sphere", _canonical: bool = False
    ) -> None:
        check_positions(x, y, min_ndim=2)
        if not (isinstance(src_size, (tuple, list)) and len(src_size) == 2):
            raise InputTypeError(f"src_size must be a pair (H, W), got {src_size!r}")
        H, W = check_size(*src_size, names=("src_size[0]", "src_size[1]"))
        self._boundary = check_boundary(boundary)
        self.boundary = boundary
        self.src_size = (H, W)
        x = as_float(x)
        y = as_float(y, x.dtype)
        if _canonical:  # built from a rotation: finite and canonical by construction
            self._invalid = False
        else:
            x, y, self._invalid = _mark_invalid(x, y)
            if self._boundary == 0:
                x, y = canonical_positions(x, y, H, W)
        if not is_torch(x):
            x, y = np.ascontiguousarray(x), np.ascontiguousarray(y)
        self.x, self.y = x, y
        self._copies: dict[Any, Any] = {}

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_rotation(
        cls,
        R: RotationLike,
        H: int,
        W: int,
        *,
        out_size: tuple[int, int] | None = None,
        dtype: DType = None,
        like: Array = None,
    ) -> SamplingGrid:
        """The grid of the ERP view rotated by `R`: output ray `d` reads the source at `R·d`.

        Args:
            R: rotation `(3, 3)` or batched `(*B, 3, 3)` (numpy, torch or nested lists).
            H: source ERP height.
            W: source ERP width.
            out_size: `(Ho, Wo)` of the output view (default `(H, W)`).
            dtype: float dtype of the positions (default: `R`'s float dtype for
                tensors, float32 for numpy; use float64 for float64 images).
            like: build in this array's namespace and device (e.g. the image).

        The positions are built separably (`O(Ho + Wo)` trigonometry for the
        output rays, no per-pixel matrices) in row blocks, so that peak extra memory
        stays a fraction of the grid's own size.
        """
        from ..rotations import check_rotation, rotation_like
        from ._build import rotated_positions

        H, W = check_size(H, W)
        Ho, Wo = (H, W) if out_size is None else check_size(*_pair(out_size, "out_size"),
                                                             names=("out_size[0]", "out_size[1]"))
        R = check_rotation(R) if like is None else rotation_like(R, like)
        xp = array_namespace(R)
        if dtype is None:
            dtype = R.dtype if is_torch(R) else np.float32
        x, y = rotated_positions(xp.astype(R, dtype), H, W, Ho, Wo)
        return cls(x, y, (H, W), boundary="sphere", _canonical=True)

    # ------------------------------------------------------------------ properties
    @property
    def out_size(self) -> tuple[int, int]:
        """`(Ho, Wo)` of the sampled output."""
        return int(self.x.shape[-2]), int(self.x.shape[-1])

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Leading batch dimensions of the grid (`()` for a single grid)."""
        return tuple(self.x.shape[:-2])

    @property
    def nbytes(self) -> int:
        """Memory held by the positions, in bytes."""
        n = int(np.prod(self.x.shape)) * (self.x.element_size() if is_torch(self.x) else self.x.itemsize)
        return 2 * n

    def __repr__(self) -> str:
        return (f"SamplingGrid(src_size={self.src_size}, out_size={self.out_size}, batch_shape={self.batch_shape}, "
                f"boundary={self.boundary!r}, dtype={self.x.dtype})")

    # ------------------------------------------------------------------ sampling
    def prepare(self, mode: Mode = "bilinear") -> SamplingGrid:
        """Precompute the compiled kernel's plan for `mode` now (it is otherwise built on first use).

        Returns the grid itself, so `grid = SamplingGrid.from_rotation(R, H, W).prepare()` works.
        """
        code = check_mode(mode)
        n = self.x.numel() if is_torch(self.x) else self.x.size
        if n and _kernels() is not None:
            self._plan(code)
        return self

    def _has_invalid(self) -> bool:
        """True when some positions are NaN (sample NaN); looked at once (a host sync for device tensors)."""
        if self._invalid is None:
            xp = array_namespace(self.x)
            self._invalid = bool(xp.any(xp.isnan(self.x)))
        return self._invalid

    def apply(self, image: Array, mode: Mode = "bilinear", *, kernel: Kernel = "auto", out: Any = None,
              layout: ImageLayout | None = None) -> Any:
        """`__call__` for a channels-first `image (*batch, C, H, W)` and `out`, without a layout conversion.

        `layout` (the caller's `ImageLayout`, default channels first) only words the shapes in
        error messages the way the caller wrote them.
        """
        layout = ImageLayout() if layout is None else layout
        check_image(image)
        code = check_mode(mode)
        H, W = image.shape[-2:]
        if (H, W) != self.src_size:
            raise InputError(f"image must have size (H, W) = {self.src_size} for this grid, got shape {tuple(image.shape)}")
        batch = tuple(image.shape[:-3])
        try:
            bshape = tuple(np.broadcast_shapes(batch, self.batch_shape))
        except ValueError:
            raise InputError(f"image batch shape {batch} does not broadcast with the grid's batch shape "
                             f"{self.batch_shape}") from None
        kernel = self._pick_kernel(image, kernel)
        shape = bshape + tuple(image.shape[-3:-2]) + self.out_size
        if out is not None:
            self._check_out(out, image, shape, layout)
        if dtype_kind(image) in "iu" and self._invalid is not False and self._has_invalid():
            raise InputError(f"image has the integer dtype {image.dtype}, which cannot hold the NaN that this grid's "
                             f"non-finite or out-of-range positions (|x| or |y| > {MAX_POSITION:.0f} px) sample: "
                             "sample a floating image, or replace those positions")
        if 0 in shape:
            return out if out is not None else _empty(image, shape)
        if kernel != "torch" and is_torch(image) and image.dtype.is_floating_point and image.dtype.itemsize < 4:
            # float16 / bfloat16 tensors: computed in float32, returned in their dtype
            res = self.apply(image.float(), mode, kernel=kernel).to(image.dtype)
            return res if out is None else out.copy_(res)
        if kernel == "torch":
            res = self._apply_torch(image, code, bshape)
            if out is None:
                return res
            out.copy_(res)
            return out
        return self._apply_planes(image, code, bshape, kernel, out)

    def _check_out(self, out: Any, image: Any, shape: tuple[int, ...], layout: ImageLayout) -> None:
        check_array(out, "out", kinds=REAL)
        if is_torch(out) != is_torch(image):
            raise InputTypeError(f"out must be a {'torch tensor' if is_torch(image) else 'numpy array'} like the image, "
                            f"got {type(out).__name__}")
        if tuple(out.shape) != shape:
            raise InputError(f"out must have shape {layout.shape(shape)}, got {layout.shape(tuple(out.shape))}")
        dtype = image.dtype if is_torch(image) else image.dtype.newbyteorder("=")
        if out.dtype != dtype:
            raise InputTypeError(f"out must have the image's dtype {dtype}, got {out.dtype}")
        if not is_torch(out) and not out.flags.writeable:
            raise InputError("out must be writable, got a read-only array")
        if is_torch(out):
            if out.device != image.device:
                raise InputError(f"out must be on the image's device {image.device}, got {out.device}")
            if _needs_grad(image, self.x) or out.requires_grad:
                raise InputError("out= is not supported with autograd (image, positions or out require grad)")

    def _pick_kernel(self, image: Any, kernel: Kernel) -> Kernel:
        check_choice(kernel, "kernel", KERNELS)
        torch_img = is_torch(image)
        if kernel == "numba" and _kernels() is None:
            raise ImportError("kernel='numba' needs numba: pip install numba")
        if kernel == "torch" and not torch_img:
            raise InputError("kernel='torch' needs a torch tensor image")
        if kernel != "auto":
            if kernel in ("numba", "numpy") and torch_img and (image.device.type != "cpu" or _needs_grad(image, self.x)):
                raise InputError(f"kernel={kernel!r} needs a CPU image and positions without autograd")
            return kernel
        if torch_img:
            if image.device.type != "cpu" or _needs_grad(image, self.x) or _kernels() is None:
                return "torch"
            return "numba"
        if _kernels() is not None:
            return "numba"
        warn_numpy_fallback()
        return "numpy"

    def _positions(self, key: Any, convert: Any) -> tuple[Any, Any]:
        if key not in self._copies:
            self._copies[key] = (convert(self.x), convert(self.y))
        return self._copies[key]

    def _numpy_positions(self) -> tuple[np.ndarray, np.ndarray]:
        if not is_torch(self.x):
            return self.x, self.y
        return self._positions("numpy", lambda a: np.ascontiguousarray(a.detach().cpu().numpy()))

    def _torch_positions(self, image: Any) -> tuple[Any, Any]:
        import torch

        if is_torch(self.x):
            if self.x.device == image.device:
                return self.x, self.y
            return self._positions(("torch", str(image.device)), lambda a: a.to(image.device))
        return self._positions(("torch", str(image.device)), lambda a: torch.from_numpy(a).to(image.device))

    def _plan(self, code: int, fixed: bool = False) -> Any:
        """The numba kernel's fast-path plan for `mode` (computed once per mode, then cached).

        `fixed`: with fixed-point weights, for integer images (`_numba.uses_fixed_point`).
        """
        if fixed:
            key = ("plan-fixed", code)
            if key not in self._copies:
                to_fixed = _kernels().fixed_weights
                self._copies[key] = [(b, to_fixed(fx), to_fixed(fy), slow, fast)
                                     for b, fx, fy, slow, fast in self._plan(code)]
            return self._copies[key]
        key = ("plan", code)
        if key not in self._copies:
            xs, ys = self._numpy_positions()
            H, W = self.src_size
            Ho, Wo = self.out_size
            xs2, ys2 = xs.reshape(-1, Ho, Wo), ys.reshape(-1, Ho, Wo)
            plans = [_plan_in_blocks(_kernels().plan, xs2[k], ys2[k], code, H, W) for k in range(xs2.shape[0])]
            self._copies[key] = [tuple(np.ascontiguousarray(a) for a in p) for p in plans]
        return self._copies[key]

    def _apply_planes(self, image: Any, code: int, bshape: tuple[int, ...], kernel: str, dest: Any = None) -> Any:
        if kernel == "numba":
            _numba = _kernels()
            flat_index = {idx: k for k, idx in enumerate(np.ndindex(*self.batch_shape))}

            def fn(src, xs, ys, code, boundary, out, gidx=()):
                plans = self._plan(code, _numba.uses_fixed_point(src.dtype, code))
                return _numba.sample(src, xs, ys, code, boundary, out, plans[flat_index[gidx]])
        else:
            check_nan = self._invalid is not False and self._has_invalid()

            def fn(src, xs, ys, code, boundary, out, gidx=()):
                return _numpy.sample(src, xs, ys, code, boundary, out, check_nan)
        torch_img = is_torch(image)
        img = image.detach().numpy() if torch_img else native(image)
        out_dtype = img.dtype
        work = img
        if img.dtype.kind == "f" and img.dtype.itemsize < 4:
            work = img.astype(np.float32)
        elif img.dtype.kind == "b":
            work = img.astype(np.uint8)
        xs, ys = self._numpy_positions()
        C, H, W = img.shape[-3:]
        Ho, Wo = self.out_size
        res_dtype = work.dtype if work.dtype.kind == "f" else out_dtype
        dest_np = None if dest is None else (dest.numpy() if torch_img else dest)
        out: Any
        if (dest_np is not None and dest_np.dtype == res_dtype and _stacked(dest_np[(0,) * len(bshape)], Ho, Wo)
                is not None and not np.may_share_memory(dest_np, img)):
            out = dest_np  # written in place (channels-last views of a buffer too)
        else:
            out = _new_output(img, bshape + (C, Ho, Wo), res_dtype)
        gb = self.batch_shape
        planes = _stacked(work, H, W) if all(g == 1 for g in gb) else None
        out_planes = _stacked(out, Ho, Wo) if planes is not None else None
        if planes is not None and out_planes is not None and planes.shape[0] == int(np.prod(bshape, dtype=np.int64)) * C:
            # one grid for every image, and the images' planes are one strided stack: a single kernel call
            fn(planes, xs.reshape(Ho, Wo), ys.reshape(Ho, Wo), code, self._boundary, out_planes, (0,) * len(gb))
        else:  # per image: grid batches, broadcasting, and layouts that are no single stack
            nb = len(bshape)
            work_b = work.reshape((1,) * (nb - (work.ndim - 3)) + work.shape)
            xs_b = xs.reshape((1,) * (nb - len(gb)) + xs.shape)
            ys_b = ys.reshape((1,) * (nb - len(gb)) + ys.shape)
            wshape: tuple[int, ...] = tuple(work_b.shape[:nb])
            gshape: tuple[int, ...] = tuple(xs_b.shape[:nb])
            for idx in np.ndindex(*bshape):
                ii = tuple(i if s > 1 else 0 for i, s in zip(idx, wshape, strict=False))
                gi = tuple(i if s > 1 else 0 for i, s in zip(idx, gshape, strict=False))
                gidx = gi[nb - len(gb):]
                fn(_planes(work_b[ii], H, W), xs_b[gi], ys_b[gi], code, self._boundary, out[idx], gidx)
        if dest is not None:
            if out is not dest_np:
                cast(Any, dest_np)[...] = out  # float16 images, non-contiguous or overlapping destinations
            return dest
        if out.dtype != out_dtype:
            out = out.astype(out_dtype)
        if torch_img:
            import torch

            return torch.from_numpy(out)
        return out

    def _apply_torch(self, image: Any, code: int, bshape: tuple[int, ...]) -> Any:
        import torch

        from . import _torch

        xs, ys = self._torch_positions(image)
        C, H, W = image.shape[-3:]
        Ho, Wo = self.out_size
        in_dtype = image.dtype
        work = image if image.dtype in (torch.float32, torch.float64) else image.to(torch.float32)
        if work.dtype != xs.dtype:
            xs, ys = xs.to(work.dtype), ys.to(work.dtype)
        gb = self.batch_shape
        check_nan = self._invalid is not False
        if all(g == 1 for g in gb):
            img = work.reshape(1, -1, H, W)
            out = _torch.sample(img, xs.reshape(1, Ho, Wo), ys.reshape(1, Ho, Wo), code, self._boundary, check_nan)
            out = out.reshape(*image.shape[:-3], C, Ho, Wo)
            if tuple(out.shape[:-3]) != bshape:
                out = out.expand(*bshape, C, Ho, Wo)
        else:
            img = work.expand(*bshape, C, H, W).reshape(-1, C, H, W)
            xs_b = xs.expand(*bshape, Ho, Wo).reshape(-1, Ho, Wo)
            ys_b = ys.expand(*bshape, Ho, Wo).reshape(-1, Ho, Wo)
            out = _torch.sample(img, xs_b, ys_b, code, self._boundary, check_nan).reshape(*bshape, C, Ho, Wo)
        if in_dtype.is_floating_point:
            return out.to(in_dtype)
        if in_dtype == torch.bool:
            return out > 0.5
        info = torch.iinfo(in_dtype)
        return torch.floor(out + 0.5).clamp_(info.min, info.max).to(in_dtype)


def _plan_in_blocks(plan: Any, xs: np.ndarray, ys: np.ndarray, code: int, H: int, W: int) -> tuple[np.ndarray, ...]:
    """`plan(xs, ys, code, H, W)` computed over cache-sized row blocks on a few threads (the same arrays)."""
    from .._blocks import run_row_blocks

    Ho, Wo = xs.shape
    base = np.empty((Ho, Wo), _kernels().index_dtype(H, W))
    frac = [np.empty((Ho, Wo), xs.dtype) for _ in range(2)] if code else None
    rest: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def block(r0: int, r1: int) -> None:
        b, fx, fy, slow, fast = plan(xs[r0:r1], ys[r0:r1], code, H, W)
        base[r0:r1] = b
        if frac is not None:
            frac[0][r0:r1], frac[1][r0:r1] = fx, fy
        rest[r0] = (slow + r0 * Wo, fast, fx)

    run_row_blocks(block, Ho, Wo)
    first = rest[min(rest)]
    slow = np.concatenate([rest[r][0] for r in sorted(rest)])
    fx, fy = (first[2], first[2]) if frac is None else frac
    return base, fx, fy, slow, first[1]


def _needs_grad(image: Any, x: Any) -> bool:
    return bool(getattr(image, "requires_grad", False) or getattr(x, "requires_grad", False))


def _pair(v: Any, name: str) -> tuple[Any, Any]:
    if not (isinstance(v, (tuple, list)) and len(v) == 2):
        raise InputTypeError(f"{name} must be a pair (H, W), got {v!r}")
    return v[0], v[1]


def _empty(image: Any, shape: tuple[int, ...]) -> Any:
    """The empty result of sampling `image`: `shape` (one dimension 0), its array type, dtype and device."""
    if is_torch(image):
        import torch

        return torch.empty(shape, dtype=image.dtype, device=image.device)
    return np.empty(shape, dtype=image.dtype.newbyteorder("="))


def _mark_invalid(x: Any, y: Any) -> tuple[Any, Any, bool | None]:
    """`(x, y, invalid)`: NaN in both where either coordinate is non-finite or beyond `±MAX_POSITION`.

    numpy: four reductions find out whether there is anything to mark (`invalid` is
    then exact); torch: marked elementwise without a host synchronisation (`invalid` None).
    """
    lim = MAX_POSITION
    if is_torch(x):
        import torch

        bad = ~((x.abs() <= lim) & (y.abs() <= lim))
        nan = torch.full((), float("nan"), dtype=x.dtype, device=x.device)
        return torch.where(bad, nan, x), torch.where(bad, nan, y), None
    if x.size == 0 or (x.max() <= lim and x.min() >= -lim and y.max() <= lim and y.min() >= -lim):
        return x, y, False  # (a NaN makes max/min NaN: the comparison fails)
    bad = ~((np.abs(x) <= lim) & (np.abs(y) <= lim))
    return np.where(bad, np.nan, x).astype(x.dtype), np.where(bad, np.nan, y).astype(x.dtype), True


def sample_erp(image: Array, x: Array, y: Array, mode: Mode = "bilinear", *, kernel: Kernel = "auto",
               channel_axis: ChannelAxis = -3) -> Any:
    """Sample an ERP image at continuous pixel positions, seamless and pole-aware.

    Args:
        image: `(*batch, C, H, W)` numpy array or torch tensor (`(*batch, H, W, C)` with
            `channel_axis=-1`, `(*batch, H, W)` with `channel_axis=None`).
        x: source columns `(*gbatch, Ho, Wo)`, any real values (wrapped with period `W`).
        y: source rows, same shape; rows beyond a pole continue on the other side of it.
        mode: `"nearest"`, `"bilinear"` or `"bicubic"`.
        kernel: see `SamplingGrid`.
        channel_axis: the layout of `image` and of the result: `-3` (default), `-1` or `None`
            ([Image layout][image-layout]).

    Returns:
        `(*broadcast(batch, gbatch), C, Ho, Wo)` (or the `channel_axis` layout), differentiable in
        torch with respect to `image`, `x` and `y`.

    Examples:
        >>> import numpy as np
        >>> img = np.arange(8.0).reshape(1, 1, 8)          # one row, columns 0..7
        >>> sample_erp(img, np.array([[7.5]]), np.array([[0.0]])).item()   # across the seam
        3.5
        >>> sample_erp(img[0], np.array([[7.5]]), np.array([[0.0]]), channel_axis=None).shape
        (1, 1)
    """
    img, layout = image_layout(image, channel_axis)
    grid = SamplingGrid(x, y, tuple(img.shape[-2:]), boundary="sphere")
    return layout.restore(grid.apply(img, mode, kernel=kernel, layout=layout))


def _stacked(work: np.ndarray, H: int, W: int) -> np.ndarray | None:
    """`work (..., C, H, W)` as planes `(N, H, W)` whose pixels flatten to `(N, H·W)`, without a copy; else None.

    Contiguous images qualify, and so do channels-last images seen as `(C, H, W)`
    (`np.moveaxis(img_hwc, -1, -3)`): the kernels index planes by strides, and for
    channels-last data a neighbour's channels share a cache line (a 3-channel
    rotation measured ~30% faster than from planar data).
    """
    if work.ndim == 3:
        planes = work
    else:
        try:
            planes = np.reshape(work, (-1, H, W), copy=False)  # numpy >= 2.1: raises instead of copying
        except TypeError:  # pragma: no cover - older numpy
            planes = work.reshape(-1, H, W)
            if not np.may_share_memory(planes, work):
                return None
        except ValueError:
            return None
    st = planes.strides
    return planes if st[1] == W * st[2] and st[2] > 0 and (planes.shape[0] == 1 or st[0] > 0) else None


def _new_output(img: np.ndarray, shape: tuple[int, ...], dtype: Any) -> np.ndarray:
    """An empty result `shape (..., C, Ho, Wo)` in the memory order of `img`'s planes (numpy's `order="K"`).

    Channels-last images (`np.moveaxis(img_hwc, -1, -3)`, what `channel_axis=-1` reads) get a
    channels-last result, which the kernels fill in place: their outputs need no transpose.
    """
    st = img.strides
    if shape[-3] > 1 and abs(st[-3]) < abs(st[-1]):
        return np.moveaxis(np.empty(shape[:-3] + shape[-2:] + shape[-3:-2], dtype=dtype), -1, -3)
    return np.empty(shape, dtype=dtype)


def _planes(work: np.ndarray, H: int, W: int) -> np.ndarray:
    """`_stacked`, or a contiguous copy when `work` is no such stack."""
    planes = _stacked(work, H, W)
    return planes if planes is not None else np.ascontiguousarray(work).reshape(-1, H, W)
