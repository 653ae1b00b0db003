"""Receiver sub-samples: supersampled pixels and antialiased shadow edges.

A pixel's blocked fraction from one ray through its centre is 0 or 1 for a
point light, so a shadow's outline is a staircase where a render (which
integrates each pixel's footprint) has fractions in between. Two ways to
integrate the footprint, both from the same sub-sample points:

* ``supersample = n``: n x n receiver points in every pixel;
* ``antialias = n``: n x n points only in the pixels where some light's
  fraction jumps by more than :data:`EDGE_JUMP` between neighbours (a
  shadow's edge crosses them), the rest keep their one centre ray. The
  outline is a curve, so at 1080p this is a few percent of the pixels.

Each sub-sample lies where the ray through its sub-pixel position meets the
pixel's tangent plane (:func:`subpixel_points`), so that it moves along the
surface even where the depth is sampled coarsely.
"""

from __future__ import annotations

import inspect

import numpy as np

from ..arrays import nonzero_pixels

__all__ = ["EDGE_JUMP", "JITTER_MAX_FOOTPRINT", "edge_pixels", "refine_edges",
           "subpixel_points"]  # fmt: skip

#: A jittered receiver point may move at most this many times the pixel's
#: footprint along its tangent plane; beyond, the plane is too oblique to
#: the ray (or its normal is a silhouette's) and the point keeps the pixel's
#: depth instead.
JITTER_MAX_FOOTPRINT = 4.0

#: A pixel is on a shadow's edge when some light's blocked fraction differs
#: by more than this across its 3 x 3 neighbourhood. A hard edge jumps by 1;
#: a penumbra wider than a few pixels changes by less between neighbours and
#: is already smooth (its area-light samples integrate it). 0.25 keeps the
#: sub-sampling to outlines whose step would show.
EDGE_JUMP = 0.25


def subpixel_points(camera, z, centre, nrm, off, pixels=None) -> np.ndarray:
    """Receiver points on rays through sub-pixel offset `off` (pixels).

    Parameters
    ----------
    camera : Camera
    z : ndarray of shape (M, N)
        The receiver's depth (camera convention).
    centre, nrm : ndarray of shape (M, N, 3)
        Each pixel's point and unit normal; with `pixels`, also (K, 3): those
        of the pixels only.
    off : (float, float)
        (dx, dy) in pixels, within [-0.5, 0.5].
    pixels : (rows, cols) of int arrays, optional
        Only these pixels; None: every pixel.

    Returns
    -------
    points : ndarray of float64, shape (M, N, 3), or (K, 3) with `pixels`
        Where the sub-pixel ray meets the pixel's tangent plane, when that
        lies within :data:`JITTER_MAX_FOOTPRINT` footprints of its centre;
        else the sub-pixel ray's point at the pixel's depth.
    """
    # One compiled pass per point; the sub-sample at the pixel's depth from
    # the same rays
    import _reshadow_native

    from .._camera_kernels import points

    if pixels is None:
        o, d = camera.rays(offsets=tuple(off))
        zz, cc, nn = z, centre, nrm
    else:
        rows, cols = pixels
        shift = 0.5 if camera.sampling == "center" else 0.0
        ndc = np.stack([(cols + shift + off[0]) / camera.width,
                        (rows + shift + off[1]) / camera.height], axis=-1)  # fmt: skip
        o, d = camera.ndc_rays(ndc)
        zz = z[rows, cols]
        cc = centre if centre.ndim == 2 else centre[rows, cols]
        nn = nrm if nrm.ndim == 2 else nrm[rows, cols]
    shape = o.shape
    o, d, cc, nn = (np.ascontiguousarray(x, np.float64).reshape(-1, 3)
                    for x in (o, d, cc, nn))  # fmt: skip
    flat = np.empty(o.shape)
    points(np.ascontiguousarray(zz, np.float64).ravel(), o, d,
           camera.depth == "planar", flat)  # fmt: skip
    out = np.empty(o.shape)
    # The compiled rule: the ray (o, d) meets the plane (cc, nn) at q, kept
    # within JITTER_MAX_FOOTPRINT times |flat - cc| of the centre, else flat
    _reshadow_native.jitter_points(flat, o, d, cc, nn, JITTER_MAX_FOOTPRINT, out)
    return out.reshape(shape)


