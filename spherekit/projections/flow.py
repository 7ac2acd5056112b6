"""Optical flow across projections: ERP flow ⇄ perspective views, cubemap faces and tangent tiles.

A flow field `(..., 2, H, W)` (`du`, `dv` in pixels of its own image) is
converted with the algorithm of [`spherekit.flowfields.convert_flow`][spherekit.flowfields.convert.convert_flow]
([Flows, areas and metrics][flows-areas-and-metrics]):

1. the source flow's *ray displacement* `δ(p) = ray(p + flow(p)) − ray(p)` (a
   smooth field on the sphere, unlike pixel flows near the poles or across tile
   edges; for ERP sources computed without cancellation) and the start rays
   `ray(p)` are built in the source projection;
2. both are sampled bilinearly at the ray `r` of every target pixel (seamless and
   pole-aware for ERP sources, across faces for cubemaps), giving `D` and `s`;
   the interpolated start and end rays are normalised before their difference:
   the endpoint ray is `r + (s + D)/|s + D| − s/|s|`. Zero flow therefore stays
   exactly zero, and the radial shrinkage of interpolated unit vectors cancels
   instead of scaling the motion;
3. the endpoint ray is projected into the target; the new flow is its pixel
   position minus the target pixel's own (for ERP targets relative to the pixel,
   wrapped into `[-W/2, W/2)`, exactly as `convert_flow`).

A target pixel is valid when its ray is imaged by the source (and the source
`valid` mask, if given, holds at all its bilinear neighbours) and its endpoint
falls inside the target: inside the view, or for cubemap faces / tangent tiles
inside the *same* face (each face is its own pinhole camera; flows are per face,
`(..., N, 2, S, S)`). Invalid pixels hold 0.
"""

from __future__ import annotations

from typing import Any

from .._array import array_namespace, as_float, check_array, check_flow, check_size, const_like, is_torch
from .._displacement import displacement, displacement_to_flow, renormalized
from .._tiles import TiledProjection
from ..coords import pixel_grid
from ..errors import InputError, InputTypeError
from ..rotations import rotation_like
from ..typing import Array, RotationLike
from .base import Projection
from .cubemap import Cubemap
from .erp import ERP
from .perspective import Perspective

__all__ = ["resample_flow", "erp_flow_to_perspective", "perspective_flow_to_erp", "erp_flow_to_tiles",
           "tiles_flow_to_erp", "erp_flow_to_cubemap", "cubemap_flow_to_erp", "ray_fields", "tile_ray_fields"]


def _check_valid(valid: Any, shape: tuple[int, ...], name: str = "valid") -> None:
    check_array(valid, name)
    if tuple(valid.shape[-len(shape):]) != tuple(shape):
        raise InputError(f"{name} must have shape (..., {', '.join(map(str, shape))}), got shape {tuple(valid.shape)}")


def ray_fields(flow: Any, proj: Projection) -> Any:
    """The ray displacements and start rays `(..., 6, H, W)` of a flow `(..., 2, H, W)` in `proj`'s pixels.

    Channels 0-2: `ray(p + flow(p)) − ray(p)` (world frame; for ERP computed without
    cancellation), channels 3-5: `ray(p)`. These are the fields the conversions of this
    module interpolate (step 1 of the module docs).
    """
    xp = array_namespace(flow)
    x, y = pixel_grid(*proj.size, like=flow, dtype=flow.dtype)
    d = proj.pixel_to_ray(x, y)
    if isinstance(proj, ERP):
        eye = xp.eye(3, dtype=flow.dtype, **({"device": flow.device} if is_torch(flow) else {}))
        delta = displacement(flow, eye)  # (..., 3, H, W), without cancellation
    else:
        e = proj.endpoint_rays(x, y, flow[..., 0, :, :], flow[..., 1, :, :])
        delta = xp.moveaxis(e - d, -1, -3)
    start = xp.broadcast_to(xp.moveaxis(d, -1, -3), tuple(delta.shape))
    return xp.concat([delta, start], axis=-3)


