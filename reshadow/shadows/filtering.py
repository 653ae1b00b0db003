"""Shadow-map filters that soften the binary map's hard edges (thesis 5.2).

The shadow map holds 1 where a pixel is lit and 0 where it is shadowed
(fractions in between for area lights); NaN marks pixels with no depth, which
are left out of every neighbour count and average.

* ``'box'``: the thesis' simple filter. Each pixel is darkened by the ratio of
  black to all neighbours in its (2w+1)^2 window: with four of eight
  neighbours black a white pixel drops to 50%.
* ``'weighted'``: the thesis' better one. 20% darker per black neighbour, so
  five black neighbours of eight make a white pixel black. For width w > 1 the
  rule keeps its shape: the darkening is the black ratio times 8/5, so that
  5/8 of the neighbourhood saturates, which is exactly 20% per neighbour at
  w = 1. Missing neighbours (no depth) scale the same way.
* ``'gaussian'``: OpenCV Gaussian blur of the map (normalized over pixels
  with depth), ksize 2w+1.
* ``'bilateral'``: edge-preserving blur guided by depth
  (``cv2.ximgproc.jointBilateralFilter``), so shadows do not bleed across
  depth discontinuities; without depth, ``cv2.bilateralFilter`` on the map.
* ``'none'``: the map unchanged.

The thesis filters darken white pixels only. For fractional maps this module
takes ``min(S, 1 - darkening)``: a pixel never ends lighter than it was, and
binary maps give exactly the thesis' values. Black counts are fractional
blackness sums (1 - S), which are the thesis' counts on binary maps.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from .._validation import validate_method

__all__ = ["filter_shadow_map", "FILTERS"]

FILTERS = ("weighted", "box", "gaussian", "bilateral", "none")

#: The weighted filter saturates (pixel fully black) when this fraction of
#: its neighbourhood is black: the thesis' 5 of 8 neighbours at width 1.
WEIGHTED_SATURATION = 5.0 / 8.0


def _neighbour_sums(values: np.ndarray, width: int) -> np.ndarray:
    """Sum over the (2w+1)^2 window minus the centre; zero outside the image."""
    import cv2

    k = 2 * width + 1
    kernel = np.ones((k, k), np.float32)
    kernel[width, width] = 0.0
    return cv2.filter2D(
        values.astype(np.float32), cv2.CV_32F, kernel, borderType=cv2.BORDER_CONSTANT
    )


def filter_shadow_map(
    shadow_map,
    *,
    kind: Literal["weighted", "box", "gaussian", "bilateral", "none"] = "weighted",
    width: int = 1,
    mask=None,
    depth=None,
    sigma_depth: float | None = None,
) -> np.ndarray:
    """Soften a shadow map (thesis section 5.2).

    Parameters
    ----------
    shadow_map : array_like of shape (M, N)
        1 lit, 0 shadowed; NaN where the receiver has no depth.
    kind : {'weighted', 'box', 'gaussian', 'bilateral', 'none'}, optional
        The filter (module docstring).
    width : int, optional
        Window half-width w >= 1: the window is (2w+1) x (2w+1).
    mask : ndarray of bool, shape (M, N), optional
        Pixels with depth; None: where `shadow_map` is finite.
    depth : ndarray of shape (M, N), optional
        Guide for 'bilateral' (+inf = no depth).
    sigma_depth : float, optional
        Depth difference that halves the bilateral weight; None: 5% of the
        median depth.

    Returns
    -------
    filtered : ndarray of float32, shape (M, N)
        Values in [0, 1]; NaN where `mask` is False.

    Raises
    ------
    ValueError
        If `shadow_map` is not 2-D, `width` < 1 or `kind` is unknown.

    Examples
    --------
    >>> import numpy as np
    >>> s = np.ones((3, 3), np.float32); s[0, :] = 0; s[1, 0] = 0
    >>> float(filter_shadow_map(s, kind="box")[1, 1])  # 4 of 8 black
    0.5
    >>> round(float(filter_shadow_map(s, kind="weighted")[1, 1]), 6)  # 1 - 4 * 20%
    0.2
    """
    kind = validate_method(kind, FILTERS, "kind")
    s = np.asarray(shadow_map)
    if s.ndim != 2 or s.size == 0:
        raise ValueError(
            f"`shadow_map` must be a non-empty 2-D array of shape (M, N), "
            f"got shape {s.shape}"
        )
    if int(width) != width or width < 1:
        raise ValueError(f"`width` must be an integer >= 1, got {width}")
    width = int(width)
    s = s.astype(np.float32, copy=False)
    valid = np.isfinite(s) if mask is None else np.asarray(mask, bool) & np.isfinite(s)
    if valid.shape != s.shape:
        raise ValueError(f"`mask` must have shape {s.shape}, got {valid.shape}")
    if kind == "none":
        # The clip below keeps NaN and maps +-inf to the bounds, which the
        # mask then makes NaN: what the general path gives, in two passes
        out = np.clip(s, 0.0, 1.0)
        out[~valid] = np.nan
        return out
    lit = np.where(valid, np.clip(s, 0.0, 1.0), 0.0).astype(np.float32)
    if kind in ("box", "weighted"):
        # Neighbour counts over pixels with depth only
        black = np.where(valid, 1.0 - lit, 0.0)
        nblack = _neighbour_sums(black, width)
        nvalid = _neighbour_sums(valid.astype(np.float32), width)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.where(nvalid > 0, nblack / np.maximum(nvalid, 1.0), 0.0)
        if kind == "weighted":
            ratio = np.minimum(1.0, ratio / WEIGHTED_SATURATION)
        out = np.minimum(lit, 1.0 - ratio)
    elif kind == "gaussian":
        import cv2

        k = 2 * width + 1
        num = cv2.GaussianBlur(lit * valid, (k, k), 0, borderType=cv2.BORDER_CONSTANT)
        den = cv2.GaussianBlur(
            valid.astype(np.float32), (k, k), 0, borderType=cv2.BORDER_CONSTANT
        )
        with np.errstate(invalid="ignore", divide="ignore"):
            out = np.where(den > 0, num / np.maximum(den, 1e-12), lit)
    else:
        out = _bilateral(lit, valid, width, depth, sigma_depth)
    out = np.clip(out, 0.0, 1.0).astype(np.float32)
    out[~valid] = np.nan
    return out


def _bilateral(lit, valid, width, depth, sigma_depth):
    import cv2

    d = 2 * width + 1
    sigma_space = float(width)
    if depth is None:
        return cv2.bilateralFilter(lit, d, 0.5, sigma_space)
    z = np.asarray(depth, np.float32)
    if z.shape != lit.shape:
        raise ValueError(f"`depth` must have shape {lit.shape}, got {z.shape}")
    good = valid & np.isfinite(z)
    if not good.any():
        return lit
    if sigma_depth is None:
        sigma_depth = 0.05 * float(np.median(z[good])) or 1.0
    # Pixels without depth get a guide far from every real depth: no weight
    far = float(z[good].max()) + 100.0 * sigma_depth
    guide = np.where(good, z, far).astype(np.float32)
    num = cv2.ximgproc.jointBilateralFilter(
        guide, (lit * valid).astype(np.float32), d, sigma_depth, sigma_space
    )
    den = cv2.ximgproc.jointBilateralFilter(
        guide, valid.astype(np.float32), d, sigma_depth, sigma_space
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 1e-6, num / np.maximum(den, 1e-6), lit)