def edge_pixels(fractions, *, jump: float = EDGE_JUMP) -> np.ndarray:
    """Pixels where some light's blocked fraction jumps across the 3 x 3.

    Parameters
    ----------
    fractions : ndarray of shape (L, M, N)
        Blocked fractions, NaN where the receiver has no depth.

    Returns
    -------
    edges : ndarray of bool, shape (M, N)
        False where the pixel has no depth.
    """
    import _reshadow_native

    f = np.ascontiguousarray(fractions, np.float32)
    edges = np.empty(f.shape[1:], bool)
    # One compiled pass: each light's largest less smallest value over the
    # 3 x 3 neighbourhood (its pixels with a value), in float32 as numpy's
    # form of the rule compares them
    _reshadow_native.range_edges(f, float(jump), edges)
    return edges


def refine_edges(fractions, receiver, z, backend, caster, lights, *, n: int,
                 samples: int, knobs: dict, ray: dict) -> np.ndarray:  # fmt: skip
    """Fractions with each shadow-edge pixel integrated over n x n points.

    Parameters
    ----------
    fractions : ndarray of shape (L, M, N)
        One ray a pixel (updated in place and returned).
    receiver : DepthImage
    z : ndarray of shape (M, N)
        The receiver's geometry depth.
    backend : module
        The shadow backend (:mod:`reshadow.shadows.backends`).
    caster : object
        The backend's caster.
    lights : sequence of Light
    n : int
        Sub-samples per axis.
    samples : int
        Rays per area light.
    knobs, ray : dict
        The backend's knobs, and the receiver's ray offsets and normals
        (each (M, N[, 3]) or absent).

    Returns
    -------
    fractions : ndarray of shape (L, M, N)
    """
    from ..camera import subsample_offsets
    from .backends.raycast import _DepthGrid

    rows, cols = nonzero_pixels(edge_pixels(fractions))
    if rows.size == 0:
        return fractions
    cam = receiver.camera
    # The edge pixels' points and normals only (the grid's, from the depth)
    grid = _DepthGrid(z, cam)
    if "normals" in ray:
        centre, nrm = grid.points_at(rows, cols), ray["normals"][rows, cols]
    else:
        centre, nrm = grid.frame_at(rows, cols)
    offsets = subsample_offsets(n)
    pts = np.stack([subpixel_points(cam, z, centre, nrm, off, (rows, cols))
                    for off in offsets])  # (S, K, 3)  # fmt: skip
    # The sub-samples are cast exactly: a receiver-density pass (one asked
    # for, or an area light's by default) would take the (S, K) stack of
    # them for an image and interpolate across it
    params = inspect.signature(backend.fraction).parameters
    knobs = {k: v for k, v in knobs.items() if k != "receiver_density"}
    if "receiver_density" in params:
        knobs["receiver_density"] = 1
    extra = {}
    if "normals" in params:
        extra["normals"] = np.broadcast_to(nrm, pts.shape)
    if "offset" in ray:
        extra["offset"] = np.broadcast_to(ray["offset"][rows, cols], pts.shape[:2])
    f = backend.fraction(pts, caster, lights, samples=samples, per_light=True,
                         **knobs, **extra)  # fmt: skip
    # (L, S, K): a sub-sample with no point (NaN) leaves the mean of the rest
    good = np.isfinite(f)
    hits = np.where(good, f, 0.0).sum(axis=1)
    m = good.sum(axis=1)
    sel = fractions[:, rows, cols]
    fractions[:, rows, cols] = np.where(m > 0, hits / np.maximum(m, 1), sel)
    return fractions
