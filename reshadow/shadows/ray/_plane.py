"""Rays against a caster that is one plane: no mesh to build for most of it.

A ground, a wall, a backdrop or a shadow catcher rendered on its own layer
is a depth image whose points all lie on one plane (within
``PLANE_TOL_REL``: :func:`reshadow.shadows.reach.plane_reach`). Its reconstruction
(:func:`reshadow.surface.reconstruct`, centre-sampled, with no back off
the plane: :func:`reshadow.shadows.geometry.build_caster` checks) lies on
that plane too: every vertex is a pixel's point or a mean of such points.
And it covers the whole square of every *inside* pixel, one whose 3 x 3
neighbourhood is reconstructed in one region:

* a pixel's four triangles reach its corners, each the mean of the points
  of the pixels round that corner; a perspective projection keeps a mean of
  points in front of the camera inside the hull of their projections (its
  weights are the points' depths), so each corner projects into the square
  between those pixels' centres, and the fan stays inside its pixel's
  3 x 3 neighbourhood;
* the fans of a 3 x 3 block share their vertices and turn one way, so they
  tile the polygon of the block's outer corners, which holds the middle
  pixel's square.

So a ray meets the reconstruction where it meets the plane over an inside
pixel. Anywhere else it can only meet the fans of the pixels within one of
a pixel that is not inside: those fans alone are reconstructed (from their
pixels' depths and one more ring's, which their corners read) into a small
heightfield scene, built for the first ray that needs it. No reconstruction
of the whole image, no proxy: the plane test costs a few passes over the
rays.

A ray that starts within the band the points span across the plane (a
receiver on the plane, pushed off it by less than the band is wide)
starts on the caster's surface: it meets it nowhere else, and its own
receiver's offset (along its normal, to its light's side) is what keeps
it off where it starts, so it counts as meeting nothing. The mesh agrees
but where the start lies within the points' own rounding of the surface
(a receiver of another layer touching the plane: a tie).

The answers are the heightfield's on the whole mesh but for rays that graze
the plane, start on it, or meet an inside pixel's edge at the horizon,
within float32 rounding (``tests/reshadow/shadows/ray/test_plane.py``
counts them).
"""

from __future__ import annotations

import threading

import numpy as np

from ..._instrument import count
from ...arrays import abs_max_rows
from ._heightfield import _rays, screen_matrix

#: float32's relative rounding: of the rays' origins, which the scenes
#: read as float32
_F32_EPS = float(np.finfo(np.float32).eps)

__all__ = ["PlaneScene", "inside_pixels"]


def _dilate(mask: np.ndarray) -> np.ndarray:
    """`mask` grown by one pixel, 8-connected (outside the frame: False)."""
    out = mask.copy()
    out[1:] |= mask[:-1]
    out[:-1] |= mask[1:]
    grown = out.copy()
    out[:, 1:] |= grown[:, :-1]
    out[:, :-1] |= grown[:, 1:]
    return out


def inside_pixels(valid: np.ndarray, labels=None) -> np.ndarray:
    """The pixels whose 3 x 3 neighbourhood is all `valid` and, with
    `labels`, of one label (outside the frame counts as not valid)."""
    h, w = valid.shape
    inside = np.zeros_like(valid)
    if h < 3 or w < 3:
        return inside
    core = np.s_[1 : h - 1, 1 : w - 1]
    inside[core] = valid[core]
    lab = None if labels is None else np.asarray(labels)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr == dc == 0:
                continue
            near = np.s_[1 + dr : h - 1 + dr, 1 + dc : w - 1 + dc]
            inside[core] &= valid[near]
            if lab is not None:
                inside[core] &= lab[near] == lab[core]
    return inside


