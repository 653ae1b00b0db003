"""Compiled build and traversal of :mod:`reshadow.shadows.ray._heightfield` (numba).

Conventions shared by every kernel:

* ``P`` (4, 4) maps a local-frame point ``p`` to ``(hx, hy, hw, f) = P[:3].T
  @ p + P[3]``: ``hx / hw`` and ``hy / hw`` are pixel coordinates of the
  caster's camera, ``hw > 0`` in front of it, and ``f`` is an affine depth
  (``hw`` itself under perspective). Along a ray every row is affine in the
  ray parameter t, so "the ray is inside a screen box" and "its depth is in
  a range" are linear conditions on t, solved exactly (no interpolation of
  depth in screen space).
* The screen grid's leaf cells are ``cell`` x ``cell`` pixels starting at
  pixel ``(gx, gy)``; level ``k`` of the pyramid groups 2^k x 2^k leaves.
  ``off[k]`` is the level's first node, ``dims[k] = (width, height)``.
"""

from __future__ import annotations

import numpy as np

from reshadow.jit import numba

__all__ = [
    "project",
    "count_cells",
    "fill_cells",
    "cell_ranges",
    "pyramid_level",
    "occluded",
    "intersect",
]

#: Rays per parallel work item: enough to hide the scheduling cost.
_BLOCK = 256


@numba.njit(cache=True, parallel=True, nogil=True)
def project(v, P, px, py, f):  # pragma: no cover - jit
    """px, py, f of every vertex; returns False if one is not in front (hw <= 0)."""
    n = v.shape[0]
    bad = np.zeros(n, np.bool_)
    for i in numba.prange(n):
        x, y, z = v[i, 0], v[i, 1], v[i, 2]
        hx = x * P[0, 0] + y * P[1, 0] + z * P[2, 0] + P[3, 0]
        hy = x * P[0, 1] + y * P[1, 1] + z * P[2, 1] + P[3, 1]
        hw = x * P[0, 2] + y * P[1, 2] + z * P[2, 2] + P[3, 2]
        f[i] = x * P[0, 3] + y * P[1, 3] + z * P[2, 3] + P[3, 3]
        # not (hw > 0) also catches NaN
        if not (hw > 0.0) or not np.isfinite(hx + hy + f[i]):
            bad[i] = True
            px[i] = 0.0
            py[i] = 0.0
        else:
            px[i] = hx / hw
            py[i] = hy / hw
    return not bad.any()


@numba.njit(cache=True, nogil=True, inline="always")
def _tri_cells(faces, j, px, py, gx, gy, cell, pad, gw, gh):  # pragma: no cover
    """Leaf cells (x0, x1, y0, y1, inclusive) of triangle j's padded box."""
    a, b, c = faces[j, 0], faces[j, 1], faces[j, 2]
    xmin = min(px[a], min(px[b], px[c])) - pad
    xmax = max(px[a], max(px[b], px[c])) + pad
    ymin = min(py[a], min(py[b], py[c])) - pad
    ymax = max(py[a], max(py[b], py[c])) + pad
    x0 = max(0, int(np.floor((xmin - gx) / cell)))
    x1 = min(gw - 1, int(np.floor((xmax - gx) / cell)))
    y0 = max(0, int(np.floor((ymin - gy) / cell)))
    y1 = min(gh - 1, int(np.floor((ymax - gy) / cell)))
    return x0, x1, y0, y1


@numba.njit(cache=True, parallel=True, nogil=True)
def count_cells(faces, px, py, gx, gy, cell, pad, gw, gh, counts):  # pragma: no cover
    """counts[c, k] = triangles of chunk c (contiguous ids) binned in cell k."""
    nc = counts.shape[0]
    nf = faces.shape[0]
    per = (nf + nc - 1) // nc
    for c in numba.prange(nc):
        for j in range(c * per, min(nf, (c + 1) * per)):
            x0, x1, y0, y1 = _tri_cells(faces, j, px, py, gx, gy, cell, pad, gw, gh)
            for yy in range(y0, y1 + 1):
                for xx in range(x0, x1 + 1):
                    counts[c, yy * gw + xx] += 1


