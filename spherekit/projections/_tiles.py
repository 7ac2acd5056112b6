"""Projections made of square pinhole tiles laid out in one image (cubemaps, tangent images).

A :class:`TiledProjection` is ``N`` square ``S × S`` pinhole tiles (tile ``t`` is
a camera with rotation ``rotations[t]`` and focal length ``f`` pixels, centred)
placed at cells ``(row, col)`` of a ``rows × cols`` grid of ``S × S`` cells.
Every pixel follows the pixel-centre rule of ``shared/CONVENTIONS.md`` inside
its tile. A ray is assigned to the tile whose viewing direction is nearest to it
(for a cube this is the usual largest-component face rule) or, where that tile
does not image it, to the next nearest that does.

Seamless sampling: :class:`TiledSamplingGrid` reads the tiles through an
*atlas* in which every tile is padded by ``PAD`` pixels whose values come from
the neighbouring tiles by ray geometry (the padded pixel's ray, on the tile's
extended image plane, is interpolated bilinearly in the tile that images it).
Bilinear and bicubic neighbours near a tile edge therefore come from the
adjacent tile, and there is no seam along the edges.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._cache import LRUCache
from .._array import (array_namespace, as_float, check_array, check_image, check_positions, check_size, is_torch,
                      round_to_dtype)
from ..sampling import SamplingGrid
from .base import Projection
from .perspective import _BEHIND, Perspective, _const, _edge_tol

__all__ = ["TiledProjection", "TiledSamplingGrid"]

PAD = 2
_CHUNK = 1 << 22  # entries of the rays × tiles dot matrix computed at once
_PAD_MAPS: "LRUCache[tuple[np.ndarray, np.ndarray]]" = LRUCache(8)  # shared by equal projections


def _take(table: Any, idx: Any) -> Any:
    """``table[idx]`` along axis 0 for any-shaped integer ``idx`` (array API ``take`` wants 1-D indices)."""
    xp = array_namespace(idx)
    flat = xp.reshape(idx, (-1,))
    out = xp.take(table, flat, axis=0)
    return xp.reshape(out, tuple(idx.shape) + tuple(table.shape[1:]))


def _int_const(a: np.ndarray, like: Any) -> Any:
    if is_torch(like):
        import torch

        return torch.as_tensor(np.array(a), dtype=torch.int64, device=like.device)
    return np.asarray(a, dtype=np.int64)


class TiledProjection(Projection):
    """``N`` square pinhole tiles in a grid of cells (base of :class:`Cubemap` and :class:`TangentImages`).

    Args:
        tile_size: ``S``, the side of every tile in pixels.
        rotations: ``(N, 3, 3)`` camera rotations (tile ``t`` shows world ray ``rotations[t] @ d``).
        focal: focal length in pixels (``cx = cy = (S - 1) / 2``).
        cells: ``N`` pairs ``(row, col)``: where each tile sits, in units of ``S``.
        grid_shape: ``(rows, cols)`` of the cell grid; cells without a tile are blank.

    Blank cells image no ray: :meth:`pixel_to_ray` gives the zero vector there,
    :meth:`valid_mask` is False and samplers read 0.
    """

    boundary = "tiles"

    def __init__(self, tile_size: int, rotations: Any, focal: float, cells: Any, grid_shape: tuple[int, int]) -> None:
        self.S, _ = check_size(tile_size, 1, names=("tile_size", "tile_size"))
        rot = np.array(rotations, dtype=np.float64)
        if rot.ndim != 3 or rot.shape[1:] != (3, 3):
            raise ValueError(f"rotations must have shape (N, 3, 3), got {rot.shape}")
        cells = np.array(cells, dtype=np.int64).reshape(-1, 2)
        if cells.shape[0] != rot.shape[0]:
            raise ValueError(f"need one cell per tile: {rot.shape[0]} rotations, {cells.shape[0]} cells")
        rows, cols = check_size(*grid_shape, names=("rows", "cols"))
        table = -np.ones((rows, cols), dtype=np.int64)
        for t, (r, c) in enumerate(cells):
            if not (0 <= r < rows and 0 <= c < cols) or table[r, c] >= 0:
                raise ValueError(f"cell {(int(r), int(c))} of tile {t} is outside the grid or taken twice")
            table[r, c] = t
        self.rotations, self.cells, self.focal = rot, cells, float(focal)
        self.grid_shape = (rows, cols)
        self._table = table.reshape(-1)
        for a in (self.rotations, self.cells, self._table):
            a.setflags(write=False)

    # ------------------------------------------------------------------ interface
    @property
    def size(self) -> tuple[int, int]:
        return (self.grid_shape[0] * self.S, self.grid_shape[1] * self.S)

    @property
    def num_tiles(self) -> int:
        return int(self.rotations.shape[0])

    @property
    def centers(self) -> np.ndarray:
        """``(N, 3)`` viewing directions of the tiles (the rays of their centre pixels)."""
        return np.ascontiguousarray(self.rotations[:, :, 0])

    def cameras(self) -> list[Perspective]:
        """Every tile as a stand-alone :class:`Perspective` camera (``S × S``)."""
        c = (self.S - 1) / 2.0
        K = np.array([[self.focal, 0.0, c], [0.0, self.focal, c], [0.0, 0.0, 1.0]])
        return [Perspective(self.S, K=K, R=R) for R in self.rotations]

    def _cells_of(self, x: Any, y: Any) -> tuple[Any, Any, Any, Any]:
        """Layout positions → ``(tile, local x, local y, inside)``; ``tile`` is 0 where not ``inside``.

        A position on the edge between a tile and a blank cell (or the layout's outer edge)
        belongs to the tile.
        """
        xp = array_namespace(x)
        rows, cols = self.grid_shape
        e = _edge_tol(x)
        table = _int_const(self._table, x)
        tile = inside = cc = rr = None
        for ox, oy in ((0.0, 0.0), (e, 0.0), (0.0, e), (e, e)):
            c = xp.floor((x + 0.5 - ox) / self.S)
            r = xp.floor((y + 0.5 - oy) / self.S)
            ok = (c >= 0) & (c < cols) & (r >= 0) & (r < rows)
            ci = xp.astype(xp.clip(c, 0, cols - 1), xp.int64)
            ri = xp.astype(xp.clip(r, 0, rows - 1), xp.int64)
            t = _take(table, ri * cols + ci)
            ok = ok & (t >= 0)
            if tile is None:
                tile, inside, cc, rr = t, ok, c, r
                if bool(xp.all(inside)):
                    break
            else:
                use = ok & ~inside
                tile, cc, rr = xp.where(use, t, tile), xp.where(use, c, cc), xp.where(use, r, rr)
                inside = inside | ok
        tile = xp.where(inside, tile, xp.zeros_like(tile))
        return tile, x - cc * self.S, y - rr * self.S, inside

    def pixel_to_ray(self, x: Any, y: Any) -> Any:
        """Layout positions (any shape) → unit world rays ``(..., 3)``; zero vectors in blank cells."""
        check_array(x, "x")
        check_array(y, "y")
        xp = array_namespace(x)
        x = as_float(x)
        y = as_float(y, x.dtype)
        tile, lx, ly, inside = self._cells_of(x, y)
        c = (self.S - 1) / 2.0
        cam = xp.stack([xp.ones_like(lx), (lx - c) / self.focal, -(ly - c) / self.focal], axis=-1)
        cam = cam / xp.sqrt(xp.sum(cam * cam, axis=-1, keepdims=True))
        Rt = _take(_const(self.rotations.reshape(-1, 9), x), tile)  # (..., 9), row-major R_t
        c0, c1, c2 = cam[..., 0], cam[..., 1], cam[..., 2]
        ray = xp.stack([Rt[..., 3 * i] * c0 + Rt[..., 3 * i + 1] * c1 + Rt[..., 3 * i + 2] * c2 for i in range(3)],
                       axis=-1)
        return xp.where(inside[..., None], ray, xp.zeros_like(ray))

    def _local(self, ray: Any, tile: Any) -> tuple[Any, Any, Any]:
        """Rays → ``(local x, local y, ahead)`` in the given tiles (positions unbounded)."""
        xp = array_namespace(ray)
        Rt = _take(_const(self.rotations.reshape(-1, 9), ray), tile)  # (..., 9), row-major R_t
        x, y, z = ray[..., 0], ray[..., 1], ray[..., 2]
        cam = [Rt[..., j] * x + Rt[..., 3 + j] * y + Rt[..., 6 + j] * z for j in range(3)]  # R_t^T ray
        f = cam[0]
        ahead = f > 1e-12 * xp.sqrt(x * x + y * y + z * z)
        f = xp.where(ahead, f, xp.ones_like(f))
        c = (self.S - 1) / 2.0
        return self.focal * cam[1] / f + c, -self.focal * cam[2] / f + c, ahead

    def _images(self, lx: Any, ly: Any, ahead: Any) -> Any:
        """Local positions inside the tile's image area (with the rounding tolerance)."""
        e = _edge_tol(lx)
        lo, hi = -0.5 - e, self.S - 0.5 + e
        return ahead & (lx >= lo) & (lx <= hi) & (ly >= lo) & (ly <= hi)

    def _choose_tiles(self, ray: Any) -> Any:
        """The tile of every ray: the nearest centre, or else the nearest of the 4 nearest that images it.

        Computed without autograd, in chunks of the ``rays × tiles`` dot matrix.
        """
        xp = array_namespace(ray)
        r = ray.detach() if is_torch(ray) else ray
        shape = tuple(r.shape[:-1])
        r = xp.reshape(r, (-1, 3))
        C = xp.matrix_transpose(_const(self.centers, r))
        N = self.num_tiles
        ids = _int_const(np.arange(N), r)
        step = max(1, _CHUNK // N)
        out = []
        for i in range(0, int(r.shape[0]), step):
            rc = r[i:i + step]
            dots = xp.matmul(rc, C)
            first = t = xp.argmax(dots, axis=-1)
            ok = self._images(*self._local(rc, t))
            for _ in range(min(N - 1, 3)):
                if bool(xp.all(ok)):
                    break
                dots = xp.where((ids[None, :] == t[:, None]) & ~ok[:, None], xp.full_like(dots, -2.0), dots)
                t = xp.where(ok, t, xp.argmax(dots, axis=-1))
                ok = self._images(*self._local(rc, t))
            out.append(xp.where(ok, t, first))
        tile = out[0] if len(out) == 1 else xp.concat(out, axis=0)
        return xp.reshape(tile, shape)

    def _locate(self, ray: Any) -> tuple[Any, Any, Any, Any]:
        """Rays → ``(tile, local x, local y, ahead)`` in their tile (:meth:`_choose_tiles`; positions unbounded)."""
        tile = self._choose_tiles(ray)
        return (tile,) + self._local(ray, tile)

    def ray_to_pixel(self, ray: Any) -> tuple[Any, Any, Any]:
        """World rays ``(..., 3)`` → layout ``(x, y, valid)``: position in the ray's tile.

        The tile is the one with the nearest centre or, where that one does not image the ray
        (tiles with a small field of view), the nearest of the four nearest that does.
        ``valid`` is False for zero rays and for rays no such tile images (gaps); those get
        far-away positions (sampled as 0).
        """
        check_array(ray, "ray", last_dims=(3,))
        xp = array_namespace(ray)
        ray = as_float(ray)
        tile, lx, ly, ahead = self._locate(ray)
        valid = self._images(lx, ly, ahead)
        cells = _take(_int_const(self.cells, ray), tile)
        x = lx + xp.astype(cells[..., 1], lx.dtype) * self.S
        y = ly + xp.astype(cells[..., 0], ly.dtype) * self.S
        far = xp.full_like(x, _BEHIND)
        return xp.where(valid, x, far), xp.where(valid, y, far), valid

    def valid_mask(self, *, like: Any = None) -> Any:
        """``(H, W)`` bool: True inside tiles, False in blank cells."""
        from ..coords import pixel_grid

        x, y = pixel_grid(*self.size, like=like)
        return self._cells_of(x, y)[3]

    def sampling_grid(self, x: Any, y: Any) -> "TiledSamplingGrid":
        """A seamless :class:`TiledSamplingGrid` reading this projection's images at layout positions ``(x, y)``."""
        return TiledSamplingGrid(self, x, y)

    # ------------------------------------------------------------------ tiles ⇄ layout
    def to_tiles(self, image: Any) -> Any:
        """Layout image ``(..., C, H, W)`` → tiles ``(..., N, C, S, S)`` (views/slices, no resampling)."""
        check_image(image)
        self._check_size(image)
        xp = array_namespace(image)
        S = self.S
        return xp.stack([image[..., r * S:(r + 1) * S, c * S:(c + 1) * S] for r, c in self.cells.tolist()], axis=-4)

    def from_tiles(self, tiles: Any) -> Any:
        """Tiles ``(..., N, C, S, S)`` → layout image ``(..., C, H, W)`` (zeros in blank cells)."""
        check_array(tiles, "tiles", min_ndim=4)
        N, S = self.num_tiles, self.S
        if tuple(tiles.shape[-4:-3]) != (N,) or tuple(tiles.shape[-2:]) != (S, S):
            raise ValueError(f"tiles must have shape (..., {N}, C, {S}, {S}), got shape {tuple(tiles.shape)}")
        xp = array_namespace(tiles)
        blank = xp.zeros_like(tiles[..., 0, :, :, :])
        rows, cols = self.grid_shape
        table = self._table.reshape(rows, cols)
        return xp.concat([xp.concat([tiles[..., int(table[r, c]), :, :, :] if table[r, c] >= 0 else blank
                                     for c in range(cols)], axis=-1) for r in range(rows)], axis=-2)

    def _check_size(self, image: Any) -> None:
        if tuple(image.shape[-2:]) != self.size:
            raise ValueError(f"image must have size (H, W) = {self.size} for {self!r}, got shape {tuple(image.shape)}")

    # ------------------------------------------------------------------ seamless padding
    def pad_map(self) -> tuple[np.ndarray, np.ndarray]:
        """Where the padded atlas reads the layout: ``(index, weight)``, each ``(4, N·P·P)`` with ``P = S + 2·PAD``.

        Atlas pixel ``a`` (tiles stacked vertically, each padded by ``PAD``) is
        ``Σ_k weight[k, a] · layout.flat[index[k, a]]``: a copy inside the tile, a bilinear
        sample of the neighbouring tile (found by ray geometry) in the padding.
        """
        return _PAD_MAPS.get(self._key(), self._compute_pad_map)

    def _compute_pad_map(self) -> tuple[np.ndarray, np.ndarray]:
        S, N, p = self.S, self.num_tiles, PAD
        W = self.size[1]
        loc = np.arange(-p, S + p, dtype=np.float64)
        ly, lx = np.meshgrid(loc, loc, indexing="ij")
        interior = (lx >= 0) & (lx < S) & (ly >= 0) & (ly < S)
        c = (S - 1) / 2.0
        cam = np.stack([np.ones_like(lx), (lx - c) / self.focal, -(ly - c) / self.focal], axis=-1)
        cam /= np.linalg.norm(cam, axis=-1, keepdims=True)
        idx, wts = [], []
        for t in range(N):
            tile2, lx2, ly2, ahead = self._locate(cam @ self.rotations[t].T)
            h = S - 0.5
            other = ~interior & (tile2 != t) & ahead & (lx2 >= -0.5) & (lx2 <= h) & (ly2 >= -0.5) & (ly2 <= h)
            src = np.where(other, tile2, t)
            sx = np.clip(np.where(other, lx2, lx), 0, S - 1)
            sy = np.clip(np.where(other, ly2, ly), 0, S - 1)
            x0 = np.clip(np.floor(sx), 0, max(S - 2, 0)).astype(np.int64)
            y0 = np.clip(np.floor(sy), 0, max(S - 2, 0)).astype(np.int64)
            tx, ty = sx - x0, sy - y0
            x1, y1 = np.minimum(x0 + 1, S - 1), np.minimum(y0 + 1, S - 1)
            r0, c0 = self.cells[src, 0] * S, self.cells[src, 1] * S
            flat = lambda yy, xx: (r0 + yy) * W + c0 + xx  # noqa: E731
            idx.append(np.stack([flat(y0, x0), flat(y0, x1), flat(y1, x0), flat(y1, x1)]).reshape(4, -1))
            wts.append(np.stack([(1 - tx) * (1 - ty), tx * (1 - ty), (1 - tx) * ty, tx * ty]).reshape(4, -1))
        out = (np.ascontiguousarray(np.concatenate(idx, axis=1)), np.ascontiguousarray(np.concatenate(wts, axis=1)))
        for a in out:
            a.setflags(write=False)
        return out

    def atlas(self, image: Any) -> Any:
        """The padded atlas ``(..., C, N·P, P)`` of a layout image (floating; differentiable in torch)."""
        check_image(image)
        self._check_size(image)
        xp = array_namespace(image)
        img = image if _is_float(image) else as_float(image, _work_dtype(image))
        idx, w = self.pad_map()
        H, W = self.size
        P = self.S + 2 * PAD
        flat = xp.reshape(img, tuple(img.shape[:-2]) + (H * W,))
        ii = _int_const(idx, img)
        ww = _const(w, img)
        acc = None
        for k in range(4):
            term = xp.take(flat, ii[k], axis=-1) * ww[k]
            acc = term if acc is None else acc + term
        return xp.reshape(acc, tuple(img.shape[:-2]) + (self.num_tiles * P, P))

    # ------------------------------------------------------------------ identity
    def _key(self) -> tuple:
        return (type(self).__name__, self.S, self.focal, self.grid_shape, self.rotations.tobytes(),
                self.cells.tobytes())

    def __eq__(self, other: object) -> bool:
        return isinstance(other, TiledProjection) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())


def _is_float(a: Any) -> bool:
    return bool(a.dtype.is_floating_point) if is_torch(a) else a.dtype.kind == "f"


def _work_dtype(a: Any) -> Any:
    if is_torch(a):
        import torch

        return torch.float32
    return np.float32


class TiledSamplingGrid(SamplingGrid):
    """A :class:`~spherekit.SamplingGrid` for tiled layouts, seamless across tile edges.

    Holds the layout positions ``(x, y)`` it was built from and reads the tiles
    through the projection's padded :meth:`TiledProjection.atlas`. Applying it
    to a layout image ``(*batch, C, H, W)`` gives ``(*batch', C, Ho, Wo)`` with the
    image's array type, device and dtype (integers rounded), zeros at positions in
    blank cells or outside the layout. Modes and kernels as for ``SamplingGrid``.
    """

    def __init__(self, projection: TiledProjection, x: Any, y: Any) -> None:  # noqa: D107 - documented above
        check_positions(x, y, min_ndim=2)
        xp = array_namespace(x)
        x = as_float(x)
        y = as_float(y, x.dtype)
        self.projection = projection
        self.src_size = projection.size
        self.boundary = "tiles"
        self.x, self.y = x, y
        self._copies = {}
        tile, lx, ly, inside = projection._cells_of(x, y)
        P = projection.S + 2 * PAD
        far = xp.full_like(x, _BEHIND)
        X = xp.where(inside, lx + PAD, far)
        Y = xp.where(inside, ly + PAD + xp.astype(tile, x.dtype) * P, far)
        self._atlas_grid = SamplingGrid(X, Y, (projection.num_tiles * P, P), boundary="planar")

    def __call__(self, image: Any, mode: str = "bilinear", *, kernel: str = "auto") -> Any:
        check_image(image)
        if tuple(image.shape[-2:]) != self.src_size:
            raise ValueError(f"image must have size (H, W) = {self.src_size} for this grid, "
                             f"got shape {tuple(image.shape)}")
        out = self._atlas_grid(self.projection.atlas(image), mode, kernel=kernel)
        if _is_float(image):
            if out.dtype == image.dtype:
                return out
            return out.to(image.dtype) if is_torch(out) else out.astype(image.dtype)
        return round_to_dtype(out, image)

    def __repr__(self) -> str:
        return (f"TiledSamplingGrid(projection={self.projection!r}, out_size={self.out_size}, "
                f"batch_shape={self.batch_shape}, dtype={self.x.dtype})")
