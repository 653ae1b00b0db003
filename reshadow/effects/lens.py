"""Depth of field (the thesis, appendix A.2).

Depth of field (Potmesil & Chakravarty 1982)
    A thin lens of focal length ``F`` and f-number ``N`` focused at distance
    ``S`` images a point at distance ``D`` as a disc of diameter
    ``c = (F / N) * (F / (S - F)) * |D - S| / D`` on the film. The film is
    ``2 V tan(fov / 2)`` wide at the image distance ``V = F S / (S - F)``, so
    in pixels ``c = (F / N) |1/S - 1/D| f_px`` with ``f_px`` the focal length
    in pixels of the image's projection (``W / (2 tan(fov / 2))``): only
    ratios of scene units enter, and the camera gives the pixel size. ``D``
    is the distance along the optical axis (planar depth).

    :func:`depth_of_field` is a *gather*: the image is split into layers by
    signed circle of confusion (``sign(D - S)``: near and far of the focus
    plane), which orders them by depth; each layer's premultiplied colour is
    blurred with a disc of its radius (``cv2.filter2D``) and the layers are
    accumulated near to far, each adding only what the nearer ones left
    uncovered (alpha saturation, as the A-buffer does). A sharp foreground is
    therefore never blurred into a background layer, and a blurred
    foreground spreads over what lies behind it.
    :func:`depth_of_field_scatter` is the reference: every pixel splats its
    own disc, in depth order, with the same saturation.

    Both normalise by the kernel mass received: hidden surfaces are missing
    from a depth image, so next to a sharp foreground edge a blurred
    background receives only part of its weight; the result's alpha is
    ``A / min(1, S)`` (``A`` accumulated alpha, ``S`` summed splat weight,
    over all pixels including those with no depth) and its colour is the
    received colour scaled to that alpha: the background is extended under
    the foreground instead of going dark (P&C's "hidden surface" artefact).
"""

from __future__ import annotations

import math

import numpy as np

from .._instrument import count
from .._validation import check_depth, float_type
from ._common import _distance, _inputs, focal_length_pixels

__all__ = [
    "circle_of_confusion",
    "depth_of_field",
    "depth_of_field_scatter",
    "disc_kernel",
]


# --------------------------------------------------------------------------
# depth of field


def circle_of_confusion(
    depth,
    *,
    focal_length: float,
    fstop: float,
    focus: float,
    camera=None,
    focal_px: float | None = None,
) -> np.ndarray:
    """Signed circle-of-confusion diameter in pixels (thin lens, P&C 1982).

    Parameters
    ----------
    depth : array_like of shape (M, N)
        Depth in the camera's convention; +inf or NaN = none (infinitely far).
    focal_length : float
        Lens focal length ``F``, in scene units (0.05 for a 50 mm lens in a
        scene in metres).
    fstop : float
        f-number ``N`` (aperture diameter ``F / N``).
    focus : float
        Distance in focus ``S`` (scene units, along the optical axis), > F.
    camera : Camera, optional
        Gives the focal length in pixels and turns 'ray' depth into the
        distance along the axis.
    focal_px : float, optional
        Focal length in pixels when there is no camera (depth then planar).

    Returns
    -------
    coc : ndarray of float64, shape (M, N)
        ``(F / N) (1/S - 1/D) f_px``: negative nearer than the focus, positive
        beyond it (so it grows with depth); its magnitude is the diameter.

    Raises
    ------
    ValueError
        On a non-positive lens parameter, ``focus <= focal_length``, or
        neither `camera` nor `focal_px`.

    Examples
    --------
    >>> import numpy as np
    >>> c = circle_of_confusion(np.array([[2.0, 4.0, np.inf]]), focal_length=0.05,
    ...                         fstop=2.0, focus=4.0, focal_px=1000.0)
    >>> c.round(3).tolist()
    [[-6.25, 0.0, 6.25]]
    """
    for name, v in (("focal_length", focal_length), ("fstop", fstop)):
        if not (math.isfinite(float(v)) and float(v) > 0):
            raise ValueError(f"`{name}` must be a finite number > 0, got {v}")
    if not (math.isfinite(float(focus)) and float(focus) > float(focal_length)):
        raise ValueError(
            f"`focus` must be finite and greater than `focal_length` "
            f"({focal_length}), got {focus}"
        )
    z = check_depth(depth)
    if focal_px is None:
        if camera is None:
            raise ValueError("`circle_of_confusion` needs `camera` or `focal_px`")
        focal_px = focal_length_pixels(camera)
    d = _distance(z, camera, "planar")
    with np.errstate(divide="ignore"):
        inv = np.where(d > 0, 1.0 / d, np.inf)
    aperture = float(focal_length) / float(fstop)
    return aperture * (1.0 / float(focus) - inv) * float(focal_px)


