"""Cube padding: the six cube faces on a `4S × 4S` canvas, every face surrounded by its neighbours.

MPF-net (Li et al., ECCV 2022) runs a planar network on a cubemap whose faces are padded
with the faces next to them on the cube, so that a convolution or a flow vector near a face's
edge sees the continuation of the scene instead of a border. The canvas is a grid of `4 × 4`
cells of `S × S` pixels (row, column):

|     | 0       | 1      | 2       | 3      |
|-----|---------|--------|---------|--------|
| 0   | `U'B'`  | `L''`  | `B''`   | `R''`  |
| 1   | `U''`   | `L/U`  | **`U`** | `U/R`  |
| 2   | **`B`** | **`L`**| **`F`** | **`R`**|
| 3   | `D''`   | `D/L`  | **`D`** | `R/D`  |

The bold cells are the cross: the faces of [`Cubemap`][spherekit.projections.cubemap.Cubemap]
in their own orientation (`FACE_ROTATIONS`). Every other cell is the cube *unfolded* across
the edge it shares with a cell nearer the cross: crossing an edge of a cell that shows the
plane through the cube-face centre `c` with image axes `r` (right) and `d` (down), the next
cell shows the face centred on the edge's outward axis, with the axis towards the edge becoming
`-c` (the next face's outward direction leads away from the edge). So `B''` above `U` is the
back face turned upside down, `U''` above `B` is the top face turned by 180°, and the cells
with two nearer neighbours (`L/U`, `U/R`, `D/L`, `R/D`) are split along their diagonal, each
triangle continuing the neighbour it touches. The corner cell `(0, 0)` continues `U''` below
it. The canvas is continuous across every edge of the cross (and across the seam of the middle
row, which wraps: `R`'s right edge meets `B`'s left edge), which is what makes a planar flow on
it meaningful up to and beyond a face's border.

A ray is imaged by its face in the cross (`CubePadding.ray_to_pixel`);
[`resample_flow`][spherekit.projections.flow.resample_flow]`(flow, CubePadding(S), ERP(H, W))` brings
a flow on the canvas to an ERP flow, its endpoints followed across the padding.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._array import array_namespace, check_number, const_like
from ..coords import pixel_grid
from ..errors import InputError
from ..typing import Array
from .base import Projection
from .cubemap import FACE_ROTATIONS

__all__ = ["CROSS_CELLS", "CubePadding", "unfold"]

CROSS_CELLS: dict[tuple[int, int], int] = {(2, 2): 0, (2, 3): 1, (2, 0): 2, (2, 1): 3, (1, 2): 4, (3, 2): 5}
"""`(row, column)` canvas cell → the `Cubemap` face index (`F R B L U D`) it shows unrotated."""

#: the edges of a cell: name → (row step, column step)
EDGES: dict[str, tuple[int, int]] = {"right": (0, 1), "left": (0, -1), "down": (1, 0), "up": (-1, 0)}
_EDGE_INDEX = {name: i for i, name in enumerate(EDGES)}


def _face_frames() -> np.ndarray:
    """`(6, 3, 3)`: rows `(c, r, d)` of each cube face: its centre ray, image right and image down (world)."""
    front = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])  # F: looks +x, right +y, up +z
    return np.einsum("kij,aj->kai", FACE_ROTATIONS, front)


def unfold(frame: np.ndarray, edge: str) -> np.ndarray:
    """The frame `(c, r, d)` of the cell beyond `edge` of a cell with `frame`: the cube unfolded across that edge.

    Args:
        frame: `(3, 3)` rows: centre ray `c`, image right `r`, image down `d` of the plane a cell shows.
        edge: `"right"`, `"left"`, `"down"` or `"up"`.

    Returns:
        `(3, 3)` the next cell's `(c, r, d)`.

    Examples:
        >>> f = _face_frames()
        >>> bool(np.array_equal(unfold(f[0], "right"), f[1]))   # right of F is R, as on the cube
        True
    """
    c, r, d = frame
    if edge == "right":
        return np.stack([r, -c, d])
    if edge == "left":
        return np.stack([-r, c, d])
    if edge == "down":
        return np.stack([d, r, -c])
    if edge == "up":
        return np.stack([-d, r, c])
    raise InputError(f"edge must be one of {tuple(EDGES)}, got {edge!r}")


def _canvas_tables() -> tuple[np.ndarray, np.ndarray]:
    """Per canvas cell (flattened `4 r + c`): two candidate frames `(16, 2, 3, 3)` and the edges they come
    through `(16, 2)` (edge index; both equal for cells that are one face)."""
    faces = _face_frames()
    full: dict[tuple[int, int], np.ndarray] = {cell: faces[k] for cell, k in CROSS_CELLS.items()}
    frames = np.zeros((16, 2, 3, 3))
    edges = np.zeros((16, 2), dtype=np.int64)
    for cell, k in CROSS_CELLS.items():
        frames[4 * cell[0] + cell[1]] = faces[k]
    done = set(full)
    while len(done) < 16:
        level: dict[tuple[int, int], list[tuple[str, np.ndarray]]] = {}
        for i in range(4):
            for j in range(4):
                if (i, j) in done:
                    continue
                # a neighbour at (i - di, j - dj) that is one whole face: this cell lies beyond its edge (di, dj)
                src = [(name, unfold(full[(i - di, j - dj)], name)) for name, (di, dj) in EDGES.items()
                       if (i - di, j - dj) in full]
                if src:
                    level[(i, j)] = src
        for (i, j), src in level.items():
            a, b = src[0], src[-1]
            # the triangle touching a neighbour is nearest the edge shared with it: the opposite of the step
            frames[4 * i + j] = np.stack([a[1], b[1]])
            edges[4 * i + j] = [_EDGE_INDEX[_opposite(a[0])], _EDGE_INDEX[_opposite(b[0])]]
            if len(src) == 1:
                full[(i, j)] = a[1]
            done.add((i, j))
    return frames, edges


def _opposite(edge: str) -> str:
    return {"right": "left", "left": "right", "down": "up", "up": "down"}[edge]


_FRAMES, _SOURCE_EDGES = _canvas_tables()
_FRAMES.setflags(write=False)
_SOURCE_EDGES.setflags(write=False)


class CubePadding(Projection):
    """The `4S × 4S` cube-padding canvas of MPF-net (see the module docs for the layout).

    Every canvas pixel images a ray: those of the cross are the cube faces (the same rays as
    `Cubemap(S)`'s faces, pixel for pixel), the others the faces unfolded around them.
    Positions beyond the canvas continue the nearest cell's plane. Sampling wraps the columns
    (the middle row is the seamless strip `B L F R`); rays on the edge between `D` and `B`
    are read from `B`, whose continuation below it is on the canvas.

    Args:
        face_size: `S`, pixels per face side (at least 2).

    Examples:
        >>> import numpy as np
        >>> p = CubePadding(4)
        >>> p.size
        (16, 16)
        >>> x, y, ok = p.ray_to_pixel(np.array([1.0, 0.0, 0.0]))   # the front face's centre: cell (2, 2)
        >>> float(x), float(y), bool(ok)
        (9.5, 9.5, True)
    """

    boundary = "sphere"

    def __init__(self, face_size: int) -> None:
        self.S = check_number(face_size, "face_size", integer=True, minimum=2)

    @property
    def face_size(self) -> int:
        return self.S

    @property
    def size(self) -> tuple[int, int]:
        return (4 * self.S, 4 * self.S)

    def pixel_to_ray(self, x: Array, y: Array) -> Any:
        xp = array_namespace(x)
        S = self.S
        col = xp.clip(xp.floor((x + 0.5) / S), 0, 3)
        row = xp.clip(xp.floor((y + 0.5) / S), 0, 3)
        u = (x + 0.5 - col * S) * (2.0 / S) - 1.0
        v = (y + 0.5 - row * S) * (2.0 / S) - 1.0
        cell = xp.astype(row * 4 + col, xp.int64)
        dist = xp.stack([1.0 - u, 1.0 + u, 1.0 - v, 1.0 + v], axis=-1)  # to the right, left, down, up edges
        onehot = const_like(np.eye(4)[_SOURCE_EDGES], x)  # (16, 2, 4)
        oh = xp.take(onehot, xp.reshape(cell, (-1,)), axis=0)
        d = xp.reshape(dist, (-1, 1, 4))
        d0, d1 = xp.sum(oh[:, 0] * d[:, 0], axis=-1), xp.sum(oh[:, 1] * d[:, 0], axis=-1)
        frames = xp.take(const_like(_FRAMES, x), xp.reshape(cell, (-1,)), axis=0)  # (n, 2, 3, 3)
        second = xp.reshape(d1 < d0, (-1, 1, 1))
        fr = xp.where(second, frames[:, 1], frames[:, 0])  # (n, 3, 3)
        uf, vf = xp.reshape(u, (-1, 1)), xp.reshape(v, (-1, 1))
        ray = fr[:, 0] + uf * fr[:, 1] + vf * fr[:, 2]
        ray = ray / xp.sqrt(xp.sum(ray * ray, axis=-1, keepdims=True))
        return xp.reshape(ray, tuple(x.shape) + (3,))

    def ray_to_pixel(self, ray: Array) -> tuple[Any, Any, Any]:
        xp = array_namespace(ray)
        S = self.S
        faces = const_like(_face_frames(), ray)  # (6, 3, 3)
        flat = xp.reshape(ray, (-1, 3))
        along = flat @ xp.permute_dims(faces[:, 0], (1, 0))  # (n, 6): ray · c_k
        k = xp.argmax(along, axis=-1)
        fr = xp.take(faces, k, axis=0)  # (n, 3, 3)
        cz = xp.sum(flat * fr[:, 0], axis=-1)
        good = cz > 0
        den = xp.where(good, cz, xp.ones_like(cz))
        u = xp.sum(flat * fr[:, 1], axis=-1) / den
        v = xp.sum(flat * fr[:, 2], axis=-1) / den
        cells = const_like(np.array([[2, 2], [2, 3], [2, 0], [2, 1], [1, 2], [3, 2]], dtype=np.float64), ray)
        rc = xp.take(cells, k, axis=0)
        lx = (u + 1.0) * (S / 2.0) - 0.5
        ly = (v + 1.0) * (S / 2.0) - 0.5
        # D's last half pixel towards B: read it on B (its bottom neighbour on the canvas is D unfolded)
        to_b = (k == 5) & (ly > S - 1)
        if bool(xp.any(to_b)):
            b = const_like(_face_frames()[2], ray)
            ub = xp.sum(flat * b[1], axis=-1) / xp.where(to_b, xp.sum(flat * b[0], axis=-1), xp.ones_like(cz))
            vb = xp.sum(flat * b[2], axis=-1) / xp.where(to_b, xp.sum(flat * b[0], axis=-1), xp.ones_like(cz))
            lx = xp.where(to_b, (ub + 1.0) * (S / 2.0) - 0.5, lx)
            ly = xp.where(to_b, (vb + 1.0) * (S / 2.0) - 0.5, ly)
            rc = xp.where(xp.reshape(to_b, (-1, 1)), const_like(np.array([2.0, 0.0]), ray), rc)
        x = rc[:, 1] * S + lx
        y = rc[:, 0] * S + ly
        shape = tuple(ray.shape[:-1])
        return xp.reshape(x, shape), xp.reshape(y, shape), xp.reshape(good, shape)

    def valid_mask(self, *, like: Array = None) -> Any:
        """All True: every pixel images a ray."""
        x, _ = pixel_grid(4 * self.S, 4 * self.S, like=like)
        xp = array_namespace(x)
        return xp.ones_like(x, dtype=xp.bool)

    def __repr__(self) -> str:
        return f"CubePadding(face_size={self.S})"