def _sample_and_project(fields: Any, src: Projection, dst: Projection, R: Any, src_valid: Any,
                        like: Any) -> tuple[Any, Any]:
    """Sample the fields (displacement, start ray) of `src` at `dst`'s pixel rays; project into `dst`."""
    xp = array_namespace(fields)
    dtype = fields.dtype
    rays = dst.pixel_rays(like=like, dtype=dtype)  # (Ho, Wo, 3)
    world = rays
    if R is not None:
        Rl = rotation_like(R, rays, dtype=rays.dtype, batch=False)
        world = xp.sum(Rl * rays[..., None, :], axis=-1)
    sx, sy, v_start = src.ray_to_pixel(world)
    grid = src.sampling_grid(sx, sy)
    both = grid(fields, "bilinear")  # (..., 6, Ho, Wo)
    D, s = both[..., :3, :, :], both[..., 3:, :, :]
    if R is not None:
        D = xp.sum(Rl[:, :, None, None] * D[..., :, None, :, :], axis=-4)  # R^T D
        s = xp.sum(Rl[:, :, None, None] * s[..., :, None, :, :], axis=-4)
    ns = xp.sqrt(xp.sum(s * s, axis=-3))
    ne = xp.sqrt(xp.sum((s + D) ** 2, axis=-3))
    good = (ne > 1e-6) & (ns > 1e-6)
    Dn = renormalized(D, s)
    if isinstance(dst, ERP):
        out = displacement_to_flow(Dn)  # relative to the target pixel: zero flow gives exactly zero
        v_end = good
    else:
        r = xp.moveaxis(rays, -1, -3)
        qx, qy, v_end = dst.ray_to_pixel(xp.moveaxis(r + Dn, -3, -1))
        px, py, _ = dst.ray_to_pixel(rays)
        out = xp.stack([qx - px, qy - py], axis=-3)
    valid = v_start & v_end & good & dst.valid_mask(like=like)
    if src_valid is not None:
        m = grid(xp.astype(src_valid, dtype)[..., None, :, :], "bilinear")[..., 0, :, :]
        valid = valid & (m > 1.0 - 1e-6)
    out = xp.where(valid[..., None, :, :], out, xp.zeros_like(out))
    return out, valid


def _prepare(flow: Any) -> tuple[Any, Any]:
    flow = as_float(flow)
    return flow, (flow if is_torch(flow) else None)


def resample_flow(flow: Array, src: Projection, dst: Projection, R: RotationLike = None, *,
                  valid: Array = None) -> tuple[Any, Any]:
    """A flow in `src`'s pixels → the same motion in `dst`'s pixels, with a validity mask.

    Args:
        flow: `(..., 2, H, W)` in `src` pixels (numpy or torch; torch keeps autograd).
        src: [`ERP`][spherekit.projections.erp.ERP],
            [`Perspective`][spherekit.projections.perspective.Perspective] or another projection of one image
            (`spherekit.projections.cubepad.CubePadding`, `spherekit.projections.cylinder.TriCylinder`, ...;
            its flow's endpoints are followed by its `endpoint_rays`).
        dst: the same kinds of projection (for tiled layouts use
            [`erp_flow_to_tiles`][spherekit.projections.flow.erp_flow_to_tiles] /
            [`tiles_flow_to_erp`][spherekit.projections.flow.tiles_flow_to_erp]).
        R: optional rotation `(3, 3)`: target ray `d` is the source ray `R · d`.
        valid: optional `(..., H, W)` bool mask of valid source flow.

    Returns:
        `(flow_dst (..., 2, Ho, Wo), valid (..., Ho, Wo))`. For `ERP → ERP` this is the
        rotated-view flow of [Flows, areas and metrics][flows-areas-and-metrics] (as
        [`spherekit.flowfields.convert_flow`][spherekit.flowfields.convert.convert_flow]).

    Examples:
        >>> import numpy as np
        >>> from spherekit.projections import ERP
        >>> from spherekit.projections.perspective import Perspective
        >>> flow = np.zeros((2, 16, 32)); flow[0] = 1.0         # one column (11.25°) to the right
        >>> f, v = resample_flow(flow, ERP(16, 32), Perspective(8, 90))
        >>> bool(v[4, 3]), round(float(f[0, 4, 3]), 3), bool(v[4, 7])   # the last column's endpoints leave the view
        (True, 0.788, False)
    """
    for p, n in ((src, "src"), (dst, "dst")):
        if isinstance(p, TiledProjection) or not isinstance(p, Projection):
            raise InputTypeError(f"{n} must be a Projection of one image (ERP, Perspective, CubePadding, Cylinder, "
                                 f"TriCylinder, ...), got {type(p).__name__}"
                                 + ("; use erp_flow_to_tiles / tiles_flow_to_erp" if isinstance(p, TiledProjection) else ""))
    check_flow(flow, size=src.size)
    if valid is not None:
        _check_valid(valid, src.size)
    flow, like = _prepare(flow)
    return _sample_and_project(ray_fields(flow, src), src, dst, R, valid, like)


