"""Compiled passes of :mod:`segmentation.creases` and
:mod:`segmentation.regions`: the surface's turn along an image axis and the
components of a graph, C loops of the ``_reshadow_native`` extension module
(no SciPy, no ``numpy.linalg``, no JIT to import).
"""

from __future__ import annotations

import numpy as np

__all__ = ["turn_excess", "crease_pixels", "crease_pixels_of_depth", "label_components"]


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
    return _creases(np.ascontiguousarray(points, np.float64), usable, angle)


def crease_pixels_of_depth(depth, camera, usable, angle: float) -> np.ndarray:
    """:func:`crease_pixels` of ``camera.points(depth)``, zero depth as none.

    The same answer bit for bit, without the (M, N, 3) float64 points (24
    bytes a pixel of fresh memory): the pass makes each row's points from
    the depth and the camera's rays (:meth:`reshadow.camera.Camera.ray_source`)
    as it reads them.

    Parameters
    ----------
    depth : array_like of shape (M, N)
        In `camera`'s depth convention; +inf, NaN and 0 mean no depth.
    camera : reshadow.camera.Camera
        Of shape (M, N).
    usable, angle
        As :func:`crease_pixels`.
    """
    z = np.asarray(depth)
    if z.shape != camera.shape:
        raise ValueError(
            f"`depth` has shape {z.shape}, expected {camera.shape} for this camera"
        )
    # float32 depth is read as it is (its float64 value, exactly, as
    # Camera.points converts it); anything else as float64
    z = np.ascontiguousarray(z, np.float32 if z.dtype == np.float32 else np.float64)
    rays = camera.ray_source() if z.size else ()
    return _creases((z, rays, camera.depth == "planar"), usable, angle)


def _creases(source, usable, angle: float) -> np.ndarray:
    import _reshadow_native

    ok = np.ascontiguousarray(usable, bool)
    out = np.empty(ok.shape, bool)
    _reshadow_native.crease_pixels(source, ok, float(angle), out)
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
