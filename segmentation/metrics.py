"""Scores of a segmentation against ground-truth object ids.

All functions take two int label images of the same shape: the labels to
score and the truth (e.g. the ``id`` channel of the reference renderer).
Label 0 is "no object" in both and is never a region.

* :func:`region_iou`: for each true object, the intersection over union of
  the predicted region that matches it best.
* :func:`boundary_f_score`: precision and recall of the region boundaries
  within a pixel tolerance (the Berkeley segmentation benchmark's measure,
  with a distance transform in place of bipartite matching).
* :func:`segmentation_counts`: objects split into several regions (over-
  segmentation) and regions that hold several objects (under-segmentation).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "region_iou",
    "boundary_map",
    "boundary_f_score",
    "segmentation_counts",
    "score_segmentation",
    "contingency",
]


def _check_pair(labels, truth) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(labels)
    b = np.asarray(truth)
    for name, arr in (("labels", a), ("truth", b)):
        if arr.ndim != 2 or arr.size == 0:
            raise ValueError(
                f"`{name}` must be a non-empty 2-D array, got shape {arr.shape}"
            )
    if a.shape != b.shape:
        raise ValueError(
            f"`labels` and `truth` must have the same shape, got {a.shape} "
            f"and {b.shape}"
        )
    a = np.where(np.isfinite(a), a, 0) if a.dtype.kind == "f" else a
    b = np.where(np.isfinite(b), b, 0) if b.dtype.kind == "f" else b
    a = np.rint(a).astype(np.int64)
    b = np.rint(b).astype(np.int64)
    if (a < 0).any() or (b < 0).any():
        raise ValueError("labels must be >= 0 (0 = no object)")
    return a, b


def contingency(labels, truth):
    """Pixel counts of every (truth, label) pair.

    Returns
    -------
    t_ids, l_ids : ndarray of int64
        Sorted ids present in `truth` and `labels` (0 included).
    table : ndarray of int64, shape (len(t_ids), len(l_ids))
        ``table[i, j]`` = pixels with truth ``t_ids[i]`` and label ``l_ids[j]``.
    """
    a, b = _check_pair(labels, truth)
    t_ids, ti = np.unique(b.ravel(), return_inverse=True)
    l_ids, li = np.unique(a.ravel(), return_inverse=True)
    table = np.bincount(
        ti * len(l_ids) + li, minlength=len(t_ids) * len(l_ids)
    ).reshape(len(t_ids), len(l_ids))
    return t_ids, l_ids, table


def region_iou(labels, truth) -> dict[int, float]:
    """Best-match IoU of every true object.

    Parameters
    ----------
    labels, truth : array_like of int, shape (M, N)
        0 = no object.

    Returns
    -------
    iou : dict of int to float
        For each object id > 0 of `truth`: the largest ``|T & R| / |T | R|``
        over the regions R > 0 of `labels` (0.0 when no region overlaps it).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.array([[1, 1, 2, 2]]); l = np.array([[5, 5, 5, 7]])
    >>> region_iou(l, t)
    {1: 0.6666666666666666, 2: 0.5}
    """
    t_ids, l_ids, table = contingency(labels, truth)
    t_size = table.sum(1)
    l_size = table.sum(0)
    out: dict[int, float] = {}
    lpos = l_ids > 0
    for i, t in enumerate(t_ids):
        if t == 0:
            continue
        inter = table[i, lpos]
        union = t_size[i] + l_size[lpos] - inter
        out[int(t)] = float((inter / union).max()) if inter.size else 0.0
    return out


def boundary_map(labels, *, ignore_zero: bool = True) -> np.ndarray:
    """Pixels with a 4-neighbour of another label (both sides of the border).

    Parameters
    ----------
    labels : array_like of int, shape (M, N)
    ignore_zero : bool
        Borders against label 0 (no depth, no object) do not count: the
        depth itself gives them, so every method gets them right.

    Returns
    -------
    boundary : ndarray of bool, shape (M, N)
    """
    a = np.asarray(labels)
    if a.ndim != 2 or a.size == 0:
        raise ValueError(f"`labels` must be a non-empty 2-D array, got shape {a.shape}")
    out = np.zeros(a.shape, bool)
    for x, y, sx, sy in (
        (
            a[:, :-1],
            a[:, 1:],
            (slice(None), slice(None, -1)),
            (slice(None), slice(1, None)),
        ),
        (a[:-1], a[1:], (slice(None, -1), slice(None)), (slice(1, None), slice(None))),
    ):
        m = x != y
        if ignore_zero:
            m &= (x != 0) & (y != 0)
        out[sx] |= m
        out[sy] |= m
    return out


def _within(mask: np.ndarray, target: np.ndarray, tol: float) -> int:
    """Pixels of `mask` within `tol` (Euclidean pixels) of a `target` pixel."""
    import cv2

    if not mask.any():
        return 0
    if not target.any():
        return 0
    dist = cv2.distanceTransform(
        (~target).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE
    )
    return int(np.count_nonzero(dist[mask] <= tol))


def boundary_f_score(
    labels, truth, *, tolerance: float = 2.0, ignore_zero: bool = True
) -> tuple[float, float, float]:
    """Boundary precision, recall and F-score within `tolerance` pixels.

    Parameters
    ----------
    labels, truth : array_like of int, shape (M, N)
    tolerance : float
        A boundary pixel counts as found when a boundary pixel of the other
        image lies within this Euclidean distance.
    ignore_zero : bool
        See :func:`boundary_map`.

    Returns
    -------
    precision, recall, f : float
        Precision is 1 when `labels` has no boundary, recall 1 when `truth`
        has none; F is their harmonic mean (1 when both have none).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.zeros((4, 8), int) + 1; t[:, 4:] = 2
    >>> l = np.zeros((4, 8), int) + 1; l[:, 5:] = 2
    >>> boundary_f_score(l, t, tolerance=1)
    (1.0, 1.0, 1.0)
    >>> boundary_f_score(l, t, tolerance=0)
    (0.5, 0.5, 0.5)
    """
    a, b = _check_pair(labels, truth)
    if not (np.isfinite(tolerance) and tolerance >= 0):
        raise ValueError(f"`tolerance` must be >= 0, got {tolerance}")
    pb = boundary_map(a, ignore_zero=ignore_zero)
    tb = boundary_map(b, ignore_zero=ignore_zero)
    n_p, n_t = int(pb.sum()), int(tb.sum())
    if n_p == 0 and n_t == 0:
        return 1.0, 1.0, 1.0
    precision = 1.0 if n_p == 0 else _within(pb, tb, tolerance) / n_p
    recall = 1.0 if n_t == 0 else _within(tb, pb, tolerance) / n_t
    f = (
        0.0
        if precision + recall == 0
        else 2 * precision * recall / (precision + recall)
    )
    return float(precision), float(recall), float(f)


def segmentation_counts(labels, truth, *, min_fraction: float = 0.1) -> dict:
    """Over- and under-segmentation counts.

    Parameters
    ----------
    labels, truth : array_like of int, shape (M, N)
    min_fraction : float
        A region "holds" an object when at least this fraction of the
        object's pixels lie in it (so that a few boundary pixels given to the
        wrong side do not count).

    Returns
    -------
    counts : dict
        ``objects`` (true objects), ``regions`` (labelled regions),
        ``over`` (objects held by two or more regions), ``under`` (regions
        holding two or more objects), ``extra_regions`` (regions that hold
        no object at all: fragments).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.array([[1, 1, 1, 1, 2, 2]]); l = np.array([[1, 1, 3, 3, 3, 3]])
    >>> segmentation_counts(l, t)
    {'objects': 2, 'regions': 2, 'over': 1, 'under': 1, 'extra_regions': 0}
    """
    if not (0 < min_fraction <= 1):
        raise ValueError(f"`min_fraction` must be in (0, 1], got {min_fraction}")
    t_ids, l_ids, table = contingency(labels, truth)
    tpos, lpos = t_ids > 0, l_ids > 0
    sub = table[np.ix_(tpos, lpos)]
    t_size = np.maximum(table[tpos].sum(1), 1)
    holds = sub >= min_fraction * t_size[:, None]
    return {
        "objects": int(tpos.sum()),
        "regions": int(lpos.sum()),
        "over": int(np.count_nonzero(holds.sum(1) >= 2)),
        "under": int(np.count_nonzero(holds.sum(0) >= 2)),
        "extra_regions": int(np.count_nonzero(holds.sum(0) == 0)),
    }


def score_segmentation(labels, truth, *, tolerance: float = 2.0) -> dict:
    """Every score of this module in one flat dict (one table row).

    Returns
    -------
    scores : dict
        ``mean_iou``, ``min_iou``, ``iou`` (per object), ``precision``,
        ``recall``, ``f_score`` and the keys of :func:`segmentation_counts`.
    """
    iou = region_iou(labels, truth)
    p, r, f = boundary_f_score(labels, truth, tolerance=tolerance)
    vals = list(iou.values())
    return {
        "mean_iou": float(np.mean(vals)) if vals else 1.0,
        "min_iou": float(np.min(vals)) if vals else 1.0,
        "iou": iou,
        "precision": p,
        "recall": r,
        "f_score": f,
        **segmentation_counts(labels, truth),
    }
