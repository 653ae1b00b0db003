"""What the depth effects share: checked inputs, distances, luminance."""

from __future__ import annotations

from typing import Literal

import numpy as np

from .._validation import check_depth, check_rgba

__all__ = ["focal_length_pixels"]


# --------------------------------------------------------------------------
# shared helpers


def _inputs(rgba, depth):
    z = check_depth(depth)
    img = check_rgba(rgba, z.shape)
    return img, z


def focal_length_pixels(camera) -> float:
    """Horizontal focal length of a perspective camera, in pixels.

    ``d(column) / d(x / z)`` of the camera's projection (the ``W / (2
    tan(fov / 2))`` of a pinhole look-at camera, but read from the matrices).

    Raises
    ------
    ValueError
        If the camera is not perspective.
    """
    # Perspective: pixel rays diverge (an orthographic camera's are parallel).
    # Camera.is_perspective tests the ray origins against 1e-9, which float32
    # matrices read from files miss by ~1e-7; the directions do not.
    _, d = camera.ndc_rays(np.array([[0.0, 0.0], [1.0, 1.0]]))
    if float(np.linalg.norm(d[0] - d[1])) < 1e-6:
        raise ValueError(
            "depth effects in pixels need a perspective camera (an orthographic "
            "one has no focal length); give `focal_px` instead"
        )
    ndc = camera.project(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]]))
    return float(abs(ndc[1, 0] - ndc[0, 0]) * camera.width)


def _distance(z, camera, kind: Literal["ray", "planar"]):
    """Distance per pixel from stored depth `z` (+inf where none)."""
    if camera is None:
        return z.astype(np.float64)
    if camera.shape != z.shape:
        raise ValueError(
            f"`depth` has shape {z.shape}, expected {camera.shape} for the camera"
        )
    if (kind == "ray" and camera.depth == "ray") or (
        kind == "planar" and camera.depth == "planar"
    ):
        return z.astype(np.float64)
    p = camera.points(z)
    d = np.linalg.norm(p, axis=-1) if kind == "ray" else p[..., 2]
    return np.where(np.isfinite(z), d, np.inf)


def _luminance(rgb):
    # Rec. 709 weights: the usual luminance of linear scene-referred colour
    return rgb @ np.array([0.2126, 0.7152, 0.0722], rgb.dtype)
