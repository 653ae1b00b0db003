"""Compiled per-cell kernels of :mod:`reshadow.surface` (numba).

One pass per cell instead of numpy temporaries of shape (M, N, 4, 3): at
1080p those are hundreds of megabytes each and dominate the build time.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .._camera_kernels import point_at

__all__ = ["keep_triangles", "gather_faces", "compact"]


@numba.njit(inline="always")
def _proper(vertices, o, a, b, rel):  # pragma: no cover - jit
    """Triangle (o, a, b) is finite and its doubled area exceeds rel * edge^2.

    Edges are taken relative to vertex o.
    """
    ux = vertices[a, 0] - vertices[o, 0]
    uy = vertices[a, 1] - vertices[o, 1]
    uz = vertices[a, 2] - vertices[o, 2]
    vx = vertices[b, 0] - vertices[o, 0]
    vy = vertices[b, 1] - vertices[o, 1]
    vz = vertices[b, 2] - vertices[o, 2]
    cx = uy * vz - uz * vy
    cy = uz * vx - ux * vz
    cz = ux * vy - uy * vx
    area2 = np.sqrt(cx * cx + cy * cy + cz * cz)
    e = max(ux * ux + uy * uy + uz * uz, vx * vx + vy * vy + vz * vz)
    dx, dy, dz = ux - vx, uy - vy, uz - vz
    e = max(e, dx * dx + dy * dy + dz * dz)
    # NaN/inf compare False: non-finite triangles are dropped too
    return area2 > rel * e and np.isfinite(area2 + e)


@numba.njit(cache=True, nogil=True, parallel=True)
def keep_triangles(vertices, cid, mid, ok, rel, keep):  # pragma: no cover - jit
    """keep[r, c, k]: triangle k of cell (r, c) exists and is not degenerate."""
    h, w = mid.shape
    for r in numba.prange(h):
        for c in range(w):
            m = mid[r, c]
            for k in range(4):
                a = cid[r, c, k]
                b = cid[r, c, (k + 1) % 4]
                if not ok[r, c] or a < 0 or b < 0 or m < 0:
                    keep[r, c, k] = False
                    continue
                # Edges relative to the middle vertex: exact differences even
                # far from the origin
                keep[r, c, k] = _proper(vertices, m, a, b, rel)


@numba.njit(cache=True, nogil=True)
def gather_faces(cid, mid, keep):  # pragma: no cover - jit
    """Kept triangles as (F, 3) vertex ids, cell by cell, k = 0..3."""
    h, w = mid.shape
    n = 0
    for r in range(h):
        for c in range(w):
            for k in range(4):
                n += keep[r, c, k]
    out = np.empty((n, 3), np.int64)
    i = 0
    for r in range(h):
        for c in range(w):
            for k in range(4):
                if keep[r, c, k]:
                    out[i, 0] = cid[r, c, k]
                    out[i, 1] = cid[r, c, (k + 1) % 4]
                    out[i, 2] = mid[r, c]
                    i += 1
    return out


@numba.njit(cache=True, nogil=True)
def compact(nv, faces):  # pragma: no cover - jit
    """(used vertex mask, faces renumbered over the used vertices as int32)."""
    used = np.zeros(nv, np.bool_)
    f = faces.ravel()
    for i in range(f.size):
        used[f[i]] = True
    remap = np.empty(nv, np.int64)
    j = 0
    for i in range(nv):
        remap[i] = j
        j += used[i]
    out = np.empty(faces.shape, np.int32)
    fo = out.ravel()
    for i in range(f.size):
        fo[i] = remap[f[i]]
    return used, out


@numba.njit(inline="always")
def _grid_diff(p, r, c, dr, dc, k):  # pragma: no cover - jit
    """Coordinate k of the grid's difference at (r, c) along (dr, dc).

    Central where both neighbours have a point, one-sided where one has,
    NaN where neither has.
    """
    h, w = p.shape[:2]
    rb, cb, rf, cf = r - dr, c - dc, r + dr, c + dc
    fb = rb >= 0 and cb >= 0 and np.isfinite(p[rb, cb, 0])
    ff = rf < h and cf < w and np.isfinite(p[rf, cf, 0])
    if fb and ff:
        return 0.5 * (p[rf, cf, k] - p[rb, cb, k])
    if ff:
        return p[rf, cf, k] - p[r, c, k]
    if fb:
        return p[r, c, k] - p[rb, cb, k]
    return np.nan


@numba.njit(inline="always")
def _grid_normal(p, r, c, out, i):  # pragma: no cover - jit
    """Unit normal of the grid at (r, c) into out[i] (camera-facing or NaN)."""
    # scalars, not per-pixel arrays: an allocation per pixel cost more than
    # the arithmetic
    ux = _grid_diff(p, r, c, 0, 1, 0)
    uy = _grid_diff(p, r, c, 0, 1, 1)
    uz = _grid_diff(p, r, c, 0, 1, 2)
    vx = _grid_diff(p, r, c, 1, 0, 0)
    vy = _grid_diff(p, r, c, 1, 0, 1)
    vz = _grid_diff(p, r, c, 1, 0, 2)
    nx = uy * vz - uz * vy
    ny = uz * vx - ux * vz
    nz = ux * vy - uy * vx
    n = np.sqrt(nx * nx + ny * ny + nz * nz)
    if not np.isfinite(p[r, c, 0]) or not n > 0:
        out[i, 0] = out[i, 1] = out[i, 2] = np.nan
        return
    s = -1.0 / n if nz > 0 else 1.0 / n
    out[i, 0] = nx * s
    out[i, 1] = ny * s
    out[i, 2] = nz * s


@numba.njit(cache=True, nogil=True, parallel=True)
def grid_normals(p, out):  # pragma: no cover - jit
    """Unit normals of a point grid (h, w, 3) by central differences.

    One-sided where a neighbour is NaN; NaN where a direction has no
    neighbour at all. Turned to face the camera (negative z). `out` is
    (h * w, 3), row-major.
    """
    h, w = p.shape[:2]
    for r in numba.prange(h):
        for c in range(w):
            _grid_normal(p, r, c, out, r * w + c)


@numba.njit(cache=True, nogil=True, parallel=True)
def grid_normals_at(p, rows, cols, out):  # pragma: no cover - jit
    """:func:`grid_normals` at pixels (rows[i], cols[i]) only, into out (n, 3)."""
    for i in numba.prange(rows.size):
        _grid_normal(p, rows[i], cols[i], out, i)


#: Pixels per task of :func:`grid_normals_of_depth` (one scratch patch each).
_NORMALS_CHUNK = 512


@numba.njit(cache=True, nogil=True, parallel=True)
def grid_normals_of_depth(
    depth, origin, direction, planar, rows, cols, out
):  # pragma: no cover - jit
    """:func:`grid_normals_at` of the camera's point grid of `depth`, whose
    points are computed for each pixel's 3 x 3 neighbourhood only.

    `origin`, `direction` (h * w, 3): the camera's pixel rays. A neighbour
    outside the image counts as one without depth, as at the full grid's
    border: the same normals.
    """
    h, w = depth.shape
    n = rows.size
    for ch in numba.prange((n + _NORMALS_CHUNK - 1) // _NORMALS_CHUNK):
        patch = np.empty((3, 3, 3))
        flat = patch.reshape(9, 3)
        for m in range(ch * _NORMALS_CHUNK, min(n, (ch + 1) * _NORMALS_CHUNK)):
            r, c = rows[m], cols[m]
            for a in range(3):
                for b in range(3):
                    rr, cc = r + a - 1, c + b - 1
                    if 0 <= rr < h and 0 <= cc < w:
                        point_at(
                            depth, origin, direction, planar, rr, cc, flat, 3 * a + b
                        )
                    else:
                        flat[3 * a + b, 0] = np.nan
            _grid_normal(patch, 1, 1, out, m)


@numba.njit(cache=True, nogil=True, parallel=True)
def shadow_rays(
    p, origin, target, direction, nrm, off, rel, absolute, graze, o, d, t
):  # pragma: no cover - jit
    """float32 rays from points p (n, 3) towards one light sample.

    `target` (3,) is a point light's position, or `direction` (3,) the way
    to a directional light (target then NaN). Origins are taken relative to
    `origin` (the caster's local frame) and pushed off the receiver by
    ``rel * |p|_inf + absolute`` (or `off` where larger), along the normal
    turned to the light when `nrm` is finite, else along the ray; a light
    within `graze` (cosine) of the receiver's plane counts as on the
    normal's side (the side the camera sees). A ray to a point light aims
    from the pushed origin at the light itself and stops short of it by
    twice the push. t <= 0 marks a ray not to cast (the light at the point).
    """
    n = p.shape[0]
    directional = not np.isfinite(target[0])
    for i in numba.prange(n):
        lx = p[i, 0] - origin[0]
        ly = p[i, 1] - origin[1]
        lz = p[i, 2] - origin[2]
        eps = rel * max(abs(lx), abs(ly), abs(lz)) + absolute
        if off.size and np.isfinite(off[i]) and off[i] > eps:
            eps = off[i]
        dist = np.inf
        if directional:
            dx, dy, dz = direction[0], direction[1], direction[2]
        else:
            dx = target[0] - p[i, 0]
            dy = target[1] - p[i, 1]
            dz = target[2] - p[i, 2]
            dist = np.sqrt(dx * dx + dy * dy + dz * dz)
            if dist > 0:
                dx /= dist
                dy /= dist
                dz /= dist
        sx, sy, sz = dx, dy, dz
        if nrm.size and np.isfinite(nrm[i, 0]):
            side = nrm[i, 0] * dx + nrm[i, 1] * dy + nrm[i, 2] * dz
            sg = -1.0 if side < -graze else 1.0
            sx, sy, sz = sg * nrm[i, 0], sg * nrm[i, 1], sg * nrm[i, 2]
        ox = lx + eps * sx
        oy = ly + eps * sy
        oz = lz + eps * sz
        o[i, 0] = ox
        o[i, 1] = oy
        o[i, 2] = oz
        if directional:
            d[i, 0] = dx
            d[i, 1] = dy
            d[i, 2] = dz
            t[i] = np.inf
            continue
        # Aim from the pushed origin: the ray then ends at the light, not
        # beside it (a light at a caster vertex would otherwise be missed
        # or hit by the push's sideways shift)
        ex = target[0] - origin[0] - ox
        ey = target[1] - origin[1] - oy
        ez = target[2] - origin[2] - oz
        de = np.sqrt(ex * ex + ey * ey + ez * ez)
        if de > 0:
            d[i, 0] = ex / de
            d[i, 1] = ey / de
            d[i, 2] = ez / de
        else:
            d[i, 0] = dx
            d[i, 1] = dy
            d[i, 2] = dz
        tm = de - 2.0 * eps
        t[i] = tm if (dist > 0 and tm > 0) else -1.0


# Slot s of grid corner (i, j) is pixel (i - 1 + _SR[s], j - 1 + _SC[s]):
# the corner order of reshadow.surface (top-left, top-right, bottom-right,
# bottom-left)
_SR = (0, 0, 1, 1)
_SC = (0, 1, 1, 0)


@numba.njit(cache=True, nogil=True, parallel=True)
def label_corners(points, valid, labels, corner_pts, counts, owner):  # pragma: no cover
    """Per-label corner vertices of a centre-sampled grid.

    For grid corner (i, j) and slot s: ``owner[i, j, s]`` is the first slot
    holding slot s's label (-1: slot s has no valid pixel); the first slot
    of each label gets the mean of that label's valid pixels around the
    corner in ``corner_pts[i, j, s]`` and their number in ``counts``; other
    slots get NaN and 0.
    """
    h, w = valid.shape
    for i in numba.prange(h + 1):
        lab = np.empty(4, np.int64)
        for j in range(w + 1):
            for s in range(4):
                r = i - 1 + _SR[s]
                c = j - 1 + _SC[s]
                lab[s] = -1
                if 0 <= r < h and 0 <= c < w and valid[r, c]:
                    lab[s] = labels[r, c]
            for s in range(4):
                counts[i, j, s] = 0.0
                for k in range(3):
                    corner_pts[i, j, s, k] = np.nan
                owner[i, j, s] = -1
                if lab[s] < 0:
                    continue
                first = s
                for t in range(s):
                    if lab[t] == lab[s]:
                        first = t
                        break
                owner[i, j, s] = first
                if first != s:
                    continue
                n = 0
                sx = sy = sz = 0.0
                for t in range(s, 4):
                    if lab[t] == lab[s]:
                        r = i - 1 + _SR[t]
                        c = j - 1 + _SC[t]
                        sx += points[r, c, 0]
                        sy += points[r, c, 1]
                        sz += points[r, c, 2]
                        n += 1
                counts[i, j, s] = n
                corner_pts[i, j, s, 0] = sx / n
                corner_pts[i, j, s, 1] = sy / n
                corner_pts[i, j, s, 2] = sz / n


@numba.njit(cache=True, nogil=True)
def _find(parent, i):  # pragma: no cover - jit
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:  # path compression
        parent[i], i = root, parent[i]
    return root


@numba.njit(cache=True, nogil=True)
def label_segments(valid, labels, out):  # pragma: no cover - jit
    """8-connected components of `valid` within equal `labels` (union-find).

    ``out`` (int32, like `valid`): 0 where not valid, else 1, 2, ... in order
    of first appearance (row-major).
    """
    h, w = valid.shape
    parent = np.arange(h * w)
    for r in range(h):
        for c in range(w):
            if not valid[r, c]:
                continue
            i = r * w + c
            # Neighbours already visited: left, up-left, up, up-right
            for dr, dc in ((0, -1), (-1, -1), (-1, 0), (-1, 1)):
                rr = r + dr
                cc = c + dc
                if 0 <= rr and 0 <= cc < w and valid[rr, cc]:
                    if labels[rr, cc] == labels[r, c]:
                        a = _find(parent, i)
                        b = _find(parent, rr * w + cc)
                        if a != b:
                            parent[max(a, b)] = min(a, b)
    nxt = 0
    ids = np.zeros(h * w, np.int32)
    for r in range(h):
        for c in range(w):
            if not valid[r, c]:
                out[r, c] = 0
                continue
            root = _find(parent, r * w + c)
            if ids[root] == 0:
                nxt += 1
                ids[root] = nxt
            out[r, c] = ids[root]


@numba.njit(cache=True, nogil=True, parallel=True)
def nondegenerate(vertices, faces, rel, out):  # pragma: no cover - jit
    """out[f]: face f is finite and its doubled area exceeds rel * edge^2."""
    for f in numba.prange(faces.shape[0]):
        out[f] = _proper(vertices, faces[f, 0], faces[f, 1], faces[f, 2], rel)


@numba.njit(cache=True, nogil=True, parallel=True)
def corner_ids(valid, owner, remap, cid):  # pragma: no cover - jit
    """Vertex id of corner k of every valid pixel (centre grid, labels).

    Corner k of pixel (r, c) is grid corner (r + _SR[k], c + _SC[k]), where
    the pixel sits in slot (k + 2) % 4; its vertex is that slot's owner's,
    ``remap[4 * corner + owner]`` (remap: slot -> vertex number). -1 for
    pixels without depth.
    """
    h, w = valid.shape
    for r in numba.prange(h):
        for c in range(w):
            for k in range(4):
                if not valid[r, c]:
                    cid[r, c, k] = -1
                    continue
                i = r + _SR[k]
                j = c + _SC[k]
                slot = (i * (w + 1) + j) * 4 + owner[i, j, (k + 2) % 4]
                cid[r, c, k] = remap[slot]


@numba.njit(cache=True, nogil=True, parallel=True)
def finite_rows(p, out):  # pragma: no cover - jit
    """out[i] = all three coordinates of point p[i] are finite."""
    for i in numba.prange(p.shape[0]):
        out[i] = (
            math.isfinite(p[i, 0]) and math.isfinite(p[i, 1]) and math.isfinite(p[i, 2])
        )
