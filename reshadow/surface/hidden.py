"""Completion of surfaces hidden behind nearer regions of a depth image.

A depth image holds only the nearest surface along each ray: where a nearer
object covers part of a farther one (a sphere in front of a pillar), the
hidden part of the farther one is missing from the reconstruction and so
from the shadows it casts. The thesis (section 4.2.2) leaves this open: "it
would have to be determined if the rectangle was actually continuous behind
the sphere". This module makes that determination from the image alone.

A region (a label of the caller's segmentation, such as
:func:`segmentation.segment_depth`) is occluded where it meets a nearer
pixel across a depth jump: it is on the far side of an occluding edge (the
OCCLUDED class of :func:`segmentation.classify_edges`). Along
every image row and column, from each such edge, the region's inverse depth
(affine in the pixel coordinates on a plane seen with planar depth, so a
straight-line fit is exact there) is continued into the nearer pixels:

* **bridge**: where the region appears again on the other side of the run
  of nearer pixels (a pillar seen above and below a sphere), it is
  interpolated across between the line fits of both sides;
* **reach**: otherwise it is extrapolated from one side for at most `reach`
  pixels (by default as many as the region shows along that line), and
  never past the far edge of the run of nearer pixels: beyond it the
  region would be in view.

A continuation stops at the first pixel it would not lie behind (by
``HIDDEN_MARGIN``): hidden surface is always deeper than its occluder.
Where several estimates reach one pixel, a bridge beats a one-sided reach
and a shorter gap a longer one; where several regions reach one pixel the
nearest is kept (one hidden layer).

:func:`reshadow.surface.reconstruct` (``hidden='extend'``) reconstructs the
continuations; :func:`segmentation.completion.complete_hidden` segments the
image first where no labels are given.
"""

from __future__ import annotations

import numpy as np

from .._validation import check_depth

__all__ = ["complete_hidden", "HIDDEN_MARGIN", "OCCLUSION_RATIO", "FIT_PIXELS"]

#: A continuation must lie at least this relative depth behind each pixel it
#: passes under: 1 % keeps it off the occluder's own surface (its
#: reconstruction is piecewise linear between pixel centres, a fraction of a
#: percent off a curved silhouette at 320x240) so that it never shadows or
#: pierces the occluder.
HIDDEN_MARGIN = 0.01

#: A neighbour nearer by more than this depth ratio is an occluder: 5 %, the
#: segmentation's default depth ratio (:data:`segmentation.DEFAULT_RATIO`),
#: so that every label boundary it cuts at a jump counts.
OCCLUSION_RATIO = 1.05

#: Pixels of the region, back from the edge, that the line fit of its
#: inverse depth uses: enough to average out float32 depth noise, few
#: enough to stay on the facet next to the edge.
FIT_PIXELS = 6


def complete_hidden(
    depth,
    labels,
    *,
    reach: int | None = None,
    ratio: float = OCCLUSION_RATIO,
    margin: float = HIDDEN_MARGIN,
    fit_pixels: int = FIT_PIXELS,
):
    """Depth of the surfaces that nearer regions hide, continued from their edges.

    Parameters
    ----------
    depth : array_like of shape (M, N)
        Planar depth (ray depth works, less exactly: its inverse is not
        affine on a plane); +inf, NaN and 0 mean no depth.
    labels : ndarray of int, shape (M, N)
        Regions (0 = none): a continuation carries on one region behind
        pixels of others.
    reach : int, optional
        Longest one-sided continuation, in pixels, where the region does not
        appear on the far side of its occluder. None: as many pixels as the
        region shows along that line (what is hidden is taken to be no
        longer than what is seen). 0: bridges only.
    ratio : float, optional
        Depth ratio (> 1) above which a neighbour occludes.
    margin : float, optional
        Least relative depth by which a continuation lies behind each pixel
        it passes under (>= 0).
    fit_pixels : int, optional
        Pixels of each line fit (>= 1).

    Returns
    -------
    hidden : ndarray of float32, shape (M, N)
        Depth of the hidden surface; +inf where there is none. Wherever it
        is finite it exceeds `depth` by at least the factor ``1 + margin``.
    hidden_labels : ndarray of int32, shape (M, N)
        The region each hidden pixel continues; 0 where there is none.

    Raises
    ------
    ValueError
        If `depth` is not a non-empty 2-D array, `labels` does not match it,
        or a knob is out of range.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.full((1, 9), 4.0, np.float32); z[0, 3:6] = 1.0
    >>> lab = np.array([[1, 1, 1, 2, 2, 2, 1, 1, 1]])
    >>> hz, hl = complete_hidden(z, lab)
    >>> hz[0, 3:6].round(3).tolist(), hl[0].tolist()
    ([4.0, 4.0, 4.0], [0, 0, 0, 1, 1, 1, 0, 0, 0])
    """
    z = check_depth(depth).astype(np.float64)
    if not (np.isfinite(ratio) and ratio > 1):
        raise ValueError(f"`ratio` must be a finite number > 1, got {ratio}")
    if not (np.isfinite(margin) and margin >= 0):
        raise ValueError(f"`margin` must be a finite number >= 0, got {margin}")
    if int(fit_pixels) < 1:
        raise ValueError(f"`fit_pixels` must be >= 1, got {fit_pixels}")
    if reach is not None and int(reach) < 0:
        raise ValueError(f"`reach` must be >= 0 or None, got {reach}")
    valid = np.isfinite(z) & (z > 0)
    lab = np.asarray(labels)
    if lab.shape != z.shape:
        raise ValueError(f"`labels` has shape {lab.shape}, expected {z.shape}")
    lab = np.where(valid, lab, 0).astype(np.int64)
    # Inverse depth: affine along image lines on a plane; 0 = no depth
    w = np.zeros(z.shape)
    w[valid] = 1.0 / z[valid]
    out_w = np.zeros(z.shape)
    out_lab = np.zeros(z.shape, np.int64)
    out_kind = np.zeros(z.shape, np.int8)
    out_gap = np.zeros(z.shape, np.int64)
    # Compiled on first use, from numba's cache after that
    from ._hidden_kernels import scan_all

    # Scan every row and column from each occluded edge
    scan_all(
        w, lab, float(ratio), float(margin), int(fit_pixels),
        -1 if reach is None else int(reach), out_w, out_lab, out_kind, out_gap,
    )  # fmt: skip
    found = out_kind > 0
    hidden = np.full(z.shape, np.inf, np.float32)
    hidden[found] = 1.0 / out_w[found]
    # Hidden surface lies behind its occluder (the scanner's own test, kept
    # after the float32 rounding of the output)
    behind = hidden[found] > z[found] * (1.0 + margin) * (1 - 1e-6)
    if not behind.all():
        raise RuntimeError("hidden-surface completion produced a surface in front")
    return hidden, np.where(found, out_lab, 0).astype(np.int32)
