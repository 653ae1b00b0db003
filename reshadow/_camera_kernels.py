"""Compiled per-pixel ray construction of :meth:`reshadow.camera.Camera.ndc_rays`.

The numpy form makes some twenty passes over arrays of a million rays or
more (each a memory round trip); this is the same arithmetic, in the same
order, in one pass per ray. The loops are C (the ``_reshadow_native``
extension module, built from ``reshadow/_native/``): they load in
milliseconds, where a JIT's kernels cost every process a compiler's start-up.
These entry points convert their array arguments; outputs are preallocated
C-contiguous float64 arrays.
"""

import _reshadow_native as _native
import numpy as np

__all__ = ["ndc_rays", "pixel_rays", "pixel_points", "points", "points_at",
           "kernel_rays", "extent_along"]  # fmt: skip


def _f64(x):
    return np.ascontiguousarray(x, np.float64)


def _i64(x):
    return np.ascontiguousarray(x, np.int64)


def ndc_rays(u, v, k0, ku, kv, wc, c, offset, origin, direction):
    """Rays through NDC (u[i], v[i]) into origin (n, 3), direction (n, 3).

    k0, ku, kv: the affine direction's vectors; wc, c: the camera-to-NDC
    matrix's W column and the matrix (4, 4); offset: False for a pinhole at
    the origin (`origin`, zeros on entry, is then not written).
    """
    _native.ndc_rays(_f64(u), _f64(v), _f64(k0), _f64(ku), _f64(kv), _f64(wc),
                     _f64(c), bool(offset), origin, direction)  # fmt: skip


def pixel_rays(width, height, shift, dx, dy, k0, ku, kv, wc, c, offset, origin,
               direction):  # fmt: skip
    """:func:`ndc_rays` of every pixel's sample point of a `width` x `height`
    image, row by row, each NDC made as Camera.pixel_ndc makes it
    (``((col + shift) + dx) / width`` ...); origin (zeros on entry, as
    :func:`ndc_rays`'), direction (h * w, 3)."""
    _native.pixel_rays(int(width), int(height), float(shift), float(dx),
                       float(dy), _f64(k0), _f64(ku), _f64(kv), _f64(wc), _f64(c),
                       bool(offset), origin, direction)  # fmt: skip


def pixel_points(width, height, shift, dx, dy, k0, ku, kv, wc, c, offset, depth,
                 planar, out):  # fmt: skip
    """:func:`points` of `depth` (h * w,) on the rays :func:`pixel_rays`
    makes, each made and used in one pass (no ray arrays); out (h * w, 3)."""
    _native.pixel_points(int(width), int(height), float(shift), float(dx),
                         float(dy), _f64(k0), _f64(ku), _f64(kv), _f64(wc), _f64(c),
                         bool(offset), _f64(depth), bool(planar), out)  # fmt: skip


def points(depth, origin, direction, planar, out):
    """out[i] = the point at depth[i] on ray i; NaN where it is not finite.

    depth (n,), origin and direction (n, 3), out (n, 3); `planar`: depth is
    the camera-space z (else the distance along the unit ray).
    """
    _native.points(_f64(depth), _f64(origin), _f64(direction), bool(planar), out)


def points_at(depth, rays, planar, rows, cols, out):
    """:func:`points` at pixels (rows[m], cols[m]) of `depth` (h, w) only.

    `rays`: the pixels' rays, :meth:`reshadow.camera.Camera.ray_source`'s
    (or its (origin, direction) arrays, (h * w, 3) row-major); out (n, 3).
    """
    _native.points_at(_f64(depth), kernel_rays(rays), bool(planar), _i64(rows),
                      _i64(cols), out)  # fmt: skip


def extent_along(depth, rays, planar, axis, zdeep=None):
    """(smallest, largest axis . p, largest |coordinate|) over the finite
    points at `depth` (h, w) on the pixels' `rays` (as :func:`points_at`'s),
    and with `zdeep` their rays' points at camera-space z = zdeep; (inf,
    -inf, 0) when there is none. `axis` (3,), or up to four axes (k, 3) in
    the same pass: then the smallest and largest are arrays (k,)."""
    ax = _f64(axis)
    axes = ax.reshape(-1, 3)
    out = np.empty(2 * len(axes) + 1)
    _native.extent_along(_f64(depth), kernel_rays(rays), bool(planar), axes,
                         np.nan if zdeep is None else float(zdeep), out)  # fmt: skip
    if ax.ndim == 1:
        return float(out[0]), float(out[1]), float(out[2])
    return out[0:-1:2], out[1:-1:2], float(out[-1])


def kernel_rays(rays) -> tuple:
    """`rays` as the kernels read them: arrays float64 and C-ordered."""
    if len(rays) == 2:
        return tuple(_f64(a).reshape(-1, 3) for a in rays)
    return tuple(rays)
