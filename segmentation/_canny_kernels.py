"""Compiled jump fields of :mod:`segmentation.canny_depth`.

The same arithmetic as the numpy forms there (``_pair_excess``,
``_pixel_field``), in float32, one pass over the image instead of a dozen:
C loops of the ``_reshadow_native`` extension module, which load in a
millisecond (no JIT's start-up in every process).
"""

from __future__ import annotations

import numpy as np

__all__ = ["pair_excess", "pixel_field", "largest_jump"]


def pair_excess(d, axis: int) -> np.ndarray:
    """``|d|`` less the same-direction slopes beside it along `axis`.

    `d` float32 (M, N); returns float32 (M, N).
    """
    import _reshadow_native

    d = np.ascontiguousarray(d, np.float32)
    out = np.empty(d.shape, np.float32)
    _reshadow_native.pair_excess(d, int(axis), out)
    return out


def pixel_field(d, ex, axis: int) -> np.ndarray:
    """Per pixel, the larger signed excess of the two pairs along `axis` it
    ends: float32, one longer than `ex` along `axis`."""
    import _reshadow_native

    d = np.ascontiguousarray(d, np.float32)
    ex = np.ascontiguousarray(ex, np.float32)
    shape = list(ex.shape)
    shape[axis] += 1
    out = np.empty(shape, np.float32)
    _reshadow_native.pixel_field(d, ex, int(axis), out)
    return out


def largest_jump(ld) -> float:
    """The largest pair excess over both axes of log depth `ld` (float32
    (M, N), NaN where no depth): at least 0."""
    import _reshadow_native

    return _reshadow_native.largest_jump(np.ascontiguousarray(ld, np.float32))
