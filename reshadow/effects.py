"""Depth effects: fog, depth of field and glow (thesis appendix A.2).

The thesis lists three uses of depth beyond compositing and gives no details
("documented elsewhere"); this module implements them from the originals and
says where it decides.

Fog (Duff 1985, "Compositing 3-D rendered images")
    Fog is a layer of colour ``C`` and opacity ``f(d)`` laid *over* each
    surface at distance ``d``. In premultiplied colour with coverage ``a`` the
    covered part of a pixel becomes ``rgb' = (1 - f) rgb + f a C`` and its
    alpha is unchanged: fog in front of the uncovered part is a matter for
    whatever lies behind it (another layer). ``background='none'`` (default)
    keeps it so: fogged layers still composite, and fogging each layer then
    compositing equals compositing then fogging wherever the nearer layer is
    opaque. ``background='fog'`` treats the uncovered part (and pixels with
    no depth) as infinitely far: it is filled with ``f(inf) C`` and alpha
    ``f(inf)`` (a final image in a fog that hides the sky).
    ``f`` is ``1 - exp(-density (d - near))`` ('exp'),
    ``1 - exp(-(density (d - near))^2)`` ('exp2') or ``(d - near) / (far -
    near)`` clipped to [0, 1] ('linear'), with ``f = 0`` nearer than `near`.
    The distance is the length of the eye ray (a fog is a medium the ray
    crosses) when the camera is known, else the stored depth.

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

Glow (the thesis: "glows around objects calculated from the depths")
    Emitting pixels (a mask, or luminance over a threshold) spread their
    colour in a Gaussian halo whose size is a world-space radius seen at the
    emitter's depth (``sigma = radius f_px / z``), and the halo lies at the
    emitter's depth: surfaces nearer than the emitter hide it, farther ones
    and the empty background receive it, and the emitters themselves glow
    whole (their own depth spread does not hide their halo). Emitters are
    binned by depth so that each bin is one blur. The glow is added light:
    colour grows, alpha is unchanged (premultiplied emission, as OpenEXR
    allows).
"""

from __future__ import annotations

import logging
import math
from typing import Literal

import numpy as np

from ._instrument import count
from ._validation import check_depth, check_rgba, float_type, validate_method

__all__ = [
    "FOG_MODES",
    "circle_of_confusion",
    "depth_of_field",
    "depth_of_field_scatter",
    "disc_kernel",
    "focal_length_pixels",
    "fog",
    "fog_fraction",
    "glow",
]

log = logging.getLogger(__name__)

FOG_MODES = ("exp", "exp2", "linear")


# --------------------------------------------------------------------------
# shared helpers


def _inputs(rgba, depth):
    z = check_depth(depth)
    img = check_rgba(rgba, z.shape)
    return img, z


def focal_length_pixels(camera) -> float:
    """Horizontal focal length of a perspective camera, in pixels.

    ``d(column) / d(x / z)`` of the camera's projection (the ``W / (2
    tan(fov / 2))`` of a pinhole look-at camera, but read from the matrices).

    Raises
    ------
    ValueError
        If the camera is not perspective.
    """
    # Perspective: pixel rays diverge (an orthographic camera's are parallel).
    # Camera.is_perspective tests the ray origins against 1e-9, which float32
    # matrices read from files miss by ~1e-7; the directions do not.
    _, d = camera.ndc_rays(np.array([[0.0, 0.0], [1.0, 1.0]]))
    if float(np.linalg.norm(d[0] - d[1])) < 1e-6:
        raise ValueError(
            "depth effects in pixels need a perspective camera (an orthographic "
            "one has no focal length); give `focal_px` instead"
        )
    ndc = camera.project(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]]))
    return float(abs(ndc[1, 0] - ndc[0, 0]) * camera.width)


def _distance(z, camera, kind: Literal["ray", "planar"]):
    """Distance per pixel from stored depth `z` (+inf where none)."""
    if camera is None:
        return z.astype(np.float64)
    if camera.shape != z.shape:
        raise ValueError(
            f"`depth` has shape {z.shape}, expected {camera.shape} for the camera"
        )
    if (kind == "ray" and camera.depth == "ray") or (
        kind == "planar" and camera.depth == "planar"
    ):
        return z.astype(np.float64)
    p = camera.points(z)
    d = np.linalg.norm(p, axis=-1) if kind == "ray" else p[..., 2]
    return np.where(np.isfinite(z), d, np.inf)


def _luminance(rgb):
    # Rec. 709 weights: the usual luminance of linear scene-referred colour
    return rgb @ np.array([0.2126, 0.7152, 0.0722], rgb.dtype)


# --------------------------------------------------------------------------
# fog


