"""Which rays may meet a depth image's reconstruction, before it is built.

A caster that no shadow ray can reach costs nothing but this test: a ground
plane under the lights casts nothing on what stands on it, yet building its
surface costs as much as the rest of the shadow pass. The proxy is the
heightfield's screen grid and min-max pyramid (:mod:`._heightfield`) filled
straight from the depth image: each leaf holds the range of the affine
depth ``f`` over everything the reconstruction of the pixels near it can
put there (front, back and stitches), and a ray that reaches a non-empty
leaf within its range *may* hit; every other ray cannot.

Why the ranges bound the reconstruction (``hf_proxy`` in
``reshadow/_native/heightfield.c``): every vertex a pixel's triangles use
lies on the ray of one of the valid pixels of its 3 x 3 neighbourhood (a
corner vertex is a mean of their points; a back twin moves along its own
ray) no deeper than the back's limit, so the triangles' screen boxes lie
inside the neighbourhood's pixel centres and, ``f`` being affine, their
depth ranges inside the range of ``f`` over the neighbours' points and
their points at that limit. The limit is the one :func:`caster_bounds`
assumes for culling (``4 zmax - 3 zmin`` with a back completion, a
``reshadow:thickness``, the deepest ``Zback``). The grid is padded in screen
and depth by ``PROXY_PAD_PX`` and ``PROXY_PAD_REL``, far above the float32
rounding of the built mesh's vertices, so that a ray which hits the built
mesh always passes the proxy.
"""

from __future__ import annotations

import _reshadow_native as _native
import numpy as np

from ..._camera_kernels import kernel_rays
from ..._constants import PROXY_PAD_PX, PROXY_PAD_REL
from ._heightfield import CELL, _rays, pyramid, screen_matrix

__all__ = ["ProxyScene"]


class ProxyScene:
    """The cells a depth image's reconstruction may occupy.

    Parameters
    ----------
    depth : ndarray of shape (M, N)
        The image's depth in `camera`'s convention; its pixels whose points
        are finite are reconstructed (each point is made from its pixel's
        ray as it is read: no array of the points).
    camera : Camera
        The camera of `depth` (centre-sampled; every point in front of it).
    zdeep : float or None
        Planar depth that no back vertex passes (None: no back).
    origin : ndarray of shape (3,), optional
        Local frame of the queries (camera space minus `origin`).

    Attributes
    ----------
    bounds : ndarray of shape (2, 3) or None
        Camera-space box holding every point the reconstruction can have
        (None: nothing is reconstructed).
    """

    def __init__(self, depth, camera, *, zdeep=None, origin=None):
        z = np.ascontiguousarray(depth, np.float64)
        h, w = z.shape
        self.bounds = None
        pcam = screen_matrix(camera, np.zeros(3))
        # Leaves over the frame and one pixel round it (the pixels' boxes
        # reach half a pixel past the frame), in whole cells
        pad = PROXY_PAD_PX
        gx = gy = -float(CELL)
        gw = -(-(w + 2 * CELL) // CELL) + 1
        gh = -(-(h + 2 * CELL) // CELL) + 1
        off, dims = pyramid(gw, gh)
        total = int(off[-1]) + 1
        fmin, fmax = np.empty(total), np.empty(total)
        box = np.empty(6)
        zd = np.nan if zdeep is None else float(zdeep)
        # f's scale for the depth pad: the largest |f| of the image's points
        # (and deep points) plus its range, from one cheap pass first
        _native.hf_proxy(
            z, kernel_rays(camera.ray_source()), camera.depth == "planar", zd,
            pcam, gx, gy, float(CELL), gw, gh, pad, 0.0, fmin[: gw * gh],
            fmax[: gw * gh], box,
        )  # fmt: skip
        lv = fmin[: gw * gh][np.isfinite(fmin[: gw * gh])]
        hv = fmax[: gw * gh][np.isfinite(fmax[: gw * gh])]
        if len(lv) == 0:
            return
        flo, fhi = float(lv.min()), float(hv.max())
        fpad = PROXY_PAD_REL * (max(abs(flo), abs(fhi)) + fhi - flo)
        leaf = np.s_[: gw * gh]
        ok = fmin[leaf] <= fmax[leaf]
        fmin[leaf] = np.where(ok, fmin[leaf] - fpad, np.inf)
        fmax[leaf] = np.where(ok, fmax[leaf] + fpad, -np.inf)
        _native.hf_pyramid(fmin, fmax, off, dims)
        lo, hi = box[:3], box[3:]
        bpad = PROXY_PAD_REL * float(
            max(np.abs(lo).max(), np.abs(hi).max()) + (hi - lo).max()
        )
        self.bounds = np.stack([lo - bpad, hi + bpad])
        self.origin = (
            0.5 * (lo + hi) if origin is None else np.asarray(origin, np.float64)
        )
        self._args = (
            np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32),
            screen_matrix(camera, self.origin), self.bounds[0] - self.origin,
            self.bounds[1] - self.origin, gx, gy, float(CELL), pad, off, dims,
            fmin, fmax, np.zeros(gw * gh + 1, np.int64), np.zeros(0, np.int32),
            np.zeros((0, 2), np.float32), np.zeros((0, 5)), np.zeros((0, 2)),
        )  # fmt: skip

    @property
    def is_empty(self) -> bool:
        """True when nothing is reconstructed: no ray may hit."""
        return self.bounds is None

    def any_maybe(self, origins, directions, tmax=None) -> bool:
        """Whether any of the segments may meet the reconstruction (the walk
        stops at the first that may: :meth:`maybe`'s answer, sooner)."""
        o = _rays(origins)
        d = _rays(directions)
        n = len(o)
        if self.is_empty or n == 0:
            return False
        if tmax is None:
            tmax = np.inf
        t = np.ascontiguousarray(np.broadcast_to(np.asarray(tmax, np.float32), (n,)))
        return bool(_native.hf_any_maybe(*self._args, o, d, t, np.zeros(n, bool)))

    def maybe(self, origins, directions, tmax=None) -> np.ndarray:
        """False where the segment origin + t * direction, 0 < t < tmax,
        cannot meet the reconstruction; True where it may.

        Parameters
        ----------
        origins, directions : ndarray of shape (n, 3)
            In the local frame (camera space minus ``origin``).
        tmax : float or ndarray of shape (n,), optional
            Segment lengths in units of `directions`; None or inf: rays.
        """
        o = _rays(origins)
        d = _rays(directions)
        n = len(o)
        out = np.zeros(n, bool)
        if self.is_empty or n == 0:
            return out
        if tmax is None:
            tmax = np.inf
        t = np.ascontiguousarray(np.broadcast_to(np.asarray(tmax, np.float32), (n,)))
        _native.hf_maybe(*self._args, o, d, t, out)
        return out
