"""Compiled kernels of the shadow-map and screen-space backends (numba).

* :func:`raster_depth`: a z-buffer triangle rasterizer (edge functions over
  each triangle's pixel bounding box, near-plane clipping, perspective-
  correct depth), one light view at a time.
* :func:`lookup_depth`: the shadow test of receiver points against such a
  depth map, with slope-scaled bias and percentage-closer filtering.
* :func:`march_depth`: screen-space shadow rays through a depth buffer.
"""

from __future__ import annotations

import math

import numpy as np

from reshadow.jit import numba

__all__ = ["raster_depth", "lookup_depth", "march_depth"]


@numba.njit(inline="always")
def _index_in(x, n):  # pragma: no cover - jit
    """floor(x) as an index of range(n), or -1 when outside or not finite.

    Converting a float that int64 cannot hold (inf, NaN, 1e30) is undefined
    in LLVM: the bounds tests after such a conversion may be optimised away.
    The test is made on the float first.
    """
    if not (x >= 0.0 and x < n):
        return -1
    return int(x)


@numba.njit(inline="always")
def _clamped(x, n):  # pragma: no cover - jit
    """floor(x) clamped to range(n) (0 when not finite; _index_in's note)."""
    if not x >= 0.0:
        return 0
    if x >= n - 1:
        return n - 1
    return int(x)


@numba.njit(cache=True, nogil=True)
def _raster_tri(x, y, a, zbuf, persp):  # pragma: no cover - jit
    """Rasterize one screen triangle; `a` is 1/z (perspective) or z."""
    h, w = zbuf.shape
    area = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0])
    if area == 0.0 or not math.isfinite(area):
        return
    inv = 1.0 / area
    # Pixel centres (i + 0.5, j + 0.5) inside the triangle's bounding box
    # (clamped to the map as floats: _index_in's note on float-to-int)
    xlo = min(max(min(x[0], x[1], x[2]) - 0.5, -1.0), w + 1.0)
    xhi = min(max(max(x[0], x[1], x[2]) - 0.5, -1.0), w + 1.0)
    ylo = min(max(min(y[0], y[1], y[2]) - 0.5, -1.0), h + 1.0)
    yhi = min(max(max(y[0], y[1], y[2]) - 0.5, -1.0), h + 1.0)
    c0 = max(0, int(math.ceil(xlo)))
    c1 = min(w - 1, int(math.floor(xhi)))
    r0 = max(0, int(math.ceil(ylo)))
    r1 = min(h - 1, int(math.floor(yhi)))
    for r in range(r0, r1 + 1):
        py = r + 0.5
        for c in range(c0, c1 + 1):
            px = c + 0.5
            # Barycentrics by edge functions, normalized by the signed area
            # (either winding: the caster's back faces count as well)
            b0 = ((x[1] - px) * (y[2] - py) - (x[2] - px) * (y[1] - py)) * inv
            b1 = ((x[2] - px) * (y[0] - py) - (x[0] - px) * (y[2] - py)) * inv
            b2 = 1.0 - b0 - b1
            if b0 < 0.0 or b1 < 0.0 or b2 < 0.0:
                continue
            v = b0 * a[0] + b1 * a[1] + b2 * a[2]
            # 1/z is affine in screen space under perspective: exact depth
            z = 1.0 / v if persp else v
            if z < zbuf[r, c]:
                zbuf[r, c] = z


