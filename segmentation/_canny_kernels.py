"""Compiled jump fields of :mod:`segmentation.canny_depth` (numba).

The same arithmetic as the numpy forms there (``_pair_excess``,
``_pixel_field``), in float32, one pass per image line instead of a dozen
passes over the image.
"""

import math

import numpy as np

from reshadow.jit import numba


@numba.njit(cache=True, parallel=True)
def pair_excess(d, out):  # pragma: no cover - jit
    """out[r, k] = |d[r, k]| less the same-direction slopes beside it (rows)."""
    rows, n = d.shape
    zero = np.float32(0.0)
    for r in numba.prange(rows):
        for k in range(n):
            a = d[r, k]
            b = d[r, k - 1] if k > 0 else np.float32(np.nan)
            f = d[r, k + 1] if k + 1 < n else np.float32(np.nan)
            # A neighbour of the opposite sign is no slope (0); NaN stays
            b = zero if b * a < 0 else abs(b)
            f = zero if f * a < 0 else abs(f)
            # A missing side stands in as the other; both missing: 0
            if math.isnan(b):
                b = f
            if math.isnan(f):
                f = b
            side = f if math.isnan(b) else (b if math.isnan(f) else max(b, f))
            if math.isnan(side):
                side = zero
            ex = abs(a) - side
            out[r, k] = zero if math.isnan(ex) else ex


@numba.njit(cache=True, parallel=True)
def pixel_field(d, ex, out):  # pragma: no cover - jit
    """out[r, i]: the larger signed excess of the pairs i - 1 and i (rows)."""
    rows, n = ex.shape
    zero = np.float32(0.0)
    for r in numba.prange(rows):
        lo = zero
        for i in range(n + 1):
            hi = zero
            if i < n and ex[r, i] > 0:
                # signed as the difference (a missing one counts as +0)
                s = d[r, i]
                hi = np.float32(math.copysign(ex[r, i], 0.0 if math.isnan(s) else s))
            out[r, i] = hi if abs(hi) >= abs(lo) else lo
            lo = hi
