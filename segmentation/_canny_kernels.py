"""Compiled jump fields of :mod:`segmentation.canny_depth`.

The same arithmetic as the numpy forms there (``_pair_excess``,
``_pixel_field``), in float32, one pass over the image instead of a dozen:
C loops of the ``_reshadow_native`` extension module, which load in a
millisecond (no JIT's start-up in every process).
"""

from __future__ import annotations

import numpy as np

__all__ = ["pair_excess", "pixel_field", "largest_jump", "jump_fields", "near_far"]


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


def largest_jump(ld, *, plain: bool = False) -> float:
    """The largest pair excess over both axes of log depth `ld` (float32
    (M, N), NaN where no depth; with `plain`, the log of the depth itself,
    not finite where no depth): at least 0."""
    import _reshadow_native

    return _reshadow_native.largest_jump(
        np.ascontiguousarray(ld, np.float32), bool(plain)
    )


def jump_fields(ld, scale: float):
    """(ex, ey, gx, gy) of log depth `ld` (float32 (M, N), M, N >= 2):
    the pair excesses of its row and column differences and the int16
    gradients Canny reads, each per-pixel field times `scale` rounded and
    clipped, in two passes (no difference or field arrays)."""
    import _reshadow_native

    ld = np.ascontiguousarray(ld, np.float32)
    h, w = ld.shape
    ex = np.empty((h, w - 1), np.float32)
    ey = np.empty((h - 1, w), np.float32)
    gx, gy = np.empty((h, w), np.int16), np.empty((h, w), np.int16)
    _reshadow_native.jump_fields(ld, float(scale), ex, ey, gx, gy)
    return ex, ey, gx, gy


def near_far(ld, ex, ey, edges, valid, strong: float):
    """(occluding, occluded) bool (M, N): the near and far ends of the
    jumps of :class:`segmentation.canny_depth._Jumps` (its ``_near_far``),
    in one pass."""
    import _reshadow_native

    ld = np.ascontiguousarray(ld, np.float32)
    occluding, occluded = np.empty(ld.shape, bool), np.empty(ld.shape, bool)
    _reshadow_native.near_far(
        ld, np.ascontiguousarray(ex, np.float32), np.ascontiguousarray(ey, np.float32),
        np.ascontiguousarray(edges, bool), np.ascontiguousarray(valid, bool),
        float(strong), occluding, occluded,
    )  # fmt: skip
    return occluding, occluded