@numba.njit(cache=True, nogil=True)
def raster_depth(q, faces, fx, fy, cx, cy, persp, near, zbuf):  # pragma: no cover
    """Depth of the nearest triangle at every texel of `zbuf` (in place).

    Parameters
    ----------
    q : (V, 3) float64
        Vertices in the light's view frame (+z away from the light).
    faces : (F, 3) int32
    fx, fy, cx, cy : float
        Screen mapping: ``col = cx + fx * x / z`` (perspective) or
        ``cx + fx * x`` (orthographic); rows likewise with y.
    persp : bool
    near : float
        Perspective near plane: triangles are clipped to z >= near.
    zbuf : (H, W) float32
        Initialised to +inf; keeps the minimum light-view z.
    """
    x = np.empty(3)
    y = np.empty(3)
    a = np.empty(3)
    px = np.empty((4, 3))
    for f in range(faces.shape[0]):
        if not persp:
            for k in range(3):
                iv = faces[f, k]
                x[k] = cx + fx * q[iv, 0]
                y[k] = cy + fy * q[iv, 1]
                a[k] = q[iv, 2]
            _raster_tri(x, y, a, zbuf, False)
            continue
        # Near-plane clipping (Sutherland-Hodgman against z = near): a
        # triangle leaves a polygon of up to 4 vertices, fanned into 2
        n = 0
        for k in range(3):
            pa = faces[f, k]
            pb = faces[f, (k + 1) % 3]
            za, zb = q[pa, 2], q[pb, 2]
            if za >= near:
                px[n, 0], px[n, 1], px[n, 2] = q[pa, 0], q[pa, 1], za
                n += 1
            if (za >= near) != (zb >= near):
                t = (near - za) / (zb - za)
                px[n, 0] = q[pa, 0] + t * (q[pb, 0] - q[pa, 0])
                px[n, 1] = q[pa, 1] + t * (q[pb, 1] - q[pa, 1])
                px[n, 2] = near
                n += 1
        for k in range(1, n - 1):
            for j in range(3):
                iv = 0 if j == 0 else k + j - 1
                x[j] = cx + fx * px[iv, 0] / px[iv, 2]
                y[j] = cy + fy * px[iv, 1] / px[iv, 2]
                a[j] = 1.0 / px[iv, 2]
            _raster_tri(x, y, a, zbuf, True)


@numba.njit(cache=True, nogil=True, parallel=True)
def lookup_depth(
    q, qn, zbuf, fx, fy, cx, cy, persp, texel, bias, pcf, slope_max, rel, out
):  # pragma: no cover - jit
    """Shadow test of points against a depth map; adds the blocked share.

    Parameters
    ----------
    q : (N, 3) float64
        Receiver points in the light's view frame; NaN rows are skipped.
    qn : (N, 3) float64
        Receiver normals in the same frame (NaN where unknown: no slope
        term), for the slope-scaled bias.
    zbuf : (H, W) float32
    texel : float
        Texel size: angular (perspective, per unit depth) or world units.
    bias : float
        Depth bias: the receiver plane's depth change over ``bias * (pcf +
        1)`` texels (capped at `slope_max` texel sizes per texel).
    pcf : int
        Percentage-closer filter half-width in texels (0: one tap).
    rel : float
        Relative depth tolerance (float32 storage of the map).
    out : (N,) float64
        Adds the fraction of the (2 pcf + 1)^2 taps that are blocked.
    """
    h, w = zbuf.shape
    ntap = (2 * pcf + 1) * (2 * pcf + 1)
    for i in numba.prange(q.shape[0]):
        z = q[i, 2]
        if not math.isfinite(z) or (persp and z <= 0.0):
            continue
        if persp:
            u = cx + fx * q[i, 0] / z
            v = cy + fy * q[i, 1] / z
            size = texel * z
        else:
            u = cx + fx * q[i, 0]
            v = cy + fy * q[i, 1]
            size = texel
        if not (math.isfinite(u) and math.isfinite(v)):
            continue
        # A texel holds one depth for its whole footprint. On the receiver's
        # tangent plane n.x = n.q the map's depth changes per texel by
        # texel z^2 (|nx| + |ny|) / |n.q| (perspective: z = n.q / n.(u, v, 1))
        # or texel (|nx| + |ny|) / |nz| (orthographic); a tap up to pcf + 1/2
        # texels away needs (pcf + 1) times that (slope-scaled bias)
        nx, ny, nz = qn[i, 0], qn[i, 1], qn[i, 2]
        slope = 0.0
        if math.isfinite(nx) and math.isfinite(ny) and math.isfinite(nz):
            if persp:
                nq = abs(nx * q[i, 0] + ny * q[i, 1] + nz * z)
                num = z * (abs(nx) + abs(ny))
            else:
                nq = abs(nz)
                num = abs(nx) + abs(ny)
            slope = slope_max if num >= slope_max * nq else num / nq
        zt = z - bias * size * (pcf + 1.0) * slope - rel * abs(z)
        # Taps within pcf of the texel (u, v); the texel itself may be off
        # the map (clamped as floats first: _index_in's note)
        col = int(math.floor(min(max(u, -pcf - 1.0), w + pcf + 1.0)))
        row = int(math.floor(min(max(v, -pcf - 1.0), h + pcf + 1.0)))
        hit = 0
        for dr in range(-pcf, pcf + 1):
            rr = row + dr
            if rr < 0 or rr >= h:
                continue
            for dc in range(-pcf, pcf + 1):
                cc = col + dc
                if cc < 0 or cc >= w:
                    continue
                if zbuf[rr, cc] < zt:
                    hit += 1
        out[i] += hit / ntap


