"""Compiled kernels of the subsampled receiver pass and depth downsampling.

C loops of the ``_reshadow_native`` extension module (no JIT: the draft
preset's processes load neither numba nor its compiler). These entry points
convert their input arrays to the types the loops take; outputs are
preallocated by the callers (C-contiguous, of the documented types).
"""

from __future__ import annotations

import _reshadow_native as _native
import numpy as np

__all__ = ["upsample_fraction", "block_depth"]


def upsample_fraction(depth, ys, xs, step, coarse, depth_rel, spread, out, need,
                      todo=None):  # fmt: skip
    """Blocked fractions of a receiver grid from a subsampled grid's.

    `depth` (h, w) is the receivers' depth (not finite: no receiver; float32
    or float64, compared in its own precision), `coarse` (L, ys.size,
    xs.size) the fractions at pixels (ys[i], xs[j]) (every `step`-th row and
    column, and the last). Each pixel takes the bilinear mix of the samples
    around it where every sample of nonzero weight lies on its surface
    (depth within ``depth_rel`` per pixel of separation of the pixel's own)
    and their fractions differ by at most `spread` for every light.
    Elsewhere (a depth edge, a shadow edge) ``need`` is set and `out` left
    for the caller to compute exactly. Samples' own pixels take their values
    unchanged. `out` is float32 (L, h, w), `need` bool (h, w). With `todo`
    (bool (h, w); may be `need` itself) only its pixels are computed: the
    others' `out` and `need` are left as they are.
    """
    depth = np.asarray(depth)
    if depth.dtype != np.float32:
        depth = depth.astype(np.float64, copy=False)
    _native.upsample_fraction(
        np.ascontiguousarray(depth), np.ascontiguousarray(ys, np.int64),
        np.ascontiguousarray(xs, np.int64), int(step),
        np.ascontiguousarray(coarse, np.float64), float(depth_rel),
        float(spread), out, need, _ALL if todo is None else todo,
    )  # fmt: skip


#: `todo` of every pixel (no rows)
_ALL = np.zeros((0, 0), bool)


def block_depth(z, f, labels, out, lab):
    """Depth of each f x f block of `z` (:func:`..geometry.downsample_depth`).

    The harmonic mean of the block's finite depths (over the pixels of the
    label of its nearest pixel when `labels` is not empty), +inf unless at
    least half the block has depth. Pixels beyond the image count as no
    depth (label 0). `lab` gets each block's label; `out` is float32 and
    `lab` int64, both (ceil(h / f), ceil(w / f)).
    """
    _native.block_depth(
        np.ascontiguousarray(z, np.float32), int(f),
        np.ascontiguousarray(labels, np.int64), out, lab,
    )  # fmt: skip
