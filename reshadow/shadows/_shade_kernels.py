"""Compiled darkening of :func:`reshadow.shadows.apply_shadow` (numba).

The same arithmetic as its numpy form (double='channel' and 'none'), one
pass per pixel instead of a dozen passes over the image.
"""

import math

import numpy as np

from reshadow.jit import numba


@numba.njit(cache=True, parallel=True)
def darken(img, maps, wts, shadow, strength, channel, out, new):  # pragma: no cover
    """img (n, 4) float32, maps (L, n), wts (L,), shadow (n,) or empty.

    out (n, 4) float32: img with its colour scaled by 1 - strength * darken;
    new (n,) float32: max(old shadow, cast shadow). `channel`: darken only
    by the shadow not already in `shadow` (double='channel').
    """
    n = img.shape[0]
    for i in numba.prange(n):
        cast = 0.0
        for k in range(maps.shape[0]):
            m = maps[k, i]
            # Blackness per light: 1 - S, no depth = lit
            black = 1.0 - min(max(m, 0.0), 1.0) if math.isfinite(m) else 0.0
            cast += wts[k] * black
        cast = min(max(cast, 0.0), 1.0)
        old = 0.0
        if shadow.size:
            s = shadow[i]
            old = 0.0 if math.isnan(s) else (1.0 if s == math.inf else s)
            old = min(max(old, 0.0), 1.0)
        dark = max(0.0, cast - old) if channel else cast
        factor = np.float32(1.0 - strength * dark)
        for c in range(3):
            out[i, c] = img[i, c] * factor
        out[i, 3] = img[i, 3]
        new[i] = np.float32(max(old, cast))
