"""Compiled passes of :mod:`segmentation.creases` and
:mod:`segmentation.regions`: the surface's turn along an image axis and the
components of a graph, C loops of the ``_reshadow_native`` extension module
(no SciPy, no ``numpy.linalg``, no JIT to import).
"""

from __future__ import annotations

import numpy as np

__all__ = ["turn_excess", "crease_pixels", "label_components"]


def turn_excess(points, usable, axis: int) -> np.ndarray:
    """How much more the surface turns at each pixel than two pixels beside it.

    Parameters
    ----------
    points : array_like of float64, shape (M, N, 3)
        Camera-space points of the pixels.
    usable : array_like of bool, shape (M, N)
        Pixels whose points may take part in a turn.
    axis : {0, 1}
        Down the columns (0) or along the rows (1).

    Returns
    -------
    excess : ndarray of float32, shape (M, N)
        Degrees, as :func:`segmentation.creases._turn_excess` defines them.
    """
    import _reshadow_native

    p = np.ascontiguousarray(points, np.float64)
    ok = np.ascontiguousarray(usable, bool)
    out = np.empty(ok.shape, np.float32)
    _reshadow_native.turn_excess(p, ok, int(axis), out)
    return out


def crease_pixels(points, usable, angle: float) -> np.ndarray:
    """Usable pixels whose turn excess along an axis is a crease.

    Parameters
    ----------
    points : array_like of float64, shape (M, N, 3)
        Camera-space points of the pixels.
    usable : array_like of bool, shape (M, N)
        Pixels that may take part in a turn (those whose points are not
        finite are left out as well).
    angle : float
        Degrees of turn excess (:func:`turn_excess`) that make a crease.

    Returns
    -------
    creases : ndarray of bool, shape (M, N)
        Usable pixels with finite points whose excess along the rows or the
        columns exceeds `angle` and is a maximum along that axis: larger
        than the excess before, at least the one after (0 past the border).
    """
    import _reshadow_native

    p = np.ascontiguousarray(points, np.float64)
    ok = np.ascontiguousarray(usable, bool)
    out = np.empty(ok.shape, bool)
    _reshadow_native.crease_pixels(p, ok, float(angle), out)
    return out


def label_components(a, b, n: int) -> np.ndarray:
    """Connected components of the undirected graph with edges ``(a[k], b[k])``.

    Parameters
    ----------
    a, b : array_like of int, shape (E,)
        Edge ends, node numbers in ``[0, n)``.
    n : int
        Number of nodes.

    Returns
    -------
    comp : ndarray of int64, shape (n,)
        Each node's component, numbered by the smallest node in it (so
        components keep the order of their first nodes, as SciPy's
        ``connected_components`` numbers them).

    Raises
    ------
    IndexError
        If a node number is outside ``[0, n)``.
    """
    import _reshadow_native

    a = np.ascontiguousarray(a, np.int64).ravel()
    b = np.ascontiguousarray(b, np.int64).ravel()
    if a.shape != b.shape:
        raise ValueError(f"`a` and `b` must have one length, got {a.size} and {b.size}")
    out = np.empty(int(n), np.int64)
    _reshadow_native.label_components(a, b, out)
    return out
