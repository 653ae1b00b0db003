"""Compiled per-pixel ray construction of :meth:`reshadow.camera.Camera.ndc_rays`.

The numpy form makes some twenty passes over arrays of a million rays or
more (each a memory round trip); this is the same arithmetic, in the same
order, in one pass per ray.
"""

import math

import numba
import numpy as np


@numba.njit(cache=True, parallel=True)
def ndc_rays(u, v, k0, ku, kv, wc, c, offset, origin, direction):
    """Rays through NDC (u[i], v[i]) into origin (n, 3), direction (n, 3).

    k0, ku, kv: the affine direction's vectors; wc, c: the camera-to-NDC
    matrix's W column and the matrix (4, 4); offset: False for a pinhole at
    the origin (origins stay 0).
    """
    a0, a1 = c[0, 0], c[1, 0]
    b0, b1 = c[0, 1], c[1, 1]
    for i in numba.prange(u.size):
        ui, vi = u[i], v[i]
        dx = k0[0] + ui * ku[0] + vi * kv[0]
        dy = k0[1] + ui * ku[1] + vi * kv[1]
        dz = k0[2] + ui * ku[2] + vi * kv[2]
        front = dx * wc[0] + dy * wc[1]
        front += dz * wc[2]
        s = math.copysign(math.sqrt(dx * dx + dy * dy + dz * dz), front)
        direction[i, 0] = dx / s
        direction[i, 1] = dy / s
        direction[i, 2] = dz / s
        ox = 0.0
        oy = 0.0
        if offset:
            d1 = c[3, 0] - ui * c[3, 3]
            d2 = c[3, 1] - vi * c[3, 3]
            n1x, n1y = a0 - ui * wc[0], a1 - ui * wc[1]
            n2x, n2y = b0 - vi * wc[0], b1 - vi * wc[1]
            det = n1x * n2y - n1y * n2x
            if det != 0:
                ox = (-d1 * n2y + d2 * n1y) / det
                oy = (-d2 * n1x + d1 * n2x) / det
        origin[i, 0] = ox
        origin[i, 1] = oy
        origin[i, 2] = 0.0


@numba.njit(inline="always")
def point_at(depth, origin, direction, planar, r, c, out, m):  # pragma: no cover
    """out[m] = the point of pixel (r, c), as :func:`points` computes it.

    `depth` (h, w); `origin`, `direction` (h * w, 3), row-major.
    """
    i = r * depth.shape[1] + c
    z = depth[r, c]
    if not math.isfinite(z):
        out[m, 0] = out[m, 1] = out[m, 2] = np.nan
        return
    t = (z - origin[i, 2]) / direction[i, 2] if planar else z
    for k in range(3):
        out[m, k] = origin[i, k] + t * direction[i, k]


@numba.njit(cache=True, parallel=True)
def points(depth, origin, direction, planar, out):
    """out[i] = the point at depth[i] on ray i; NaN where it is not finite.

    depth (n,), origin and direction (n, 3), out (n, 3); `planar`: depth is
    the camera-space z (else the distance along the unit ray).
    """
    row = depth.reshape(1, depth.size)  # one image row: pixel i is ray i
    for i in numba.prange(depth.size):
        point_at(row, origin, direction, planar, 0, i, out, i)


@numba.njit(cache=True, parallel=True)
def points_at(depth, origin, direction, planar, rows, cols, out):
    """:func:`points` at pixels (rows[m], cols[m]) only, into out (n, 3)."""
    for m in numba.prange(rows.size):
        point_at(depth, origin, direction, planar, rows[m], cols[m], out, m)


def warm():
    """Compile (or load from the cache) the kernel's one signature."""
    o, d = np.zeros((1, 3)), np.zeros((1, 3))
    one = np.zeros(1)
    ndc_rays(one, one, np.ones(3), np.ones(3), np.ones(3), np.ones(3), np.eye(4),
             False, o, d)  # fmt: skip
