"""Compiled per-cell kernels of :mod:`reshadow.surface` (numba).

One pass per cell instead of numpy temporaries of shape (M, N, 4, 3): at
1080p those are hundreds of megabytes each and dominate the build time.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["keep_triangles", "gather_faces", "compact"]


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
                ux = vertices[a, 0] - vertices[m, 0]
                uy = vertices[a, 1] - vertices[m, 1]
                uz = vertices[a, 2] - vertices[m, 2]
                vx = vertices[b, 0] - vertices[m, 0]
                vy = vertices[b, 1] - vertices[m, 1]
                vz = vertices[b, 2] - vertices[m, 2]
                cx = uy * vz - uz * vy
                cy = uz * vx - ux * vz
                cz = ux * vy - uy * vx
                area2 = np.sqrt(cx * cx + cy * cy + cz * cz)
                e = max(ux * ux + uy * uy + uz * uz, vx * vx + vy * vy + vz * vz)
                dx, dy, dz = ux - vx, uy - vy, uz - vz
                e = max(e, dx * dx + dy * dy + dz * dz)
                # NaN/inf compare False: non-finite triangles are dropped too
                keep[r, c, k] = area2 > rel * e and np.isfinite(area2 + e)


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