@numba.njit(cache=True, parallel=True, nogil=True)
def fill_cells(
    faces, px, py, gx, gy, cell, pad, gw, gh, counts, start, items
):  # pragma: no cover
    """CSR fill: `counts` (chunks, cells) becomes each chunk's write cursor.

    Chunk c writes cell k's entries after those of chunks < c, so every
    cell lists its triangles in increasing id, whatever the thread count.
    """
    nc = counts.shape[0]
    ncell = counts.shape[1]
    for k in numba.prange(ncell):
        acc = start[k]
        for c in range(nc):
            n = counts[c, k]
            counts[c, k] = acc
            acc += n
    nf = faces.shape[0]
    per = (nf + nc - 1) // nc
    for c in numba.prange(nc):
        for j in range(c * per, min(nf, (c + 1) * per)):
            x0, x1, y0, y1 = _tri_cells(faces, j, px, py, gx, gy, cell, pad, gw, gh)
            for yy in range(y0, y1 + 1):
                for xx in range(x0, x1 + 1):
                    k = yy * gw + xx
                    items[counts[c, k]] = j
                    counts[c, k] += 1


@numba.njit(cache=True, parallel=True, nogil=True)
def cell_ranges(faces, f, start, items, pad, fmin, fmax):  # pragma: no cover
    """Depth range of each leaf cell's triangles' vertices, widened by `pad`.

    A triangle's depth (affine) lies between its vertices' depths, so the
    range bounds every point of the cell's triangles. Empty: (+inf, -inf).
    """
    for k in numba.prange(start.size - 1):
        lo = np.inf
        hi = -np.inf
        for e in range(start[k], start[k + 1]):
            j = items[e]
            for m in range(3):
                z = f[faces[j, m]]
                lo = min(lo, z)
                hi = max(hi, z)
        if lo <= hi:
            lo -= pad
            hi += pad
        fmin[k] = lo
        fmax[k] = hi


@numba.njit(cache=True, parallel=True, nogil=True)
def pyramid_level(fmin, fmax, o0, w0, h0, o1, w1, h1):  # pragma: no cover
    """Level at o1 (w1 x h1) = min / max over 2 x 2 nodes of the level at o0."""
    for k in numba.prange(w1 * h1):
        iy, ix = k // w1, k % w1
        lo = np.inf
        hi = -np.inf
        for dy in range(2):
            y = 2 * iy + dy
            if y >= h0:
                continue
            for dx in range(2):
                x = 2 * ix + dx
                if x >= w0:
                    continue
                lo = min(lo, fmin[o0 + y * w0 + x])
                hi = max(hi, fmax[o0 + y * w0 + x])
        fmin[o1 + k] = lo
        fmax[o1 + k] = hi


@numba.njit(cache=True, nogil=True, inline="always")
def _clip(a, b, t0, t1):  # pragma: no cover - jit
    """[t0, t1] restricted to a + b t >= 0 (empty: t0 > t1)."""
    if b > 0.0:
        t0 = max(t0, -a / b)
    elif b < 0.0:
        t1 = min(t1, -a / b)
    elif a < 0.0:
        t1 = -np.inf
    return t0, t1


@numba.njit(cache=True, nogil=True, inline="always")
def _node_span(r, x0, x1, y0, y1, t0, t1):  # pragma: no cover - jit
    """Part of [t0, t1] where the ray's pixel position is in [x0, x1] x [y0, y1].

    ``r`` = (ax, bx, ay, by, aw, bw, af, bf): hx = ax + bx t etc. With hw > 0,
    x >= x0 is hx - x0 hw >= 0: affine in t.
    """
    t0, t1 = _clip(r[0] - x0 * r[4], r[1] - x0 * r[5], t0, t1)
    t0, t1 = _clip(x1 * r[4] - r[0], x1 * r[5] - r[1], t0, t1)
    t0, t1 = _clip(r[2] - y0 * r[4], r[3] - y0 * r[5], t0, t1)
    t0, t1 = _clip(y1 * r[4] - r[2], y1 * r[5] - r[3], t0, t1)
    return t0, t1


@numba.njit(cache=True, nogil=True, inline="always")
def _overlaps(r, t0, t1, lo, hi):  # pragma: no cover - jit
    """The ray's depth over [t0, t1] (affine: between the ends) meets [lo, hi]."""
    fa = r[6] + r[7] * t0
    fb = r[6] + r[7] * t1
    return min(fa, fb) <= hi and max(fa, fb) >= lo


