"""Depth edges told apart: jumps (occlusion boundaries) from creases
(:func:`classify_edges`), a crease being where the surface turns by more
than an angle between neighbouring camera-space points.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from .canny_depth import EdgeClass, _Jumps

__all__ = ["classify_edges", "DEFAULT_CREASE_ANGLE"]


#: Degrees the surface must turn at a pixel, in excess of its turn two pixels
#: to either side (see _turn_excess), to be a crease (HIGH_CURVATURE). Smooth
#: surfaces have an excess near 0 or below (a sphere's turn grows gradually
#: towards its silhouette); a box edge or a prism ridge has 45 to 90.
DEFAULT_CREASE_ANGLE = 20.0


def _points_camera(z: np.ndarray, camera):
    """`camera`, or where it is None the image-space stand-in for `z`."""
    from reshadow.camera import Camera

    if camera is not None:
        return camera
    # Image-space stand-in: a pinhole with focal length = the larger image
    # side (a ~53 degree field), planar depth. Angles between normals do
    # not depend on the depth's scale, only roughly on this focal length.
    h, w = z.shape
    f = float(max(h, w))
    return Camera.from_intrinsics(f, f, (w - 1) / 2, (h - 1) / 2, w, h)


def _turn_excess(points: np.ndarray, usable: np.ndarray, axis: int) -> np.ndarray:
    """How much more the surface turns at each pixel than just beside it.

    With tangents ``t_k = P[k+1] - P[k]`` along `axis`, the turn at k is the
    angle between ``t_{k-1}`` and ``t_{k+1}``: the tangent ``t_k`` that may
    straddle a crease is skipped, so a crease anywhere between pixels k and
    k+1 shows its full angle. Its excess over the turns two pixels before
    and after (:func:`~segmentation.canny_depth._excess`) is what makes a crease: a
    curved surface
    turns about as much everywhere (a sphere near its silhouette turns fast,
    but gradually), a crease turns at one place. Degrees, at pixel k; 0
    where any of the pixels k-1 .. k+2 is not `usable`.
    """
    from ._segment_kernels import turn_excess

    return turn_excess(points, usable, axis)


def _crease_pixels(z: np.ndarray, camera, usable: np.ndarray, angle: float):
    """Usable pixels whose turn excess along an axis exceeds `angle` degrees.

    The turn is that of the camera-space points of depth `z` (zero, +inf
    and NaN: no point; :func:`_points_camera` gives a camera that is None).
    Thinned to one pixel by non-maximum suppression along that axis (the
    strict-before / non-strict-after rule of OpenCV's Canny); pixels without
    a finite point are not usable.
    """
    from ._segment_kernels import crease_pixels_of_depth

    return crease_pixels_of_depth(z, _points_camera(z, camera), usable, angle)


def classify_edges(
    depth,
    *,
    camera=None,
    low: float | None = None,
    high: float | None = None,
    sigma: float | None = None,
    method: Literal["canny", "ratio"] = "canny",
    crease_angle: float | None = None,
    rgb=None,
) -> np.ndarray:
    """Edge class of every pixel, in the Point Cloud Library's vocabulary.

    Parameters
    ----------
    depth : array_like of shape (M, N)
        Depth in `camera`'s convention; +inf, NaN and 0 mean no depth.
    camera : Camera, optional
        Gives the camera-space points whose turn (the change of their
        tangents, so of their normals) finds creases (:meth:`Camera.points`).
        If None, an image-space stand-in: a pinhole whose focal length is
        the larger image side, planar depth.
    low, high, sigma, method
        As :func:`~segmentation.depth_edges`.
    crease_angle : float, optional
        Degrees the surface must turn at a pixel more than beside it (see
        :func:`_turn_excess`) for HIGH_CURVATURE; if None,
        :data:`DEFAULT_CREASE_ANGLE`.
    rgb : array_like of shape (M, N, 3) or (M, N, 4), optional
        Colour image whose Canny edges count where the depth also has a weak
        jump (a quarter of `low`); see :func:`segmentation.segment_depth`.

    Returns
    -------
    classes : ndarray of uint8, shape (M, N)
        :class:`~segmentation.EdgeClass` values. Jumps win over NAN_BOUNDARY, which wins
        over HIGH_CURVATURE; no-depth pixels are NONE.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.full((5, 6), 10.0, np.float32); z[:, :3] = 1.0
    >>> classify_edges(z)[2].tolist()
    [0, 0, 1, 2, 0, 0]
    """
    angle = _check_angle(crease_angle)
    jumps = _Jumps(depth, low=low, high=high, sigma=sigma, method=method, rgb=rgb)
    return _classes(jumps, camera, angle)


def _check_angle(crease_angle) -> float:
    angle = DEFAULT_CREASE_ANGLE if crease_angle is None else float(crease_angle)
    if not (0 < angle < 180):
        raise ValueError(f"`crease_angle` must be in (0, 180) degrees, got {angle}")
    return angle


def _classes(jumps: _Jumps, camera, angle: float) -> np.ndarray:
    """The edge classes of :func:`classify_edges` from its jumps."""
    import cv2

    valid = jumps.valid
    out = np.zeros(jumps.shape, np.uint8)
    # Creases: the turn of the camera's points, away from jumps and holes
    usable = valid & ~jumps.jump_pixels
    out[_crease_pixels(jumps.z, camera, usable, angle)] = EdgeClass.HIGH_CURVATURE
    # Pixels next to no depth (8-neighbourhood)
    holes = cv2.dilate((~valid).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    out[holes & valid] = EdgeClass.NAN_BOUNDARY
    out[jumps.occluded] = EdgeClass.OCCLUDED
    out[jumps.occluding] = EdgeClass.OCCLUDING
    return out