def erp_flow_to_perspective(flow: Array, camera: Perspective, *, valid: Array = None) -> tuple[Any, Any]:
    """ERP flow `(..., 2, H, W)` → flow `(..., 2, h, w)` in the pinhole view `camera`, and its mask.

    Valid where the endpoint falls inside the view. Example: see [`resample_flow`][spherekit.projections.flow.resample_flow].

    Returns:
        `(flow, valid)`: the view's flow `(..., 2, h, w)` in view pixels and its boolean mask `(..., h, w)`.
    """
    if not isinstance(camera, Perspective):
        raise InputTypeError(f"camera must be a Perspective, got {type(camera).__name__}")
    check_array(flow, "flow", min_ndim=3)
    return resample_flow(flow, ERP(*flow.shape[-2:]), camera, valid=valid)


def perspective_flow_to_erp(flow: Array, camera: Perspective, H: int, W: int, *, valid: Array = None) -> tuple[Any, Any]:
    """Flow `(..., 2, h, w)` of the pinhole view `camera` → ERP flow `(..., 2, H, W)` and its mask.

    Valid at ERP pixels the view sees (and whose bilinear neighbours in the view are valid).

    Returns:
        `(flow, valid)`: the ERP flow `(..., 2, H, W)` in ERP pixels and its boolean mask `(..., H, W)`.
    """
    if not isinstance(camera, Perspective):
        raise InputTypeError(f"camera must be a Perspective, got {type(camera).__name__}")
    H, W = check_size(H, W)
    return resample_flow(flow, camera, ERP(H, W), valid=valid)


def erp_flow_to_tiles(flow: Array, tiles: TiledProjection, *, valid: Array = None) -> tuple[Any, Any]:
    """ERP flow `(..., 2, H, W)` → per-tile flows `(..., N, 2, S, S)` and masks `(..., N, S, S)`.

    Tile `t` is its own pinhole camera
    ([`TiledProjection.cameras`][spherekit._tiles.TiledProjection.cameras]); its flow is valid
    where the endpoint stays inside tile `t`.

    Returns:
        `(flows, valid)`: per-tile flows `(..., N, 2, S, S)` in tile pixels and boolean masks `(..., N, S, S)`.
    """
    if not isinstance(tiles, TiledProjection):
        raise InputTypeError(f"tiles must be a TiledProjection (Cubemap, TangentImages), got {type(tiles).__name__}")
    check_array(flow, "flow", min_ndim=3)
    src = ERP(*flow.shape[-2:])
    check_flow(flow, size=src.size)
    if valid is not None:
        _check_valid(valid, src.size)
    flow, like = _prepare(flow)
    xp = array_namespace(flow)
    fields = ray_fields(flow, src)
    res = [_sample_and_project(fields, src, cam, None, valid, like) for cam in tiles.cameras()]
    return xp.stack([r[0] for r in res], axis=-4), xp.stack([r[1] for r in res], axis=-3)