@numba.njit(cache=True, nogil=True)
def _sample(zc, col, row, edge):  # pragma: no cover - jit
    """Caster depth at a continuous pixel position (inf: none)."""
    h, w = zc.shape
    r = _index_in(row + 0.5, h)
    c = _index_in(col + 0.5, w)
    if r < 0 or c < 0:
        return np.inf
    z = zc[r, c]
    if edge <= 0.0:
        return z
    # Bilinear between the four nearest pixels, unless their depths differ
    # by more than `edge` (relative): a silhouette, where interpolation would
    # invent a surface bridging the gap (nearest sample then)
    r0 = _index_in(row, h - 1)
    c0 = _index_in(col, w - 1)
    if r0 < 0 or c0 < 0:
        return z
    z00, z01 = zc[r0, c0], zc[r0, c0 + 1]
    z10, z11 = zc[r0 + 1, c0], zc[r0 + 1, c0 + 1]
    lo = min(min(z00, z01), min(z10, z11))
    hi = max(max(z00, z01), max(z10, z11))
    if not math.isfinite(hi) or hi - lo > edge * lo:
        return z
    fr = row - r0
    fc = col - c0
    top = z00 + fc * (z01 - z00)
    bot = z10 + fc * (z11 - z10)
    return top + fr * (bot - top)


@numba.njit(cache=True, nogil=True)
def _clip(pk, qk, s0, s1):  # pragma: no cover - jit
    """Liang-Barsky step: the part of [s0, s1] where pk * s <= qk."""
    if pk == 0.0:
        return (s0, s1) if qk >= 0.0 else (1.0, 0.0)
    t = qk / pk
    if pk < 0.0:
        return max(s0, t), s1
    return s0, min(s1, t)


