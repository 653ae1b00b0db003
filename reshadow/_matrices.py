"""A camera's 4x4 matrices (row vectors, as the contract stores them):
look-at, perspective and pinhole projections (:mod:`reshadow.camera`)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["look_at_matrix", "perspective_matrix"]


def _as_matrix(m, name: str) -> np.ndarray:
    arr = np.asarray(m, dtype=np.float64)
    if arr.size != 16:
        raise ValueError(f"`{name}` must be a 4x4 matrix, got {arr.size} values")
    arr = arr.reshape(4, 4)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"`{name}` has non-finite entries")
    return arr


def look_at_matrix(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """World-to-camera matrix (row vectors) of an eye looking at a target.

    The world is taken right-handed with `up` roughly up; the camera space is
    the contract's left-handed one (+x right, +y up, +z forward).
    """
    eye = np.asarray(eye, np.float64)
    fwd = np.asarray(target, np.float64) - eye
    if not np.linalg.norm(fwd) > 0:
        raise ValueError("`target` must differ from `eye`")
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, np.asarray(up, np.float64))
    if not np.linalg.norm(right) > 1e-12:
        raise ValueError("`up` must not be parallel to the viewing direction")
    right /= np.linalg.norm(right)
    upv = np.cross(right, fwd)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2] = right, upv, fwd
    m[3, :3] = -eye @ m[:3, :3]
    return m


def perspective_matrix(
    fov: float, width: int, height: int, *, principal=(0.5, 0.5)
) -> np.ndarray:
    """Camera-to-NDC matrix of a pinhole camera with horizontal field of view.

    Parameters
    ----------
    fov : float
        Horizontal field of view in degrees (square pixels).
    width, height : int
        Image size; the vertical field of view follows from the aspect ratio.
    principal : (float, float)
        NDC position of the principal point (where the optical axis lands).

    Returns
    -------
    P : ndarray of shape (4, 4)
        Row-vector matrix; NDC z after the divide is 1/z (discarded anyway).
    """
    if not 0 < fov < 180:
        raise ValueError(f"`fov` must be in (0, 180) degrees, got {fov}")
    a = math.tan(math.radians(fov) / 2)
    b = a * height / width
    return _pinhole(0.5 / a, 0.5 / b, principal)


def _pinhole(sx: float, sy: float, principal) -> np.ndarray:
    cx, cy = principal
    p = np.zeros((4, 4))
    p[0, 0] = sx  # X = sx * x + cx * z
    p[1, 1] = -sy  # Y = -sy * y + cy * z (NDC y grows downwards)
    p[2, 0], p[2, 1], p[2, 3] = cx, cy, 1.0  # W = z
    p[3, 2] = 1.0  # Z = 1: keeps the matrix invertible, NDC z = 1/z
    return p