def tiles_flow_to_erp(flows: Array, tiles: TiledProjection, H: int, W: int, *, valid: Array = None) -> tuple[Any, Any]:
    """Per-tile flows `(..., N, 2, S, S)` → ERP flow `(..., 2, H, W)` and its mask `(..., H, W)`.

    The endpoint ray fields of the tiles are sampled with the tiles' seamless sampler
    (neighbours across a tile edge come from the adjacent tile).

    Returns:
        `(flow, valid)`: the ERP flow `(..., 2, H, W)` in ERP pixels and its boolean mask `(..., H, W)`.
    """
    if not isinstance(tiles, TiledProjection):
        raise InputTypeError(f"tiles must be a TiledProjection (Cubemap, TangentImages), got {type(tiles).__name__}")
    H, W = check_size(H, W)
    N, S = tiles.num_tiles, tiles.S
    check_array(flows, "flows", min_ndim=4)
    if tuple(flows.shape[-4:]) != (N, 2, S, S):
        raise InputError(f"flows must have shape (..., {N}, 2, {S}, {S}), got shape {tuple(flows.shape)}")
    if valid is not None:
        _check_valid(valid, (N, S, S))
    flows, like = _prepare(flows)
    xp = array_namespace(flows)
    layout = tiles.from_tiles(tile_ray_fields(flows, tiles))
    lvalid = None
    if valid is not None:
        lvalid = tiles.from_tiles(xp.astype(valid, flows.dtype)[..., None, :, :])[..., 0, :, :] > 0.5
    return _sample_and_project(layout, tiles, ERP(H, W), None, lvalid, like)


def tile_ray_fields(flows: Any, tiles: TiledProjection) -> Any:
    """`ray_fields` of per-tile flows `(..., N, 2, S, S)`, each in its tile's camera: `(..., N, 6, S, S)`.

    All tiles at once: the rays of the unrotated tile camera, turned by each tile's rotation.
    """
    xp = array_namespace(flows)
    N, S = tiles.num_tiles, tiles.S
    camera = Perspective(S, K=tiles.cameras()[0].K)
    x, y = pixel_grid(S, S, like=flows, dtype=flows.dtype)
    d = camera.pixel_to_ray(x, y)  # (S, S, 3), camera frame
    e = camera.pixel_to_ray(x + flows[..., 0, :, :], y + flows[..., 1, :, :])  # (..., N, S, S, 3)
    Rt = xp.matrix_transpose(const_like(tiles.rotations, flows))  # (N, 3, 3)
    lead = tuple(e.shape[:-4])

    def world(v: Any) -> Any:  # (..., N, S, S, 3) camera rays → (..., N, 3, S, S) world rays R_t · v
        v = xp.reshape(v, tuple(v.shape[:-3]) + (S * S, 3)) @ Rt
        return xp.reshape(xp.moveaxis(v, -1, -2), tuple(v.shape[:-2]) + (3, S, S))

    start = xp.broadcast_to(world(xp.broadcast_to(d, (N, S, S, 3))), lead + (N, 3, S, S))
    # in the flows' precision (the camera's float64 intrinsics would promote numpy float32 rays)
    return xp.astype(xp.concat([world(e - d), start], axis=-3), flows.dtype)


def erp_flow_to_cubemap(flow: Array, face_size: int, *, valid: Array = None) -> tuple[Any, Any]:
    """ERP flow `(..., 2, H, W)` → per-face flows `(..., 6, 2, S, S)` (order `F R B L U D`) and masks.

    A face pixel is valid where the flow's endpoint stays on the same face.

    Returns:
        `(flows, valid)`: per-face flows `(..., 6, 2, S, S)` in face pixels and boolean masks `(..., 6, S, S)`.

    Examples:
        >>> import numpy as np
        >>> f, v = erp_flow_to_cubemap(np.zeros((2, 16, 32)), 8)
        >>> f.shape, v.shape, bool(v.all())
        ((6, 2, 8, 8), (6, 8, 8), True)
    """
    return erp_flow_to_tiles(flow, Cubemap(face_size), valid=valid)


def cubemap_flow_to_erp(faces: Array, H: int, W: int, *, valid: Array = None) -> tuple[Any, Any]:
    """Per-face flows `(..., 6, 2, S, S)` (order `F R B L U D`) → ERP flow `(..., 2, H, W)` and mask.

    Returns:
        `(flow, valid)`: the ERP flow `(..., 2, H, W)` in pixels and its boolean mask `(..., H, W)`.
    """
    check_array(faces, "faces", min_ndim=4)
    return tiles_flow_to_erp(faces, Cubemap(int(faces.shape[-1])), H, W, valid=valid)