def fog_fraction(
    distance,
    *,
    density: float | None = None,
    near: float = 0.0,
    far: float | None = None,
    mode: Literal["exp", "exp2", "linear"] = "exp",
) -> np.ndarray:
    """Opacity of the fog in front of each distance (0 clear .. 1 opaque).

    Parameters
    ----------
    distance : array_like
        Distances (+inf: infinitely far).
    density : float, optional
        'exp' and 'exp2' only. If None, the fog is half opaque at the median
        finite distance.
    near : float, optional
        No fog nearer than this.
    far : float, optional
        'linear' only: fully opaque from here on. If None, the largest finite
        distance.
    mode : {'exp', 'exp2', 'linear'}, optional

    Returns
    -------
    f : ndarray of float64, same shape as `distance`

    Examples
    --------
    >>> import numpy as np
    >>> fog_fraction(np.array([0.0, 1.0, np.inf]), density=np.log(2)).round(3).tolist()
    [0.0, 0.5, 1.0]
    """
    mode = validate_method(mode, FOG_MODES, "mode")
    d = np.asarray(distance, np.float64)
    finite = d[np.isfinite(d)]
    near = float(near)
    beyond = np.maximum(np.where(np.isnan(d), np.inf, d) - near, 0.0)
    if mode == "linear":
        if far is None:
            far = float(finite.max()) if finite.size else near + 1.0
        far = float(far)
        if not far > near:
            raise ValueError(f"`far` must be greater than `near` ({near}), got {far}")
        return np.clip(beyond / (far - near), 0.0, 1.0)
    if density is None:
        ref = float(np.median(finite)) - near if finite.size else 0.0
        ref = ref if ref > 0 else 1.0
        # Half opaque at the median distance: exp(-k ref) = 1/2 (exp2: squared)
        density = math.log(2) / ref if mode == "exp" else math.sqrt(math.log(2)) / ref
    density = float(density)
    if not (density >= 0 and math.isfinite(density)):
        raise ValueError(f"`density` must be a finite number >= 0, got {density}")
    if density == 0:
        return np.zeros_like(beyond)
    with np.errstate(invalid="ignore", over="ignore"):
        x = density * beyond
        return -np.expm1(-(x if mode == "exp" else x * x))


def fog(
    rgba,
    depth,
    *,
    color=(0.5, 0.5, 0.5),
    density: float | None = None,
    near: float = 0.0,
    far: float | None = None,
    mode: Literal["exp", "exp2", "linear"] = "exp",
    background: Literal["none", "fog"] = "none",
    camera=None,
) -> np.ndarray:
    """Fog from depth (Duff 1985): fog colour laid over each surface.

    Parameters
    ----------
    rgba : array_like of shape (M, N, 4)
        Premultiplied colour and alpha.
    depth : array_like of shape (M, N)
        Depth; +inf or NaN = none.
    color : (3,) floats, optional
        Fog colour (linear).
    density, near, far, mode
        As :func:`fog_fraction`.
    background : {'none', 'fog'}, optional
        What the uncovered part of a pixel (``1 - alpha``, all of a pixel
        with no depth) gets: 'none' nothing (the result stays a layer to
        composite), 'fog' the fog seen to infinity (module docstring).
    camera : Camera, optional
        The image's camera: the fog distance is then the eye-ray length
        (converted from planar depth); None uses the depth values.

    Returns
    -------
    out : ndarray of shape (M, N, 4)
        Premultiplied, float32 (float64 for float64 input).

    Examples
    --------
    >>> import numpy as np
    >>> c = np.zeros((1, 2, 4)); c[..., 3] = 1.0
    >>> z = np.array([[0.0, 1.0]])
    >>> fog(c, z, color=(1, 1, 1), density=np.log(2))[0, :, 0].round(3).tolist()
    [0.0, 0.5]
    """
    background = validate_method(background, ("none", "fog"), "background")
    img, z = _inputs(rgba, depth)
    col = np.asarray(color, np.float64).reshape(-1)
    if col.shape != (3,):
        raise ValueError(f"`color` must have 3 values, got {col.size}")
    # Distance, then fog opacity in front of each surface
    f = fog_fraction(
        _distance(z, camera, "ray"), density=density, near=near, far=far, mode=mode
    )
    f = np.where(np.isfinite(z), f, 0.0)
    a = img[..., 3].astype(np.float64)
    out = img.astype(np.float64)
    # Fog over the covered part: rgb (1 - f) + f a C, alpha unchanged
    out[..., :3] = out[..., :3] * (1.0 - f)[..., None] + (f * a)[..., None] * col
    if background == "fog":
        f_inf = float(
            fog_fraction(
                np.array([np.inf]), density=density, near=near, far=far, mode=mode
            )[0]
        )
        # The uncovered part sees fog to infinity
        rest = (1.0 - np.clip(a, 0.0, 1.0)) * f_inf
        out[..., :3] += rest[..., None] * col
        out[..., 3] += rest
    count("pixels_filtered", z.size)
    return out.astype(float_type(img.dtype))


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
        import numba

        _SCATTER = numba.njit(cache=True)(_scatter_discs)
    _SCATTER(rows, cols, colour, radius, acc, alpha_acc, weight)


# --------------------------------------------------------------------------
# glow


