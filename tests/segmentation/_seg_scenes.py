"""Analytic depth images for the segmentation tests (camera-space ray casts)."""

from __future__ import annotations

import numpy as np

from reshadow.camera import Camera


def eye_camera(width=64, height=48, fov=50.0, **kw) -> Camera:
    """Pinhole at the world origin looking down +z (world = camera space)."""
    return Camera.look_at(
        (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), fov=fov, width=width, height=height, **kw
    )


def _sphere_t(o, d, center, radius):
    oc = o - np.asarray(center, np.float64)
    b = np.einsum("...k,...k", oc, d)
    c = np.einsum("...k,...k", oc, oc) - radius * radius
    disc = b * b - c
    with np.errstate(invalid="ignore"):
        t = -b - np.sqrt(disc)
    return np.where((disc >= 0) & (t > 0), t, np.inf)


def _plane_t(o, d, point, normal):
    n = np.asarray(normal, np.float64)
    denom = d @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((np.asarray(point, np.float64) - o) @ n) / denom
    return np.where(np.isfinite(t) & (t > 0), t, np.inf)


def _rect_t(o, d, z, x0, x1, y0, y1):
    """Fronto-parallel rectangle at camera-space depth z."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (z - o[..., 2]) / d[..., 2]
    p = o + t[..., None] * d
    inside = (p[..., 0] >= x0) & (p[..., 0] < x1) & (p[..., 1] >= y0) & (p[..., 1] < y1)
    return np.where(inside & (t > 0), t, np.inf)


def raycast(camera: Camera, prims) -> tuple[np.ndarray, np.ndarray]:
    """Depth (in the camera's convention) and 1-based ids of the nearest hit.

    `prims` is a list of ``(kind, params)``: ``("sphere", (center, radius))``,
    ``("plane", (point, normal))``, ``("rect", (z, x0, x1, y0, y1))``,
    ``("ridge", (z0, slope))`` (the surface ``z = z0 + slope * |x|``: a prism
    seen along its ridge; negative slope: a valley).
    """
    o, d = camera.rays()
    best = np.full(camera.shape, np.inf)
    ids = np.zeros(camera.shape, np.int32)
    for i, (kind, p) in enumerate(prims, start=1):
        if kind == "sphere":
            t = _sphere_t(o, d, *p)
        elif kind == "plane":
            t = _plane_t(o, d, *p)
        elif kind == "rect":
            t = _rect_t(o, d, *p)
        elif kind == "ridge":
            z0, s = p
            t1 = _plane_t(o, d, (0, 0, z0), (-s, 0, 1))
            t2 = _plane_t(o, d, (0, 0, z0), (s, 0, 1))
            t1 = np.where(np.isfinite(t1), t1, -np.inf)
            t2 = np.where(np.isfinite(t2), t2, -np.inf)
            t = (
                np.maximum(t1, t2)
                if s > 0
                else np.minimum(
                    np.where(t1 > 0, t1, np.inf), np.where(t2 > 0, t2, np.inf)
                )
            )
            t = np.where(np.isfinite(t) & (t > 0), t, np.inf)
        else:
            raise ValueError(kind)
        hit = t < best
        best[hit] = t[hit]
        ids[hit] = i
    pts = o + np.where(np.isfinite(best), best, 0)[..., None] * d
    z = camera.depth_of(pts)
    z[~np.isfinite(best)] = np.inf
    return z.astype(np.float32), ids


def sphere_on_plane(camera: Camera | None = None):
    """A sphere in front of a tilted back plane: (camera, depth, ids)."""
    cam = camera or eye_camera()
    z, ids = raycast(
        cam,
        [
            ("sphere", ((0.2, 0.1, 4.0), 1.0)),
            ("plane", ((0, 0, 8.0), (0.0, 0.3, 1.0))),
        ],
    )
    return cam, z, ids
