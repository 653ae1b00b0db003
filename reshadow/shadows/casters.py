"""Each image of a pair as its casters and its receiver's frame, made once
whichever pass asks first (the passes of :func:`reshadow.shadows.engine.reshadow_pair`
run side by side)."""

from __future__ import annotations

import threading
import weakref

import numpy as np

from .._parallel import once
from ..arrays import pixel_values
from .geometry import (
    Caster,
    build_caster,
    caster_labels,
    geometry_depth,
    labels_never_fail,
    ray_caster,
)
from .settings import ShadowSettings

__all__ = ["ImageCasters", "Frame"]


class ImageCasters:
    """One image as a caster for `settings`, each form built on first use.

    Parameters
    ----------
    image : DepthImage
        With a camera.
    settings : ShadowSettings
    labels : ndarray of int, shape (M, N), optional
        Its region labels; None:
        :func:`~reshadow.shadows.geometry.caster_labels`'s, on first use.

    Attributes
    ----------
    labels : ndarray of int or None
        The region labels both forms are built with.
    built : Caster
        For the backend's shadow rays
        (:func:`~reshadow.shadows.geometry.build_caster`).
    rays : ShadowCaster or None
        For rays of any direction, a dome's
        (:func:`~reshadow.shadows.geometry.ray_caster`); None when empty.
    """

    def __init__(self, image, settings: ShadowSettings, *, labels=None):
        self.image = image
        self.settings = settings
        self._given = labels
        self._points_lock = threading.Lock()
        self._points = None

    def points(self) -> np.ndarray:
        """``camera.points(geometry_depth(image))``, read-only: the same
        array for the receiver's frame and the caster's reconstruction while
        either holds it (a weak reference: kept no longer than they keep
        it), made again otherwise."""
        with self._points_lock:
            pts = None if self._points is None else self._points()
            if pts is None:
                cam = self.image.require_camera("computing positions")
                pts = cam.points(geometry_depth(self.image))
                pts.flags.writeable = False
                self._points = weakref.ref(pts)
        return pts

    @once
    def labels(self):
        return caster_labels(self.image, self.settings, self._given)

    @once
    def built(self) -> Caster:
        labels, points = self._labels_for_build, self.points
        return build_caster(self.image, self.settings, labels=labels, points=points)

    @once
    def rays(self):
        return ray_caster(
            self.built, self.image, self.settings, labels=self._labels_for_build
        )

    @property
    def _labels_for_build(self):
        # Labels that cannot fail wait for the mesh's build (a deferred
        # caster no ray reaches is never segmented); others are made now,
        # so that their errors are reported whatever the rays do
        if self._given is None and labels_never_fail(self.image, self.settings):
            return lambda: self.labels
        return self.labels


class Frame:
    """A receiver's points and normals
    (:func:`~reshadow.shadows.shares.receiver_frame`), made at the first
    call and kept for the next."""

    def __init__(self, receiver, points=None):
        self._receiver, self._points, self._frame = receiver, points, None
        self._z = None  # at()'s depth, as the kernels read it

    @property
    def made(self) -> bool:
        """Whether a call made every pixel's points and normals."""
        return self._frame is not None

    def at(self, rows, cols):
        """The points and normals (K, 3) at pixels (rows, cols): the frame's
        where it is made, else made for those pixels only
        (:func:`~reshadow.shadows.shares.receiver_frame`'s, the same
        values), the depth its kernels read kept for the next call."""
        if self._frame is not None:
            pts, nrm = self._frame
            return pixel_values(pts, rows, cols), pixel_values(nrm, rows, cols)
        from .shares import receiver_frame

        if self._z is None:
            self._z = np.ascontiguousarray(geometry_depth(self._receiver), np.float64)
        return receiver_frame(self._receiver, (rows, cols), depth=self._z)

    def take(self):
        """The points and normals if a call made them, else None; the frame
        keeps them no longer."""
        made, self._frame = self._frame, None
        return made

    def __call__(self):
        if self._frame is None:
            from .shares import receiver_frame

            self._frame = receiver_frame(self._receiver, points=self._points)
        return self._frame
