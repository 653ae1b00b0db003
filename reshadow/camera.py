"""Camera geometry of depth images: pixel rays, world points, the same-view test.

Conventions are those of the depth-image contract (``shared/CONTRACT.md``):

* matrices are 4x4, applied to row vectors (``p' = p @ M``), as OpenEXR's
  ``worldToCamera`` and ``worldToNDC`` attributes are;
* camera space is left-handed: eye at the origin, +x right, +y up, +z the
  viewing direction;
* NDC (0, 0) is the upper-left and (1, 1) the lower-right corner of the display
  window; the z of the projected point is discarded;
* pixel (i, j) (column, row) is sampled at NDC ((i + .5)/W, (j + .5)/H) for
  ``center`` sampling and (i/W, j/H) for ``corner`` sampling.

Pixel rays are found by intersecting the two planes ``X - u W = 0`` and
``Y - v W = 0`` of the camera-to-NDC projection. That is the unprojection
through the inverse of the 4x4 matrix, but it never needs the discarded z
column, so it also works for writers that leave that column degenerate
(a singular matrix has no inverse).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from ._constants import SAME_VIEW_RTOL
from ._matrices import _as_matrix, _pinhole, look_at_matrix, perspective_matrix
from ._validation import validate_method
from .errors import ViewMismatchError

#: Rays from which :meth:`Camera.ndc_rays` and :meth:`Camera.points` run
#: compiled (``reshadow/_native/camera.c``, the same values bit for bit):
#: below, the numpy passes are the reference form the tests compare with;
#: 2^16 is a 256 x 256 image.
COMPILED_RAYS_MIN = 1 << 16
#: Rays a camera's passes make from its terms, in units of its pixels,
#: before its ray arrays are made for every later pass
#: (:meth:`Camera.ray_source`). Why 16: more than one command's passes over
#: a view (a reshadow makes up to about seven on a layer), so that a
#: command makes no arrays (96 bytes a pixel of fresh memory, at the peak),
#: while a caller that reshadows the same view again and again (where a ray
#: made costs a sqrt and divisions more than a ray read) gets them in its
#: second call.
RAY_TERMS_PASSES = 16

__all__ = [
    "Camera",
    "ViewMismatchError",
    "look_at_matrix",
    "perspective_matrix",
    "require_same_view",
    "subsample_offsets",
]


class _Rays:
    """Pixel rays (origin, direction) of a view, shared by equal cameras."""

    __slots__ = ("origin", "direction", "__weakref__")

    def __init__(self, origin, direction):
        self.origin, self.direction = origin, direction


#: View -> its pixel rays, while a camera of that view keeps them.
_SHARED_RAYS: weakref.WeakValueDictionary = weakref.WeakValueDictionary()

Sampling = Literal["center", "corner"]
DepthMode = Literal["planar", "ray"]


@dataclass(frozen=True)
class Camera:
    """The camera of a depth image, as the contract stores it.

    Parameters
    ----------
    world_to_camera, world_to_ndc : ndarray of shape (4, 4)
        Row-vector matrices (``p' = p @ M``).
    width, height : int
        Size of the display window in pixels.
    sampling : {'center', 'corner'}
        Where in the pixel the depth sample lies.
    depth : {'planar', 'ray'}
        Camera-space z, or Euclidean distance from the eye along the ray.
    """

    world_to_camera: np.ndarray
    world_to_ndc: np.ndarray
    width: int
    height: int
    sampling: Sampling = "center"
    depth: DepthMode = "planar"
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        # A fresh cache per instance: dataclasses.replace() must not share
        # rays computed for other matrices or another size
        object.__setattr__(self, "_cache", {})
        object.__setattr__(
            self, "world_to_camera", _as_matrix(self.world_to_camera, "worldToCamera")
        )
        object.__setattr__(
            self, "world_to_ndc", _as_matrix(self.world_to_ndc, "worldToNDC")
        )
        if int(self.width) < 1 or int(self.height) < 1:
            raise ValueError(
                f"camera size must be positive, got {self.width}x{self.height}"
            )
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        validate_method(self.sampling, ("center", "corner"), "sampling")
        validate_method(self.depth, ("planar", "ray"), "depth")
        if abs(np.linalg.det(self.world_to_camera)) < 1e-300:
            raise ValueError("`worldToCamera` is singular")
        # The projection keeps x, y and w of camera-space points (the z column
        # is discarded): unprojecting a pixel needs all three independent
        m = np.linalg.inv(self.world_to_camera) @ self.world_to_ndc
        sv = np.linalg.svd(m[:, [0, 1, 3]], compute_uv=False)
        if not (np.isfinite(sv).all() and sv[-1] > 1e-12 * sv[0]):
            raise ValueError(
                "`worldToNDC` is singular: it does not map camera space onto "
                "the image (no pixel has a ray)"
            )

    # construction -----------------------------------------------------------
    @classmethod
    def look_at(
        cls,
        eye,
        target,
        up=(0.0, 1.0, 0.0),
        *,
        fov: float = 45.0,
        width: int = 64,
        height: int = 64,
        sampling: Sampling = "center",
        depth: DepthMode = "planar",
    ) -> Camera:
        """Pinhole camera at `eye` looking at `target` (horizontal `fov`)."""
        w2c = look_at_matrix(eye, target, up)
        return cls(
            w2c,
            w2c @ perspective_matrix(fov, width, height),
            width,
            height,
            sampling,
            depth,
        )

    @classmethod
    def from_intrinsics(
        cls,
        fx: float,
        fy: float,
        cx: float,
        cy: float,
        width: int,
        height: int,
        *,
        world_to_camera=None,
        depth: DepthMode = "planar",
    ) -> Camera:
        """Pinhole camera from OpenCV/Middlebury intrinsics (pixel units).

        OpenCV's pixel coordinates put pixel centres on integers and +y down;
        the contract's NDC puts the centre of pixel i at (i + 0.5)/W. So the
        principal point ``cx`` in pixels is at NDC ``(cx + 0.5)/W``.
        """
        w2c = np.eye(4) if world_to_camera is None else _as_matrix(world_to_camera, "")
        p = _pinhole(fx / width, fy / height, ((cx + 0.5) / width, (cy + 0.5) / height))
        return cls(w2c, w2c @ p, width, height, "center", depth)

    def with_size(self, width: int, height: int) -> Camera:
        """The same projection over a display window of another pixel count."""
        return replace(self, width=width, height=height)

    # matrices ---------------------------------------------------------------
    @property
    def camera_to_world(self) -> np.ndarray:
        """Inverse of `world_to_camera`."""
        if "c2w" not in self._cache:
            self._cache["c2w"] = np.linalg.inv(self.world_to_camera)
        return self._cache["c2w"]

    @property
    def camera_to_ndc(self) -> np.ndarray:
        """Projection from camera space to NDC: ``inverse(w2c) @ w2ndc``."""
        if "c2n" not in self._cache:
            self._cache["c2n"] = self.camera_to_world @ self.world_to_ndc
        return self._cache["c2n"]

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width), the shape of the image arrays."""
        return (self.height, self.width)

    # pixels and rays --------------------------------------------------------
    def pixel_ndc(self, offsets=None) -> np.ndarray:
        """NDC of every pixel's sample point, shape (H, W, 2) as (u, v).

        `offsets`, optional (dx, dy) in pixels, shifts every sample (used for
        supersampling: offsets in [-0.5, 0.5] cover the pixel's footprint).
        """
        shift = 0.5 if self.sampling == "center" else 0.0
        dx, dy = (0.0, 0.0) if offsets is None else offsets
        u = (np.arange(self.width) + shift + dx) / self.width
        v = (np.arange(self.height) + shift + dy) / self.height
        # Filled in place: meshgrid's two copies and their stack would pass
        # over the image three times
        ndc = np.empty((self.height, self.width, 2))
        ndc[..., 0] = u[None, :]
        ndc[..., 1] = v[:, None]
        return ndc

    def ndc_rays(self, ndc) -> tuple[np.ndarray, np.ndarray]:
        """Camera-space rays through NDC points.

        Parameters
        ----------
        ndc : array_like of shape (..., 2)

        Returns
        -------
        origins : ndarray of shape (..., 3)
            The ray's point on the plane z = 0 (the eye, for a pinhole).
        directions : ndarray of shape (..., 3)
            Unit vectors pointing into the scene (towards +W).
        """
        ndc = np.asarray(ndc, np.float64)
        u, v = ndc[..., 0], ndc[..., 1]
        c, k0, ku, kv = self._ray_terms()
        a, b, wc = c[:3, 0], c[:3, 1], c[:3, 3]
        if u.size >= COMPILED_RAYS_MIN:
            # Many rays: the same arithmetic compiled, one pass per ray
            from ._camera_kernels import ndc_rays

            # zeros: the kernel writes the origins of an offset camera only
            origin = np.zeros((u.size, 3))
            direction = np.empty((u.size, 3))
            ndc_rays(np.ascontiguousarray(u).ravel(), np.ascontiguousarray(v).ravel(),
                     k0, ku, kv, np.ascontiguousarray(wc), np.ascontiguousarray(c),
                     self._offset_rays(), origin, direction)  # fmt: skip
            return origin.reshape(*u.shape, 3), direction.reshape(*u.shape, 3)
        direction = np.empty((*u.shape, 3))
        for i in range(3):
            direction[..., i] = k0[i] + u * ku[i] + v * kv[i]
        # Orient towards increasing W (the side in front of the camera) and
        # normalize in one pass: divide by +-|d| (a masked flip of every
        # pixel costs more than the whole division)
        front = direction[..., 0] * wc[0] + direction[..., 1] * wc[1]
        front += direction[..., 2] * wc[2]
        norm = np.sqrt(np.einsum("...i,...i->...", direction, direction))
        direction /= np.copysign(norm, front)[..., None]
        origin = np.zeros_like(direction)
        d1, d2 = c[3, 0] - u * c[3, 3], c[3, 1] - v * c[3, 3]
        if np.any(d1 != 0) or np.any(d2 != 0):
            # Not a pinhole at the origin: the ray's point with z = 0 (Cramer
            # on the two planes' x, y coefficients)
            n1x, n1y = a[0] - u * wc[0], a[1] - u * wc[1]
            n2x, n2y = b[0] - v * wc[0], b[1] - v * wc[1]
            det = n1x * n2y - n1y * n2x
            with np.errstate(divide="ignore", invalid="ignore"):
                origin[..., 0] = (-d1 * n2y + d2 * n1y) / det
                origin[..., 1] = (-d2 * n1x + d1 * n2x) / det
            origin[det == 0] = 0.0
        return origin, direction

    def _ray_terms(self):
        """(camera_to_ndc, k0, ku, kv) of :meth:`ndc_rays`.

        Planes X - u W = 0 and Y - v W = 0 in camera space (n.p + d = 0),
        n1 = A - u Wc, n2 = B - v Wc. Their cross product is bilinear in
        (u, v) and Wc x Wc = 0, so the direction is affine in (u, v):
        A x B + u (B x Wc) - v (A x Wc): three constant vectors, no
        per-pixel cross products.
        """
        c = self.camera_to_ndc
        a, b, wc = c[:3, 0], c[:3, 1], c[:3, 3]
        return c, np.cross(a, b), np.cross(b, wc), -np.cross(a, wc)

    def _offset_rays(self) -> bool:
        """False for a pinhole at the origin (every ray's origin is 0)."""
        c = self.camera_to_ndc
        return bool(c[3, 0] != 0 or c[3, 1] != 0 or c[3, 3] != 0)

    def _pixel_rays(self, offsets=None) -> tuple[np.ndarray, np.ndarray]:
        """``ndc_rays(pixel_ndc(offsets))``; for many pixels in one compiled
        pass that makes each pixel's NDC as it goes (no NDC arrays), the
        same values bit for bit."""
        if self.width * self.height < COMPILED_RAYS_MIN:
            return self.ndc_rays(self.pixel_ndc(offsets))
        from ._camera_kernels import pixel_rays

        c, k0, ku, kv = self._ray_terms()
        shift = 0.5 if self.sampling == "center" else 0.0
        dx, dy = (0.0, 0.0) if offsets is None else offsets
        n = self.width * self.height
        # zeros: the kernel writes the origins of an offset camera only (a
        # pinhole's stay the zeros it is given, pages never written)
        origin, direction = np.zeros((n, 3)), np.empty((n, 3))
        pixel_rays(self.width, self.height, shift, float(dx), float(dy), k0, ku, kv,
                   c[:3, 3], c, self._offset_rays(), origin, direction)  # fmt: skip
        shape = (self.height, self.width, 3)
        return origin.reshape(shape), direction.reshape(shape)

    def rays(self, offsets=None) -> tuple[np.ndarray, np.ndarray]:
        """Camera-space ray (origin, unit direction) of every pixel, (H, W, 3).

        The pixel-centre rays (no `offsets`) are computed once per camera and
        returned read-only: every reconstruction and shadow pass needs them.
        """
        if offsets is not None:
            return self._pixel_rays(offsets)
        shared = self._shared_rays()
        if shared is None:
            o, d = self._pixel_rays()
            o.flags.writeable = False
            d.flags.writeable = False
            shared = _Rays(o, d)
            _SHARED_RAYS[self._rays_key()] = shared
            self._cache["rays"] = shared
        return shared.origin, shared.direction

    def ray_source(self, *, reads: int | None = None) -> tuple:
        """The pixel-centre rays as the compiled per-pixel passes take them.

        ``(origin, direction)``, flat (H * W, 3), where :meth:`rays` made
        them already; else the camera's terms, from which each pass makes a
        pixel's ray as it reads it: the same values bit for bit, without the
        two (H, W, 3) arrays (96 bytes a pixel of fresh memory). Once this
        camera's passes have made :data:`RAY_TERMS_PASSES` times its pixels'
        rays so, the arrays are made for the next ones.

        Parameters
        ----------
        reads : int, optional
            How many rays the pass reads; None: every pixel's once.
        """
        shared = self._shared_rays()
        n = self.width * self.height
        if shared is None and (
            n < COMPILED_RAYS_MIN or self._made_rays(reads) > RAY_TERMS_PASSES * n
        ):
            # A small image's rays come from numpy's passes (rays()), whose
            # last bits the compiled ones need not share; a camera read often
            # enough keeps its rays
            self.rays()
            shared = self._shared_rays()
        if shared is not None:
            return shared.origin.reshape(-1, 3), shared.direction.reshape(-1, 3)
        c, k0, ku, kv = self._ray_terms()
        shift = 0.5 if self.sampling == "center" else 0.0
        terms = (np.ascontiguousarray(a, np.float64) for a in (k0, ku, kv, c[:3, 3], c))
        return (self.width, self.height, shift, 0.0, 0.0, *terms, self._offset_rays())

    def _made_rays(self, reads: int | None) -> int:
        """The rays this camera's passes will have made from its terms with
        one more pass of `reads` (None: every pixel)."""
        made = self._cache.get("terms_rays", 0)
        made += self.width * self.height if reads is None else int(reads)
        self._cache["terms_rays"] = made
        return made

    def _rays_key(self) -> tuple:
        return (self.world_to_camera.tobytes(), self.world_to_ndc.tobytes(),
                self.width, self.height, self.sampling)  # fmt: skip

    def _shared_rays(self):
        """The pixel-centre rays made already for this camera or one equal
        to it, or None.

        Layers of one view each carry their own Camera: the rays are shared
        by every camera equal to this one while one of them lives (a weak
        table: they go with the last such camera).
        """
        if "rays" not in self._cache:
            shared = _SHARED_RAYS.get(self._rays_key())
            if shared is None:
                return None
            self._cache["rays"] = shared
        return self._cache["rays"]

    @property
    def is_perspective(self) -> bool:
        """True for a pinhole (diverging pixel rays), False for orthographic.

        Decided by the rays' directions, not by their origins: matrices read
        back from float32 EXR headers leave the origins ~1e-7 off zero.
        """
        _, d = self.ndc_rays(np.array([[0.0, 0.0], [1.0, 1.0]]))
        return bool(np.linalg.norm(d[0] - d[1]) > 1e-6)

    # depth <-> points ---------------------------------------------------------
    def points(self, depth, *, offsets=None) -> np.ndarray:
        """Camera-space point of every pixel from its depth.

        Parameters
        ----------
        depth : ndarray of shape (H, W)
            In this camera's depth convention; +inf or NaN where no depth.

        Returns
        -------
        points : ndarray of float64, shape (H, W, 3)
            NaN where the pixel has no depth.
        """
        depth = np.asarray(depth, np.float64)
        if depth.shape != self.shape:
            raise ValueError(
                f"`depth` has shape {depth.shape}, expected {self.shape} "
                "for this camera"
            )
        shared = self._shared_rays() if offsets is None else None
        big = depth.size >= COMPILED_RAYS_MIN
        if shared is None and offsets is None and big:
            # A pass of ray_source's count: past it, the rays' arrays
            self.ray_source()
            shared = self._shared_rays()
        if shared is not None and big:
            from ._camera_kernels import points

            out = np.empty((depth.size, 3))
            points(np.ascontiguousarray(depth).ravel(),
                   shared.origin.reshape(-1, 3), shared.direction.reshape(-1, 3),
                   self.depth == "planar", out)  # fmt: skip
            return out.reshape(*depth.shape, 3)
        if big:
            from ._camera_kernels import pixel_points

            # No rays made yet: each pixel's ray made and used in one pass
            # (the values of rays() bit for bit), without the two (H, W, 3)
            # ray arrays
            c, k0, ku, kv = self._ray_terms()
            shift = 0.5 if self.sampling == "center" else 0.0
            dx, dy = (0.0, 0.0) if offsets is None else offsets
            out = np.empty((depth.size, 3))
            pixel_points(self.width, self.height, shift, float(dx), float(dy), k0, ku,
                         kv, c[:3, 3], c, self._offset_rays(),
                         np.ascontiguousarray(depth).ravel(), self.depth == "planar",
                         out)  # fmt: skip
            return out.reshape(*depth.shape, 3)
        origin, direction = self.rays(offsets)
        if self.depth == "ray":
            t = depth
        else:
            # Planar: z = o_z + t d_z  ->  t = (z - o_z) / d_z
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (depth - origin[..., 2]) / direction[..., 2]
        finite = np.isfinite(depth)
        # inf * 0 (a zero direction component) would warn: mask first
        t = np.where(finite, t, 0.0)
        pts = origin + t[..., None] * direction
        pts[~finite] = np.nan
        return pts

    def depth_of(self, points) -> np.ndarray:
        """Depth, in this camera's convention, of camera-space points (..., 3)."""
        points = np.asarray(points, np.float64)
        if self.depth == "planar":
            return points[..., 2].copy()
        if self.is_perspective:
            return np.linalg.norm(points, axis=-1)
        # Orthographic: distance from the z = 0 plane along the ray
        _, d = self.ndc_rays(self.project(points))
        return points[..., 2] / d[..., 2]

    def world_points(self, depth) -> np.ndarray:
        """World-space point of every pixel, (H, W, 3); NaN where no depth."""
        return self.to_world(self.points(depth))

    def to_world(self, points) -> np.ndarray:
        """Camera-space points (..., 3) to this camera's world space."""
        return _apply(points, self.camera_to_world)

    def to_camera(self, points) -> np.ndarray:
        """World-space points (..., 3) to camera space."""
        return _apply(points, self.world_to_camera)

    def project(self, points) -> np.ndarray:
        """NDC (u, v) of camera-space points (..., 3)."""
        p = np.asarray(points, np.float64)
        h = _affine(p, self.camera_to_ndc)
        with np.errstate(divide="ignore", invalid="ignore"):
            return h[..., :2] / h[..., 3:4]

    def ndc_to_pixel(self, ndc) -> np.ndarray:
        """Continuous (col, row) in which pixel (i, j)'s sample is at (i, j)."""
        ndc = np.asarray(ndc, np.float64)
        shift = 0.5 if self.sampling == "center" else 0.0
        return np.stack(
            [ndc[..., 0] * self.width - shift, ndc[..., 1] * self.height - shift],
            axis=-1,
        )

    # descriptions -------------------------------------------------------------
    def field_of_view(self) -> tuple[float, float]:
        """(horizontal, vertical) field of view in degrees, edge to edge."""
        _, d = self.ndc_rays(np.array([[0, 0.5], [1, 0.5], [0.5, 0], [0.5, 1]]))
        ang = [
            math.degrees(math.acos(float(np.clip(d[a] @ d[b], -1, 1))))
            for a, b in ((0, 1), (2, 3))
        ]
        return ang[0], ang[1]

    def principal_point(self) -> tuple[float, float]:
        """NDC where the camera's +z axis lands."""
        c = self.camera_to_ndc
        h = c[2] + c[3]  # camera point (0, 0, 1)
        return float(h[0] / h[3]), float(h[1] / h[3])

    def view_differences(self, other: Camera) -> list[str]:
        """What differs between this view and `other` (empty when the same).

        Compares the sizes and the projections from camera space to NDC up to
        a common factor, within the contract's 1e-6 relative. The discarded z
        column is not compared: it does not move any pixel.
        """
        diffs = []
        if (self.width, self.height) != (other.width, other.height):
            diffs.append(
                f"size {self.width}x{self.height} vs {other.width}x{other.height}"
            )
        if self.sampling != other.sampling:
            diffs.append(f"sampling {self.sampling} vs {other.sampling}")
        a = self.camera_to_ndc[:, [0, 1, 3]]
        b = other.camera_to_ndc[:, [0, 1, 3]]
        # Best common factor s minimising |a - s b| (least squares)
        s = float(np.sum(a * b) / np.sum(b * b))
        rel = np.linalg.norm(a - s * b) / np.linalg.norm(a)
        if not rel <= SAME_VIEW_RTOL:
            fa, fb = self.field_of_view(), other.field_of_view()
            pa, pb = self.principal_point(), other.principal_point()
            if abs(fa[0] - fb[0]) > 1e-6 * max(fa[0], 1e-9):
                diffs.append(
                    f"horizontal field of view {fa[0]:.4g} vs {fb[0]:.4g} degrees"
                )
            if abs(fa[1] - fb[1]) > 1e-6 * max(fa[1], 1e-9):
                diffs.append(
                    f"vertical field of view {fa[1]:.4g} vs {fb[1]:.4g} degrees"
                )
            if max(abs(pa[0] - pb[0]), abs(pa[1] - pb[1])) > 1e-6:
                diffs.append(
                    f"principal point ({pa[0]:.4g}, {pa[1]:.4g}) vs "
                    f"({pb[0]:.4g}, {pb[1]:.4g}) in NDC"
                )
            if len(diffs) == 0 or diffs[-1].startswith(("size", "sampling")):
                diffs.append(f"projection differs by {rel:.3g} (relative)")
        return diffs


def _affine(p: np.ndarray, m: np.ndarray) -> np.ndarray:
    # Column by column, not matmul: (N, 3) @ (3, 4) goes through BLAS with a
    # strided copy and is ~20x slower for millions of rows
    out = np.empty((*p.shape[:-1], 4))
    for j in range(4):
        out[..., j] = p[..., 0] * m[0, j] + p[..., 1] * m[1, j]
        out[..., j] += p[..., 2] * m[2, j] + m[3, j]
    return out


def _apply(points, m: np.ndarray) -> np.ndarray:
    p = np.asarray(points, np.float64)
    h = _affine(p, m)
    with np.errstate(divide="ignore", invalid="ignore"):
        return h[..., :3] / h[..., 3:4]


def subsample_offsets(n: int) -> np.ndarray:
    """Stratified sub-pixel offsets of an n x n supersampling grid.

    Returns
    -------
    offsets : ndarray of shape (n * n, 2)
        (dx, dy) in pixels, the centres of an n x n grid over
        [-0.5, 0.5]^2, row by row from the top (dy grows downwards, as image
        rows do). ``n = 1`` gives the single offset (0, 0): the pixel's own
        sample point.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"`supersample` must be an integer >= 1, got {n!r}")
    c = (np.arange(n) + 0.5) / n - 0.5
    dx, dy = np.meshgrid(c, c)
    return np.stack([dx.ravel(), dy.ravel()], axis=-1)


def require_same_view(a: Camera, b: Camera, names=("A", "B")) -> None:
    """Raise ViewMismatchError naming what differs unless `a` and `b` match."""
    diffs = a.view_differences(b)
    if diffs:
        raise ViewMismatchError(
            f"{names[0]} and {names[1]} are not the same view ({'; '.join(diffs)})"
        )
