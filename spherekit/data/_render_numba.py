"""Compiled (numba) shading kernel of [`spherekit.data.render_view`][spherekit.data.render.render_view].

One pass per pixel: cast its `ss × ss` sub-rays, texture and shade the hits,
average. It implements exactly the rules of the numpy path in
[`spherekit.data.render`][spherekit.data.render] / [`scene`][spherekit.data.scene] /
[`textures`][spherekit.data.textures] (tests check that both agree), in float64
scalar arithmetic. Both kernels are row-parallel with a serial twin that
forked processes (DataLoader workers) run: the fork rule of `spherekit._parallel`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .._parallel import twin_kernels


@njit(cache=True, inline="always")
def _level(data, offsets, size, tile, u, v, level):
    T = size >> level
    mask = T - 1
    scale = 1.0 / (1 << level)
    uu = u * scale - 0.5
    vv = v * scale - 0.5
    fu0 = math.floor(uu)
    fv0 = math.floor(vv)
    fu = uu - fu0
    fv = vv - fv0
    iu = np.int64(fu0)
    iv = np.int64(fv0)
    iu0 = iu & mask
    iu1 = (iu + 1) & mask
    base = offsets[level] + tile * T * T
    r0 = base + (iv & mask) * T
    r1 = base + ((iv + 1) & mask) * T
    w00 = (1 - fu) * (1 - fv)
    w01 = fu * (1 - fv)
    w10 = (1 - fu) * fv
    w11 = fu * fv
    a, b, c, e = r0 + iu0, r0 + iu1, r1 + iu0, r1 + iu1
    x0 = w00 * data[a, 0] + w01 * data[b, 0] + w10 * data[c, 0] + w11 * data[e, 0]
    x1 = w00 * data[a, 1] + w01 * data[b, 1] + w10 * data[c, 1] + w11 * data[e, 1]
    x2 = w00 * data[a, 2] + w01 * data[b, 2] + w10 * data[c, 2] + w11 * data[e, 2]
    return x0, x1, x2


@njit(cache=True, inline="always")
def _cast(d0, d1, d2, o, lo, hi, sc, sr, blo, bhi, room):
    """Nearest hit `(t, surface, box entry axis)`; `room=False` casts against the objects only."""
    d = (d0, d1, d2)
    t = np.inf
    surf = -1
    if room:
        for i in range(3):
            di = d[i]
            if abs(di) < 1e-12:
                di = -1e-12 if di < 0 else 1e-12
            ti = ((hi[i] - o[i]) if di > 0 else (lo[i] - o[i])) / di
            if ti < t:
                t = ti
                surf = 2 * i + (1 if di > 0 else 0)
    ns = sr.shape[0]
    box_axis = -1
    for k in range(ns):
        ox, oy, oz = o[0] - sc[k, 0], o[1] - sc[k, 1], o[2] - sc[k, 2]
        b = d[0] * ox + d[1] * oy + d[2] * oz
        c = ox * ox + oy * oy + oz * oz - sr[k] * sr[k]
        disc = b * b - c
        if disc > 0:
            s = -b - math.sqrt(disc)
            if s > 0 and s < t:
                t = s
                surf = 6 + k
    for k in range(blo.shape[0]):
        tmin = -np.inf
        tmax = np.inf
        ax = 0
        for i in range(3):
            di = d[i]
            if abs(di) < 1e-12:
                di = -1e-12 if di < 0 else 1e-12
            t1 = (blo[k, i] - o[i]) / di
            t2 = (bhi[k, i] - o[i]) / di
            tn = min(t1, t2)
            tf = max(t1, t2)
            if tn > tmin:
                tmin = tn
                ax = i
            tmax = min(tmax, tf)
        if tmin <= tmax and tmin > 0 and tmin < t:
            t = tmin
            surf = 6 + ns + k
            box_axis = ax
    return t, surf, box_axis


@njit(cache=True, inline="always")
def _shade(d0, d1, d2, o, lo, hi, sc, sr, blo, bhi, data, offsets, size, nlev, texel, light, angle):
    d = (d0, d1, d2)
    t, surf, box_axis = _cast(d0, d1, d2, o, lo, hi, sc, sr, blo, bhi, True)
    ns = sr.shape[0]
    P0, P1, P2 = o[0] + d[0] * t, o[1] + d[1] * t, o[2] + d[2] * t
    n0 = 0.0
    n1 = 0.0
    n2 = 0.0
    if surf < 6 or surf >= 6 + ns:
        a = surf // 2 if surf < 6 else box_axis
        sgn = (-1.0 if surf % 2 == 1 else 1.0) if surf < 6 else (-1.0 if d[box_axis] > 0 else 1.0)
        if a == 0:
            n0 = sgn
        elif a == 1:
            n1 = sgn
        else:
            n2 = sgn
    else:
        k = surf - 6
        n0 = (P0 - sc[k, 0]) / sr[k]
        n1 = (P1 - sc[k, 1]) / sr[k]
        n2 = (P2 - sc[k, 2]) / sr[k]
    # --- texture coordinates
    a0, a1, a2 = abs(n0), abs(n1), abs(n2)
    ax = 0
    if a1 > a0:
        ax = 1
    if a2 > max(a0, a1):
        ax = 2
    tx = texel[surf]
    c1 = P1 if ax == 0 else P0
    c2 = P1 if ax == 2 else P2
    u = c1 / tx
    v = c2 / tx
    if surf >= 6 and surf < 6 + ns:
        lon = math.atan2(n1, n0)
        lat = math.asin(min(max(n2, -1.0), 1.0))
        u = (lon + math.pi) * (size / (2 * math.pi))
        v = (math.pi / 2 - lat) * (size / (2 * math.pi))
    cosi = abs(n0 * d0 + n1 * d1 + n2 * d2)
    foot = t * angle / math.sqrt(max(cosi, 0.05))
    lod = math.log2(max(foot / tx, 1e-6))
    lod = min(max(lod, 0.0), nlev - 1.0)
    l0 = min(np.int64(lod), nlev - 1)
    f = lod - l0
    l1 = min(l0 + 1, nlev - 1)
    A = _level(data, offsets, size, surf, u, v, l0)
    if l1 == l0 or f == 0.0:                            # magnified or clamped: one level is enough
        B = A
    else:
        B = _level(data, offsets, size, surf, u, v, l1)
    # --- view-independent shading
    L0, L1, L2 = light[0] - P0, light[1] - P1, light[2] - P2
    r2 = L0 * L0 + L1 * L1 + L2 * L2
    lam = max(n0 * L0 + n1 * L1 + n2 * L2, 0.0) / math.sqrt(r2)
    shade = 0.35 + 0.75 * lam / (1.0 + 0.04 * r2)
    return ((A[0] + f * (B[0] - A[0])) * shade, (A[1] + f * (B[1] - A[1])) * shade,
            (A[2] + f * (B[2] - A[2])) * shade)


@njit(cache=True)
def _render_row(n, H, W, ss, M, o, lo, hi, sc, sr, blo, bhi, data, offsets, size, nlev, texel, light, cos_lon,
                sin_lon, out):
    Hs = H * ss
    angle = math.pi / Hs
    inv = 1.0 / (ss * ss)
    for m in range(W):
        acc0 = 0.0
        acc1 = 0.0
        acc2 = 0.0
        for a in range(ss):
            lat = math.pi / 2 - math.pi * (n * ss + a + 0.5) / Hs
            cl = math.cos(lat)
            sl = math.sin(lat)
            for b in range(ss):
                x = cl * cos_lon[m * ss + b]
                y = cl * sin_lon[m * ss + b]
                d0 = x * M[0, 0] + y * M[1, 0] + sl * M[2, 0]
                d1 = x * M[0, 1] + y * M[1, 1] + sl * M[2, 1]
                d2 = x * M[0, 2] + y * M[1, 2] + sl * M[2, 2]
                r, g, bl = _shade(d0, d1, d2, o, lo, hi, sc, sr, blo, bhi, data, offsets, size, nlev, texel,
                                  light, angle)
                acc0 += r
                acc1 += g
                acc2 += bl
        out[n, m, 0] = min(max(acc0 * inv, 0.0), 1.0)
        out[n, m, 1] = min(max(acc1 * inv, 0.0), 1.0)
        out[n, m, 2] = min(max(acc2 * inv, 0.0), 1.0)


@njit(cache=True)
def _lon_tables(Ws):
    cos_lon = np.empty(Ws)
    sin_lon = np.empty(Ws)
    for j in range(Ws):
        lon = 2 * math.pi * (j + 0.5) / Ws - math.pi
        cos_lon[j] = math.cos(lon)
        sin_lon[j] = math.sin(lon)
    return cos_lon, sin_lon


def _render_body(H, W, ss, M, o, lo, hi, sc, sr, blo, bhi, data, offsets, size, nlev, texel, light, out):
    """Fill `out (H, W, 3)` float32 with the supersampled, clipped render (`M` = (C R)ᵀ), one row per task."""
    cos_lon, sin_lon = _lon_tables(W * ss)
    for n in prange(H):
        _render_row(n, H, W, ss, M, o, lo, hi, sc, sr, blo, bhi, data, offsets, size, nlev, texel, light,
                    cos_lon, sin_lon, out)


#: parallel, and a serial twin for forked processes and DataLoader workers (see spherekit._parallel)
render_kernel = twin_kernels(_render_body, globals())


@njit(cache=True)
def _flow_row(n, H, W, M1, o1, M2, o2, lo, hi, sc, sr, blo, bhi, flow, depth, valid, objects):
    lat = math.pi / 2 - math.pi * (n + 0.5) / H
    cl = math.cos(lat)
    sl = math.sin(lat)
    for m in range(W):
        lon = 2 * math.pi * (m + 0.5) / W - math.pi
        x = cl * math.cos(lon)
        y = cl * math.sin(lon)
        d0 = x * M1[0, 0] + y * M1[1, 0] + sl * M1[2, 0]
        d1 = x * M1[0, 1] + y * M1[1, 1] + sl * M1[2, 1]
        d2 = x * M1[0, 2] + y * M1[1, 2] + sl * M1[2, 2]
        t, _, _ = _cast(d0, d1, d2, o1, lo, hi, sc, sr, blo, bhi, True)
        q0 = o1[0] + t * d0 - o2[0]
        q1 = o1[1] + t * d1 - o2[1]
        q2 = o1[2] + t * d2 - o2[2]
        e0 = q0 * M2[0, 0] + q1 * M2[1, 0] + q2 * M2[2, 0]
        e1 = q0 * M2[0, 1] + q1 * M2[1, 1] + q2 * M2[2, 1]
        e2 = q0 * M2[0, 2] + q1 * M2[1, 2] + q2 * M2[2, 2]
        lon2 = math.atan2(e1, e0)
        lat2 = math.atan2(e2, math.sqrt(e0 * e0 + e1 * e1))
        x2 = (lon2 + math.pi) * (W / (2 * math.pi)) - 0.5
        if x2 >= W - 0.5:
            x2 -= W
        y2 = (math.pi / 2 - lat2) * (H / math.pi) - 0.5
        du = x2 - m + W / 2
        du = du - W * math.floor(du / W) - W / 2
        flow[0, n, m] = du
        flow[1, n, m] = y2 - n
        depth[n, m] = t
        vis = True
        if objects:
            far = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
            s, _, _ = _cast(q0 / far, q1 / far, q2 / far, o2, lo, hi, sc, sr, blo, bhi, False)
            vis = s >= far * (1 - 1e-7) - 1e-7
        valid[n, m] = vis


def _flow_body(H, W, M1, o1, M2, o2, lo, hi, sc, sr, blo, bhi, flow, depth, valid):
    """Exact flow at pixel centres: `M1 = (C₁ R)ᵀ` casts, `M2 = C₂ R` maps `P − o₂` to the view."""
    objects = sr.shape[0] + blo.shape[0] > 0
    for n in prange(H):
        _flow_row(n, H, W, M1, o1, M2, o2, lo, hi, sc, sr, blo, bhi, flow, depth, valid, objects)


flow_kernel = twin_kernels(_flow_body, globals())