@numba.njit(cache=True, nogil=True)
def _setup(o, d, tmax, P, lo, hi, flo, fhi, r):  # pragma: no cover - jit
    """Clip the ray to the mesh's box and depth range; fill `r`.

    Returns (t0, t1), the clipped part of (0, tmax) in the ray's parameter
    (empty: t0 > t1), with ``r`` holding the rows of P along the ray rebased
    at the box entry ``b``: row m at t is ``r[2m] + r[2m + 1] (t - b)``.
    """
    t0 = 0.0
    t1 = tmax
    for k in range(3):
        if d[k] == 0.0:
            if o[k] < lo[k] or o[k] > hi[k]:
                return 1.0, 0.0, 0.0
            continue
        a = (lo[k] - o[k]) / d[k]
        b = (hi[k] - o[k]) / d[k]
        if a > b:
            a, b = b, a
        t0 = max(t0, a)
        t1 = min(t1, b)
    if not (t0 <= t1):
        return 1.0, 0.0, 0.0
    # Rebase at the clipped start: the rows' constant terms are then of the
    # size of the mesh's own coordinates, whatever the origin's distance
    bx = o[0] + t0 * d[0]
    by = o[1] + t0 * d[1]
    bz = o[2] + t0 * d[2]
    for m in range(4):
        r[2 * m] = bx * P[0, m] + by * P[1, m] + bz * P[2, m] + P[3, m]
        r[2 * m + 1] = d[0] * P[0, m] + d[1] * P[1, m] + d[2] * P[2, m]
    s1 = t1 - t0
    # Inside the depth range of all triangles (under perspective f = hw, so
    # hw > 0 on what is left: the screen conditions hold as written)
    s0, s1 = _clip(r[6] - flo, r[7], 0.0, s1)
    s0, s1 = _clip(fhi - r[6], -r[7], s0, s1)
    if not (s0 <= s1):
        return 1.0, 0.0, 0.0
    return t0 + s0, t0 + s1, t0


@numba.njit(cache=True, nogil=True, inline="always")
def _hit(v, faces, j, ox, oy, oz, kx, ky, kz, sx, sy, sz, tmax):  # pragma: no cover
    """Watertight ray-triangle test (Woop, Benthin & Wald 2013) in float64.

    Returns t of the hit with 0 < t < tmax, or -1. The vertices are sheared
    one at a time, so the edge function of an edge two triangles share is
    the same products in opposite order, exactly its negative: no ray slips
    between them (edges and vertices both), and one exactly on an edge hits
    both.
    """
    a, b, c = faces[j, 0], faces[j, 1], faces[j, 2]
    ax = v[a, kx] - ox
    ay = v[a, ky] - oy
    az = v[a, kz] - oz
    bx = v[b, kx] - ox
    by = v[b, ky] - oy
    bz = v[b, kz] - oz
    cx = v[c, kx] - ox
    cy = v[c, ky] - oy
    cz = v[c, kz] - oz
    ax -= sx * az
    ay -= sy * az
    bx -= sx * bz
    by -= sy * bz
    cx -= sx * cz
    cy -= sy * cz
    u = cx * by - cy * bx
    w_ = ax * cy - ay * cx
    e = bx * ay - by * ax
    if (u < 0.0 or w_ < 0.0 or e < 0.0) and (u > 0.0 or w_ > 0.0 or e > 0.0):
        return -1.0
    det = u + w_ + e
    if det == 0.0:
        return -1.0
    t = (u * az + w_ * bz + e * cz) * sz / det
    if t > 0.0 and t < tmax:
        return t
    return -1.0


