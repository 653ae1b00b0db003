"""Depth fog (the thesis, appendix A.2).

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
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from .._instrument import count
from .._validation import float_type, validate_method
from ._common import _distance, _inputs

__all__ = ["FOG_MODES", "fog", "fog_fraction"]


FOG_MODES = ("exp", "exp2", "linear")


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
