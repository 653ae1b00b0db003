"""Completion of surfaces hidden behind nearer regions, on this package's regions.

The completion itself is the core's (:mod:`reshadow.surface.hidden`, which
:func:`reshadow.surface.reconstruct` uses for ``hidden='extend'``): each
region is continued from its occluded edges behind the nearer regions that
hide part of it. Here the regions default to :func:`segmentation.segment_depth`
of the image.
"""

from __future__ import annotations

import numpy as np

from reshadow.surface import hidden as _hidden
from reshadow.surface.hidden import FIT_PIXELS, HIDDEN_MARGIN, OCCLUSION_RATIO
from reshadow.validation import check_depth

__all__ = ["complete_hidden", "HIDDEN_MARGIN", "OCCLUSION_RATIO", "FIT_PIXELS"]


def complete_hidden(
    depth,
    labels=None,
    *,
    reach: int | None = None,
    ratio: float = OCCLUSION_RATIO,
    margin: float = HIDDEN_MARGIN,
    fit_pixels: int = FIT_PIXELS,
):
    """Depth of the surfaces that nearer regions hide, continued from their edges.

    :func:`reshadow.surface.hidden.complete_hidden`, with the regions segmented
    here when `labels` is None.

    Parameters
    ----------
    depth : array_like of shape (M, N)
        Planar depth; +inf, NaN and 0 mean no depth.
    labels : ndarray of int, shape (M, N), optional
        Regions (0 = none). If None, :func:`segmentation.segment_depth` of
        `depth`.
    reach, ratio, margin, fit_pixels
        As for :func:`reshadow.surface.hidden.complete_hidden`.

    Returns
    -------
    hidden : ndarray of float32, shape (M, N)
        Depth of the hidden surface; +inf where there is none.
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
    z = check_depth(depth)
    if labels is None:
        from .regions import segment_depth

        labels = segment_depth(np.where(np.isfinite(z) & (z > 0), z, np.inf))
    return _hidden.complete_hidden(
        z, labels, reach=reach, ratio=ratio, margin=margin, fit_pixels=fit_pixels
    )
