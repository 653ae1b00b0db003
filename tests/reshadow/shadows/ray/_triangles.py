"""One ray against every triangle of a mesh, in plain float64: the
reference the ray backends' tests check their disagreements with."""

from __future__ import annotations

import numpy as np


def crossings(v, faces, o, d):
    """(t, margin) of ray o + t d (float64 (3,)) at each triangle's plane.

    Moeller-Trumbore: `t` along the ray (NaN where it is parallel to the
    triangle), `margin` the smallest barycentric coordinate of the crossing
    (>= 0: inside the triangle, its distance to the nearest edge).
    """
    a, b, c = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
    e1, e2 = b - a, c - a
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(det != 0, 1.0 / det, np.nan)
        s = o - a
        u = np.einsum("ij,ij->i", s, p) * inv
        q = np.cross(s, e1)
        w = (q @ d) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
    return t, np.minimum(np.minimum(u, w), 1.0 - u - w)