@numba.njit(cache=True, nogil=True)
def _trace(
    o, d, tmax, any_hit, v, faces, P, lo, hi, gx, gy, cell, pad,
    off, dims, fmin, fmax, start, items, r, st_l, st_x, st_y, st_a, st_b,
):  # pragma: no cover - jit  # fmt: skip
    """(t, triangle) of the ray's first hit in (0, tmax), any hit if `any_hit`."""
    nlev = off.size
    # Watertight test's shear (Woop et al.): kz the direction's largest axis
    kz = 0
    if abs(d[1]) > abs(d[kz]):
        kz = 1
    if abs(d[2]) > abs(d[kz]):
        kz = 2
    if d[kz] == 0.0:
        return np.inf, -1
    kx = (kz + 1) % 3
    ky = (kx + 1) % 3
    if d[kz] < 0.0:
        kx, ky = ky, kx
    sx = d[kx] / d[kz]
    sy = d[ky] / d[kz]
    sz = 1.0 / d[kz]
    ox, oy, oz = o[kx], o[ky], o[kz]
    top = off[nlev - 1]
    t0, t1, base = _setup(o, d, tmax, P, lo, hi, fmin[top], fmax[top], r)
    if not (t0 <= t1):
        return np.inf, -1
    # The root node (the whole grid); every node on the stack has passed its
    # screen and depth test, with its span in the rebased parameter t - base
    size = cell * (1 << (nlev - 1))
    sa, sb = _node_span(
        r, gx - pad, gx + size + pad, gy - pad, gy + size + pad, t0 - base, t1 - base
    )
    if not (sa <= sb) or not _overlaps(r, sa, sb, fmin[top], fmax[top]):
        return np.inf, -1
    best = np.inf
    prim = -1
    st_l[0] = nlev - 1
    st_x[0] = 0
    st_y[0] = 0
    st_a[0] = sa
    st_b[0] = sb
    sp = 1
    ca = np.empty(4)
    cb = np.empty(4)
    cxs = np.empty(4, np.int64)
    cys = np.empty(4, np.int64)
    while sp > 0:
        sp -= 1
        lev = st_l[sp]
        ix = st_x[sp]
        iy = st_y[sp]
        sa = st_a[sp]
        sb = st_b[sp]
        if sa + base >= best:
            continue
        if lev == 0:
            k = off[0] + iy * dims[0, 0] + ix
            for e in range(start[k], start[k + 1]):
                j = items[e]
                t = _hit(v, faces, j, ox, oy, oz, kx, ky, kz, sx, sy, sz, tmax)
                if t >= 0.0 and (t < best or (t == best and j < prim)):
                    best = t
                    prim = j
                    if any_hit:
                        return best, prim
            continue
        # Children nearest first (popped in that order): for the first hit,
        # a hit found early culls every node that starts beyond it
        n = 0
        w1 = dims[lev - 1, 0]
        h1 = dims[lev - 1, 1]
        half = cell * (1 << (lev - 1))
        for dy in range(2):
            cy = 2 * iy + dy
            if cy >= h1:
                continue
            for dx in range(2):
                cx = 2 * ix + dx
                if cx >= w1:
                    continue
                xa = gx + cx * half
                ya = gy + cy * half
                a2, b2 = _node_span(
                    r, xa - pad, xa + half + pad, ya - pad, ya + half + pad, sa, sb
                )
                if not (a2 <= b2):
                    continue
                kk = off[lev - 1] + cy * w1 + cx
                if not _overlaps(r, a2, b2, fmin[kk], fmax[kk]):
                    continue
                # insertion by entry, farthest first
                m = n
                while m > 0 and ca[m - 1] < a2:
                    ca[m] = ca[m - 1]
                    cb[m] = cb[m - 1]
                    cxs[m] = cxs[m - 1]
                    cys[m] = cys[m - 1]
                    m -= 1
                ca[m] = a2
                cb[m] = b2
                cxs[m] = cx
                cys[m] = cy
                n += 1
        for m in range(n):
            st_l[sp] = lev - 1
            st_x[sp] = cxs[m]
            st_y[sp] = cys[m]
            st_a[sp] = ca[m]
            st_b[sp] = cb[m]
            sp += 1
    return best, prim


@numba.njit(cache=True, parallel=True, nogil=True)
def occluded(
    o, d, tmax, out, v, faces, P, lo, hi, gx, gy, cell, pad,
    off, dims, fmin, fmax, start, items,
):  # pragma: no cover - jit  # fmt: skip
    """out[i] = the segment o[i] + t d[i], 0 < t < tmax[i], hits a triangle."""
    n = o.shape[0]
    nb = (n + _BLOCK - 1) // _BLOCK
    depth = 4 * off.size + 4
    for blk in numba.prange(nb):
        r = np.empty(8)
        st_l = np.empty(depth, np.int64)
        st_x = np.empty(depth, np.int64)
        st_y = np.empty(depth, np.int64)
        st_a = np.empty(depth)
        st_b = np.empty(depth)
        for i in range(blk * _BLOCK, min(n, (blk + 1) * _BLOCK)):
            _, j = _trace(
                o[i], d[i], tmax[i], True, v, faces, P, lo, hi, gx, gy, cell, pad,
                off, dims, fmin, fmax, start, items, r, st_l, st_x, st_y, st_a, st_b,
            )  # fmt: skip
            out[i] = j >= 0


@numba.njit(cache=True, parallel=True, nogil=True)
def intersect(
    o, d, t, prim, v, faces, P, lo, hi, gx, gy, cell, pad,
    off, dims, fmin, fmax, start, items,
):  # pragma: no cover - jit  # fmt: skip
    """t[i], prim[i] = distance and triangle of the first hit (left if none)."""
    n = o.shape[0]
    nb = (n + _BLOCK - 1) // _BLOCK
    depth = 4 * off.size + 4
    for blk in numba.prange(nb):
        r = np.empty(8)
        st_l = np.empty(depth, np.int64)
        st_x = np.empty(depth, np.int64)
        st_y = np.empty(depth, np.int64)
        st_a = np.empty(depth)
        st_b = np.empty(depth)
        for i in range(blk * _BLOCK, min(n, (blk + 1) * _BLOCK)):
            tt, j = _trace(
                o[i], d[i], np.inf, False, v, faces, P, lo, hi, gx, gy, cell, pad,
                off, dims, fmin, fmax, start, items, r, st_l, st_x, st_y, st_a, st_b,
            )  # fmt: skip
            if j >= 0:
                t[i] = tt
                prim[i] = j