def disc_kernel(radius: float) -> np.ndarray:
    """Normalised disc of pixels whose centres lie within `radius` of the middle.

    >>> (disc_kernel(1) * 5).round(6).tolist()
    [[0.0, 1.0, 0.0], [1.0, 1.0, 1.0], [0.0, 1.0, 0.0]]
    """
    r = max(float(radius), 0.0)
    n = int(math.floor(r))
    y, x = np.mgrid[-n : n + 1, -n : n + 1]
    # The 1e-9 keeps integer-radius rim pixels (x^2 + y^2 == r^2) inside
    k = (x * x + y * y <= r * r + 1e-9).astype(np.float32)
    return k / k.sum()


def _coc_radius(rgba, depth, camera, focal_px, lens, max_coc):
    img, z = _inputs(rgba, depth)
    coc = circle_of_confusion(z, camera=camera, focal_px=focal_px, **lens)
    max_coc = float(max_coc)
    if not max_coc > 0:
        raise ValueError(f"`max_coc` must be > 0, got {max_coc}")
    return img, z, np.clip(coc, -max_coc, max_coc) / 2.0


def _normalise(acc, alpha_acc, weight):
    """Final alpha ``A / min(1, S)`` and colour scaled to it (module docstring)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        alpha = np.clip(alpha_acc / np.clip(weight, 1e-12, 1.0), 0.0, 1.0)
        scale = np.where(alpha_acc > 0, alpha / alpha_acc, 0.0)
    out = acc * scale[..., None]
    out[..., 3] = alpha
    return out


def depth_of_field(
    rgba,
    depth,
    *,
    focal_length: float,
    fstop: float,
    focus: float,
    camera=None,
    focal_px: float | None = None,
    max_coc: float = 32.0,
    step: float = 1.0,
) -> np.ndarray:
    """Depth of field by a depth-ordered layered gather (module docstring).

    Parameters
    ----------
    rgba : array_like of shape (M, N, 4)
        Premultiplied colour and alpha.
    depth : array_like of shape (M, N)
        Depth; +inf or NaN = none (treated as infinitely far).
    focal_length, fstop, focus, camera, focal_px
        The lens and the pixel scale (:func:`circle_of_confusion`).
    max_coc : float, optional
        Largest circle-of-confusion diameter, in pixels (clipped beyond).
    step : float, optional
        Radius step between layers, in pixels: a pixel's radius is shared
        linearly between the two layers around it. Smaller is closer to the
        scatter reference and slower.

    Returns
    -------
    out : ndarray of shape (M, N, 4)
        Premultiplied, float32 (float64 for float64 input). Where every
        circle of confusion is under half a pixel the image comes back as a
        copy, unchanged.

    Examples
    --------
    >>> import numpy as np
    >>> c = np.zeros((9, 9, 4), np.float32); c[..., 3] = 1; c[4, 4, :3] = 1
    >>> z = np.full((9, 9), 8.0)
    >>> out = depth_of_field(c, z, focal_length=0.1, fstop=1.0, focus=4.0,
    ...                      focal_px=200.0)
    >>> round(float(out[..., 0].sum()), 4), float(out[4, 4, 0]) < 1
    (1.0, True)
    """
    img, z, r = _coc_radius(
        rgba, depth, camera, focal_px,
        dict(focal_length=focal_length, fstop=fstop, focus=focus), max_coc,
    )  # fmt: skip
    step = float(step)
    if not step > 0:
        raise ValueError(f"`step` must be > 0, got {step}")
    if float(np.abs(r).max()) < 0.5:
        return img.astype(float_type(img.dtype), copy=True)
    import cv2

    # Layers by signed radius: near (< 0) to far (> 0) is depth order
    t = r / step
    k0 = np.floor(t)
    w1 = t - k0
    src = np.concatenate(
        [img.astype(np.float32), np.ones(z.shape + (1,), np.float32)], axis=-1
    )
    acc = np.zeros(z.shape + (4,))
    alpha_acc = np.zeros(z.shape)
    weight = np.zeros(z.shape)
    for k in range(int(k0.min()), int(k0.max()) + 2):
        wk = np.where(k0 == k, 1.0 - w1, 0.0) + np.where(k0 + 1 == k, w1, 0.0)
        if not wk.any():
            continue
        # Blur of the layer's premultiplied colour, alpha and pixel mass
        layer = src * wk[..., None].astype(np.float32)
        blurred = cv2.filter2D(
            layer, -1, disc_kernel(abs(k) * step), borderType=cv2.BORDER_CONSTANT
        ).astype(np.float64)
        count("pixels_filtered", z.size)
        aw = blurred[..., 3]
        # Saturation: a layer fills only what nearer layers left uncovered
        with np.errstate(invalid="ignore", divide="ignore"):
            take = np.where(
                aw > 0, np.minimum(1.0, np.maximum(1.0 - alpha_acc, 0.0) / aw), 0.0
            )
        acc += take[..., None] * blurred[..., :4]
        alpha_acc += take * aw
        weight += blurred[..., 4]
    return _normalise(acc, alpha_acc, weight).astype(float_type(img.dtype))


def depth_of_field_scatter(
    rgba,
    depth,
    *,
    focal_length: float,
    fstop: float,
    focus: float,
    camera=None,
    focal_px: float | None = None,
    max_coc: float = 32.0,
) -> np.ndarray:
    """Reference depth of field: every pixel splats its disc, in depth order.

    Each pixel spreads its premultiplied colour evenly over the pixels of its
    own circle of confusion (:func:`disc_kernel` of its radius); splats are
    laid near to far, each filling only what nearer ones left uncovered, and
    the result is normalised as :func:`depth_of_field` is. Cost grows with
    the pixels times the disc areas: for test-size images.

    Parameters and returns are those of :func:`depth_of_field` (no `step`).
    """
    img, z, r = _coc_radius(
        rgba, depth, camera, focal_px,
        dict(focal_length=focal_length, fstop=fstop, focus=focus), max_coc,
    )  # fmt: skip
    h, w = z.shape
    # Depth order, near to far (no depth last)
    order = np.argsort(np.where(np.isfinite(z), z, np.inf), axis=None, kind="stable")
    rows, cols = np.divmod(order, w)
    colour = img.reshape(-1, 4).astype(np.float64)[order]
    radius = np.abs(r).reshape(-1)[order]
    acc = np.zeros((h, w, 4))
    alpha_acc = np.zeros((h, w))
    weight = np.zeros((h, w))
    _scatter(rows, cols, colour, radius, acc, alpha_acc, weight)
    count("pixels_filtered", z.size)
    return _normalise(acc, alpha_acc, weight).astype(float_type(img.dtype))


def _scatter_discs(rows, cols, colour, radius, acc, alpha_acc, weight):
    """Splat each source pixel's disc, sources in the order given (numba)."""
    h, w = weight.shape
    for i in range(len(rows)):
        r = radius[i]
        n = int(np.floor(r))
        rr = r * r + 1e-9
        npix = 0
        for dy in range(-n, n + 1):
            for dx in range(-n, n + 1):
                if dx * dx + dy * dy <= rr:
                    npix += 1
        wt = 1.0 / npix
        aw = wt * colour[i, 3]
        for dy in range(-n, n + 1):
            y = rows[i] + dy
            if y < 0 or y >= h:
                continue
            for dx in range(-n, n + 1):
                x = cols[i] + dx
                if x < 0 or x >= w or dx * dx + dy * dy > rr:
                    continue
                weight[y, x] += wt
                if aw <= 0:
                    continue
                # Saturation: fill only what nearer splats left uncovered
                take = min(1.0, max(1.0 - alpha_acc[y, x], 0.0) / aw)
                for c in range(4):
                    acc[y, x, c] += take * wt * colour[i, c]
                alpha_acc[y, x] += take * aw


_SCATTER = None


def _scatter(rows, cols, colour, radius, acc, alpha_acc, weight):
    global _SCATTER
    if _SCATTER is None:
        from ..jit import numba

        _SCATTER = numba.njit(cache=True)(_scatter_discs)
    _SCATTER(rows, cols, colour, radius, acc, alpha_acc, weight)