class PlaneScene:
    """A plane caster's hit test: the plane over its inside pixels, the
    reconstruction's own triangles near its outline.

    Parameters
    ----------
    depth : ndarray of shape (M, N)
        The caster's depth (`camera`'s convention); every finite point lies
        on the plane (:func:`reshadow.shadows.reach.plane_reach`).
    camera : Camera
        Centre-sampled; every point in front of it.
    normal : ndarray of shape (3,)
        The plane's unit normal (camera space).
    extent : (float, float)
        The smallest and largest ``normal . x`` over the points.
    bounds : ndarray of shape (2, 3)
        The points' camera-space box; its centre is the local frame's origin.
    mesh : callable
        ``mesh(labels, mask=None)`` gives the reconstruction with `labels`
        of the pixels where `mask` (M, N) is True (None: every pixel), the
        others counting as no point: the same triangles as the whole
        image's at the pixels whose neighbours are all in `mask`.
    labels : ndarray of int, shape (M, N), or callable, optional
        The regions the reconstruction keeps apart (no triangle joins two),
        or a function giving them, called for the first ray that meets the
        plane.

    Attributes
    ----------
    bounds, origin : ndarray
        The box (2, 3) and the local frame's origin (3,), camera space.
    """

    def __init__(self, depth, camera, *, normal, extent, bounds, mesh,
                 labels=None):  # fmt: skip
        self._z = np.asarray(depth)
        self.bounds = np.asarray(bounds, np.float64)
        self.origin = 0.5 * (self.bounds[0] + self.bounds[1])
        self._normal = np.asarray(normal, np.float64)
        low, high = (float(e) for e in extent)
        self._offset = 0.5 * (low + high) - float(self._normal @ self.origin)
        # The band the points span about the plane: a ray that starts in
        # it (widened by its origin's float32 rounding) starts on it
        self._band = high - low
        self._P = screen_matrix(camera, self.origin)
        self._camera = camera
        self._mesh, self._labels = mesh, labels
        # (inside pixels, the heightfield of the outline's fans), made once
        # for the first ray that needs them and published together: a
        # thread never sees one without the other
        self._made = None
        self._lock = threading.Lock()

    def _heightfield(self, mesh):
        """`mesh`'s heightfield in the local frame; a BVH's where it does
        not fit one (its answers for the same rays, in its own frame)."""
        from . import _heightfield

        local = np.empty(mesh.vertices.shape, np.float32)
        np.subtract(mesh.vertices, self.origin, out=local, casting="same_kind")
        scene = _heightfield.build(local, mesh.faces, camera=self._camera,
                                   origin=self.origin)  # fmt: skip
        return scene if scene is not None else _Shifted(mesh, self.origin)

    def _resolve(self):
        """(inside pixels, the outline's heightfield), from the labels (made
        now if deferred)."""
        made = self._made
        if made is not None:
            return made
        with self._lock:
            if self._made is None:
                lab = self._labels() if callable(self._labels) else self._labels
                valid = np.isfinite(self._z)
                inside = inside_pixels(valid, lab)
                # The fans that can cover a point off the inside pixels:
                # those of the pixels within one of a pixel not inside;
                # their corners read one more ring
                near = valid & _dilate(~inside)
                keep = valid & _dilate(near)
                self._made = inside, self._heightfield(self._mesh(lab, keep))
            return self._made

    def occluded(self, origins, directions, tmax=None) -> np.ndarray:
        """:meth:`HeightfieldScene.occluded
        <reshadow.shadows.ray._heightfield.HeightfieldScene.occluded>`'s
        answers (the same arguments, in the local frame) for the plane's
        reconstruction."""
        o = _rays(origins)
        d = _rays(directions)
        n = len(o)
        out = np.zeros(n, bool)
        if n == 0:
            return out
        t = np.broadcast_to(
            np.asarray(np.inf if tmax is None else tmax, np.float32), (n,)
        )
        with np.errstate(divide="ignore", invalid="ignore"):
            # The ray parameter where each meets the plane (NaN, inf:
            # parallel to it), in float64 from the float32 rays; none for
            # a ray that starts on it (module docstring)
            gap = self._offset - o @ self._normal
            s = gap / (d @ self._normal)
            start = np.abs(gap) <= self._band + _F32_EPS * abs_max_rows(o)
            on = np.flatnonzero((s > 0) & (s < t) & ~start)
        if len(on) == 0:
            return out
        inside, outline = self._resolve()
        count("rays", n)
        with np.errstate(divide="ignore", invalid="ignore"):
            q = o[on] + s[on, None] * d[on]
            hq = q @ self._P[:3, :3] + self._P[3, :3]
            col = np.floor(hq[:, 0] / hq[:, 2])
            row = np.floor(hq[:, 1] / hq[:, 2])
        h, w = inside.shape
        seen = (hq[:, 2] > 0) & (col >= 0) & (col < w) & (row >= 0) & (row < h)
        hit = np.zeros(len(on), bool)
        hit[seen] = inside[row[seen].astype(np.intp), col[seen].astype(np.intp)]
        out[on[hit]] = True
        rest = on[~hit]
        if len(rest):
            out[rest] = outline.occluded(o[rest], d[rest], t[rest])
        return out


class _Shifted:
    """A :class:`~reshadow.shadows.caster.ShadowCaster` of `mesh` (its
    fastest BVH backend) queried in another local frame (`origin`)."""

    def __init__(self, mesh, origin):
        from ..caster import ShadowCaster

        self._caster, self._origin = ShadowCaster(mesh), origin

    def occluded(self, origins, directions, tmax=None):
        o = np.asarray(origins, np.float64) + self._origin
        return self._caster.occluded(o, directions, np.inf if tmax is None else tmax)