def glow(
    rgba,
    depth,
    *,
    radius: float | None = None,
    radius_px: float | None = None,
    intensity: float = 1.0,
    threshold: float | None = None,
    mask=None,
    color=None,
    camera=None,
    focal_px: float | None = None,
    bins: int = 8,
) -> np.ndarray:
    """A glow around objects from their depths (module docstring).

    Parameters
    ----------
    rgba : array_like of shape (M, N, 4)
        Premultiplied colour and alpha.
    depth : array_like of shape (M, N)
        Depth; +inf or NaN = none.
    radius : float, optional
        Halo size (Gaussian sigma) in scene units at the emitter: shrinks
        with distance. Needs `camera` or `focal_px`.
    radius_px : float, optional
        Halo size in pixels whatever the depth. If both are None, 1 % of the
        image diagonal.
    intensity : float, optional
        Scale of the emitted colour.
    threshold : float, optional
        Pixels emit where their luminance (un-premultiplied) reaches this.
        None: every pixel with depth emits (or those of `mask`).
    mask : array_like of shape (M, N), optional
        Emission weight per pixel (0..1), e.g. one layer's or object's
        pixels; combined with `threshold`.
    color : (3,) floats, optional
        Tint of the glow; None: the emitters' own colour.
    camera : Camera, optional
        Gives the pixel scale for `radius` and the planar depth.
    focal_px : float, optional
        Focal length in pixels when there is no camera.
    bins : int, optional
        Emitter depth bins (one blur each).

    Returns
    -------
    out : ndarray of shape (M, N, 4)
        Colour with the glow added; alpha unchanged.

    Examples
    --------
    >>> import numpy as np
    >>> c = np.zeros((9, 9, 4), np.float32); c[4, 4] = 1
    >>> z = np.full((9, 9), np.inf); z[4, 4] = 5.0
    >>> out = glow(c, z, radius_px=1.0)
    >>> float(out[4, 5, 0]) > 0, float(out[4, 5, 3])
    (True, 0.0)
    """
    import cv2

    img, z = _inputs(rgba, depth)
    if int(bins) != bins or bins < 1:
        raise ValueError(f"`bins` must be an integer >= 1, got {bins}")
    a = img[..., 3].astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        straight = np.where(a[..., None] > 0, img[..., :3] / a[..., None], 0.0)
    emit = np.isfinite(z).astype(np.float64)
    if mask is not None:
        m = np.asarray(mask, np.float64)
        if m.shape != z.shape:
            raise ValueError(f"`mask` must have shape {z.shape}, got {m.shape}")
        emit = emit * np.clip(np.nan_to_num(m), 0.0, 1.0)
    if threshold is not None:
        emit = emit * (_luminance(straight) >= float(threshold))
    source = img[..., :3].astype(np.float64) * float(intensity)
    if color is not None:
        tint = np.asarray(color, np.float64).reshape(-1)
        if tint.shape != (3,):
            raise ValueError(f"`color` must have 3 values, got {tint.size}")
        source = a[..., None] * tint * float(intensity)
    source = source * emit[..., None]
    out = img.astype(np.float64)
    if not emit.any():
        return out.astype(float_type(img.dtype))
    dz = _distance(z, camera, "planar")
    if radius is not None:
        if focal_px is None:
            if camera is None:
                raise ValueError("`radius` in scene units needs `camera` or `focal_px`")
            focal_px = focal_length_pixels(camera)
    elif radius_px is None:
        radius_px = 0.01 * math.hypot(*z.shape)
    # Emitter depth bins (quantiles), each blurred once at its depth
    ze = dz[emit > 0]
    edges = np.unique(np.quantile(ze, np.linspace(0, 1, int(bins) + 1)))
    which = np.clip(np.searchsorted(edges, dz, side="right") - 1, 0, len(edges) - 2)
    if len(edges) == 1:
        which = np.zeros(z.shape, int)
    for b in range(max(len(edges) - 1, 1)):
        sel = (emit > 0) & (which == b)
        if not sel.any():
            continue
        zb = dz[sel]
        sigma = (
            float(radius) * float(focal_px) / float(np.median(zb))
            if radius is not None
            else float(radius_px)
        )
        sigma = max(sigma, 1e-3)
        # Gaussian halo of the bin's emission, cut off at 3 sigma
        k = 2 * int(math.ceil(3 * sigma)) + 1
        halo = cv2.GaussianBlur(
            (source * sel[..., None]).astype(np.float32),
            (k, k),
            sigma,
            borderType=cv2.BORDER_CONSTANT,
        )
        count("pixels_filtered", z.size)
        # Hidden where a surface other than an emitter is nearer than the
        # bin's nearest emitter (the emitters themselves always glow: their
        # own depth bins would otherwise leave rings on a curved emitter)
        seen = (dz >= float(zb.min())) | (emit > 0)
        out[..., :3] += halo * seen[..., None]
    return out.astype(float_type(img.dtype))