@numba.njit(cache=True, nogil=True, parallel=True)
def march_depth(
    p, targets, directional, zc, m, steps, thickness, edge, rel, jitter, far, out
):  # pragma: no cover - jit
    """Screen-space shadow rays of points through a depth buffer.

    Parameters
    ----------
    p : (H, W, 3) float64
        Receiver points (camera space); NaN: skipped.
    targets : (S, 3) float64
        Light sample positions, or one direction towards the light
        (`directional`).
    zc : (Hc, Wc) float32
        The caster's planar depth (+inf: none).
    m : (4, 3) float64
        Row-vector projection of camera points to (col*w, row*w, w).
    steps : int
        Depth-buffer reads per ray at most.
    thickness : (Hc, Wc) float32
        Assumed thickness of the depth buffer's surface at each pixel.
    edge : float
        Relative depth jump that stops bilinear sampling (0: nearest).
    rel : float
        Relative depth margin a ray must pass behind the buffer by.
    jitter : bool
        Offset each pixel's steps by an interleaved gradient noise.
    far : float
        Length of directional rays (scene units).
    out : (H, W) float64
        Adds the fraction of the S rays that are blocked.
    """
    h, w = p.shape[0], p.shape[1]
    hc, wc = zc.shape
    ns = targets.shape[0]
    for r in numba.prange(h):
        for c in range(w):
            x0, y0, z0 = p[r, c, 0], p[r, c, 1], p[r, c, 2]
            if not (math.isfinite(x0) and math.isfinite(y0) and math.isfinite(z0)):
                continue
            # Interleaved gradient noise (Jimenez 2014): per-pixel step offset
            # that turns banding into fine noise
            if jitter:
                g = 52.9829189 * ((0.06711056 * c + 0.00583715 * r) % 1.0)
                off = g % 1.0
            else:
                off = 0.5
            blocked = 0
            for s in range(ns):
                if directional:
                    x1 = x0 + far * targets[s, 0]
                    y1 = y0 + far * targets[s, 1]
                    z1 = z0 + far * targets[s, 2]
                else:
                    x1, y1, z1 = targets[s, 0], targets[s, 1], targets[s, 2]
                # Homogeneous screen points of both ends
                ax = x0 * m[0, 0] + y0 * m[1, 0] + z0 * m[2, 0] + m[3, 0]
                ay = x0 * m[0, 1] + y0 * m[1, 1] + z0 * m[2, 1] + m[3, 1]
                aw = x0 * m[0, 2] + y0 * m[1, 2] + z0 * m[2, 2] + m[3, 2]
                bx = x1 * m[0, 0] + y1 * m[1, 0] + z1 * m[2, 0] + m[3, 0]
                by = x1 * m[0, 1] + y1 * m[1, 1] + z1 * m[2, 1] + m[3, 1]
                bw = x1 * m[0, 2] + y1 * m[1, 2] + z1 * m[2, 2] + m[3, 2]
                if aw <= 0.0:
                    continue
                # Clip the far end to just in front of the eye (w > 0)
                wmin = 1e-3 * aw
                if bw < wmin:
                    t = (aw - wmin) / (aw - bw)
                    bx = ax + t * (bx - ax)
                    by = ay + t * (by - ay)
                    bw = wmin
                    z1 = z0 + t * (z1 - z0)
                ua, va = ax / aw, ay / aw
                du, dv = bx / bw - ua, by / bw - va
                # Clip the screen segment to the caster image (Liang-Barsky)
                s0, s1 = _clip(-du, ua + 0.5, 0.0, 1.0)
                s0, s1 = _clip(du, wc - 0.5 - ua, s0, s1)
                s0, s1 = _clip(-dv, va + 0.5, s0, s1)
                s0, s1 = _clip(dv, hc - 0.5 - va, s0, s1)
                if s0 >= s1:
                    continue
                length = math.sqrt(du * du + dv * dv) * (s1 - s0)
                n = min(steps, max(1, int(math.ceil(length))))
                # Perspective-correct depth along the screen segment:
                # z / w and 1 / w are affine in screen space
                iza, izb = z0 / aw, z1 / bw
                iwa, iwb = 1.0 / aw, 1.0 / bw
                hit = False
                lpx = math.sqrt(du * du + dv * dv)
                stride = lpx * (s1 - s0) / n
                have = False
                dprev = 0.0
                zprev = 0.0
                for k in range(n):
                    sg = s0 + (s1 - s0) * (k + off) / n
                    # Skip the receiver's own pixel
                    if sg * lpx < 1.0:
                        continue
                    zb = _sample(zc, ua + sg * du, va + sg * dv, edge)
                    if not math.isfinite(zb):
                        have = False
                        continue
                    zr = (iza + sg * (izb - iza)) / (iwa + sg * (iwb - iwa))
                    d = zr - zb
                    # Behind the surface, within its assumed thickness
                    ri = _clamped(va + sg * dv + 0.5, hc)
                    ci = _clamped(ua + sg * du + 0.5, wc)
                    if d > rel * zr and d < thickness[ri, ci]:
                        hit = True
                        break
                    # Or through it between two reads: the ray changed sides
                    # of one continuous surface (depth change per pixel
                    # within `edge`), which a steep surface or a long stride
                    # would otherwise hide
                    if (
                        have
                        and (d > 0.0) != (dprev > 0.0)
                        and abs(zb - zprev) <= edge * zb * max(1.0, stride)
                    ):
                        hit = True
                        break
                    have = True
                    dprev = d
                    zprev = zb
                if hit:
                    blocked += 1
            out[r, c] += blocked / ns
