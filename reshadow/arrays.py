"""Array helpers shared by the core and the packages over it.

>>> import numpy as np
>>> from reshadow.arrays import nonzero_pixels
>>> rows, cols = nonzero_pixels(np.array([[False, True], [True, True]]))
>>> rows.tolist(), cols.tolist()
([0, 1, 1], [1, 0, 1])
"""

from __future__ import annotations

import numpy as np

__all__ = ["nonzero_pixels", "masked_rows", "pixel_values", "abs_max_rows"]


def nonzero_pixels(mask) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of a 2-D mask's True pixels, in row-major order.

    Parameters
    ----------
    mask : array_like of bool, shape (M, N)

    Returns
    -------
    rows, cols : ndarray of intp, shape (n,)
        ``np.nonzero(mask)``, values and dtype.
    """
    mask = np.asarray(mask, bool)
    if mask.ndim != 2:
        raise ValueError(f"`mask` must be 2-D, got shape {mask.shape}")
    # From the flat indices: numpy's nonzero of a 2-D array walks it with a
    # multi-index, several times slower than flatnonzero at image sizes
    flat = np.flatnonzero(mask)
    if mask.shape[1] == 0:
        return flat, flat.copy()
    return np.divmod(flat, mask.shape[1])


def masked_rows(a, mask) -> np.ndarray:
    """``a[mask]``: the rows of a grid at a mask's True pixels, row-major.

    Parameters
    ----------
    a : ndarray of shape (M, N, k)
    mask : array_like of bool, shape (M, N)

    Returns
    -------
    ndarray of shape (n, k), a's dtype
    """
    a = np.asarray(a)
    mask = np.asarray(mask, bool)
    if a.ndim != 3 or mask.shape != a.shape[:2]:
        raise ValueError(
            f"`a` must be (M, N, k) over `mask`'s (M, N), got {a.shape} and "
            f"{mask.shape}"
        )
    # By np.take at the flat indices: numpy's boolean indexing of the first
    # two axes of a 3-D array takes its general path, several times slower
    # at image sizes
    rows = a.reshape(a.shape[0] * a.shape[1], a.shape[2])
    return np.take(rows, np.flatnonzero(mask), axis=0)


def pixel_values(a, rows, cols, out=None) -> np.ndarray:
    """``a[rows, cols]``: a grid's values (M, N) or rows (M, N, k) at pixels.

    Parameters
    ----------
    a : ndarray of shape (M, N) or (M, N, k)
    rows, cols : ndarray of int, shape (n,)
        In range (not checked beyond numpy's own bounds check).
    out : ndarray of shape (n,) or (n, k), optional
        Filled instead of a new array (a's dtype).

    Returns
    -------
    ndarray of shape (n,) or (n, k), a's dtype
    """
    a = np.asarray(a)
    if a.ndim not in (2, 3):
        raise ValueError(f"`a` must be (M, N) or (M, N, k), got shape {a.shape}")
    if not a.flags.c_contiguous:
        # a broadcast or strided view: its flat form would be a copy
        got = a[rows, cols]
        if out is None:
            return got
        out[...] = got
        return out
    # By np.take at the flat indices: numpy's indexing by two index arrays
    # walks a multi-index iterator, several times slower at image sizes
    flat = np.asarray(rows, np.intp) * a.shape[1] + np.asarray(cols, np.intp)
    if a.ndim == 2:
        return np.take(a.reshape(-1), flat, out=out)
    return np.take(a.reshape(-1, a.shape[2]), flat, axis=0, out=out)


def abs_max_rows(a) -> np.ndarray:
    """``np.abs(a).max(-1)``: each row's largest magnitude, a (n, k), k >= 1.

    Column by column with ``np.maximum`` (exact, NaN propagating as the
    reduction does): numpy reduces a last axis of a few elements a row at a
    time, ten times slower.
    """
    a = np.asarray(a)
    if a.ndim != 2 or a.shape[1] == 0:
        raise ValueError(f"`a` must be (n, k) with k >= 1, got shape {a.shape}")
    out = np.abs(a[:, 0])
    for j in range(1, a.shape[1]):
        np.maximum(out, np.abs(a[:, j]), out=out)
    return out
