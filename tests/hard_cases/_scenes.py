"""Tiny synthetic depth images for the hard cases (analytic, no renderer)."""

from __future__ import annotations

import numpy as np

from reshadow.camera import Camera
from reshadow.image import DepthImage
from reshadow.shadows.lights import Light


def ground_depth(camera: Camera, height: float = 0.0) -> np.ndarray:
    """Planar depth of the world plane y = `height` (inf where not seen)."""
    o, d = camera.rays()
    w = camera.to_world(o + d) - camera.to_world(o)
    eye = camera.to_world(np.zeros(3))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (height - eye[1]) / w[..., 1]
    t = np.where(t > 0, t, np.inf)
    return (t * d[..., 2]).astype(np.float32)


def square_depth(camera: Camera, centre, half: float) -> np.ndarray:
    """Planar depth of a horizontal square (y = centre[1]) of half-size `half`."""
    o, d = camera.rays()
    w = camera.to_world(o + d) - camera.to_world(o)
    eye = camera.to_world(np.zeros(3))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (centre[1] - eye[1]) / w[..., 1]
    hit = eye + t[..., None] * w
    inside = (t > 0) & (np.abs(hit[..., 0] - centre[0]) <= half)
    inside &= np.abs(hit[..., 2] - centre[2]) <= half
    return np.where(inside, t * d[..., 2], np.inf).astype(np.float32)


def layer(camera: Camera, z, colour=(0.6, 0.6, 0.6), lights=()) -> DepthImage:
    """A depth image of `z` in `colour`, opaque where there is depth."""
    rgba = np.zeros((*z.shape, 4), np.float32)
    has = np.isfinite(z)
    rgba[has] = (*colour, 1.0)
    return DepthImage(rgba, z, camera, list(lights))


def point_light(position) -> Light:
    """A white point light at a world position."""
    return Light("point", position=tuple(float(x) for x in position))
