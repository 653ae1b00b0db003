"""Whether a caster can shadow a receiver at all: a plane between them.

A shadow ray runs from a receiver point (pushed off its surface) to a point
of a light, so every ray lies in the convex hull of the receiver's points
and the light (swept to infinity for a directional light). A caster's
reconstruction lies in the convex hull of its vertices: for a reconstruction
not yet built (:func:`~reshadow.shadows.geometry.build_caster` defers it),
of its pixels' points and, with a back completion, their rays' points at
the back's limit depth (every vertex is a mean of pixel points, or such a
vertex moved along its own ray no deeper than that limit: the bound of
:mod:`reshadow.shadows.ray._proxy`). A linear function takes its extremes
over a hull at its vertices, so if some direction ``n`` has ``n . x`` over
the hull of the rays wholly above its largest value over the caster, no ray
meets the caster, whatever the triangles between.

The direction tried is the caster's flattest axis (the least-variance axis
of its points), either way round: a ground plate's normal keeps what stands
on the ground and the lights above it on one side. Everything is widened by
``CULL_MARGIN_REL`` of the scene's scale and the rays' origin offset. A
test that fails says nothing: the rays are cast.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._constants import CULL_MARGIN_REL, RAY_OFFSET_ABS

__all__ = [
    "Reach", "caster_reach", "depth_reach", "plane_reach", "cannot_shadow",
    "out_of_reach",
]  # fmt: skip

#: Points the caster's flattest axis is estimated from, at most: the axis
#: only picks the direction tried; the extents along it use every point.
_AXIS_POINTS = 1 << 14


@dataclass(frozen=True)
class Reach:
    """A caster's extent along one axis.

    Attributes
    ----------
    normal : ndarray of shape (3,)
        Unit axis (camera space).
    low, high : float
        The smallest and largest ``normal . x`` over every point the
        caster's reconstruction can hold.
    scale : float
        Its largest coordinate magnitude (for the margins).
    """

    normal: np.ndarray
    low: float
    high: float
    scale: float


def _flattest(points) -> np.ndarray | None:
    """The least-variance axis of the finite rows of `points` (k, 3)."""
    p = points[np.isfinite(points).all(-1)]
    if len(p) == 0:
        return None
    if len(p) < 3:
        return np.array([0.0, 0.0, 1.0])
    _, vec = np.linalg.eigh(np.cov((p - p.mean(0)).T))
    return vec[:, 0]  # ascending eigenvalues: the first is the flattest


def caster_reach(vertices) -> Reach | None:
    """The :class:`Reach` of a built caster's vertices (V, 3)."""
    v = np.asarray(vertices, np.float64).reshape(-1, 3)
    n = _flattest(v[:: max(1, len(v) // _AXIS_POINTS)])
    if n is None:
        return None
    v = v[np.isfinite(v).all(-1)]
    along = v @ n
    return Reach(n, float(along.min()), float(along.max()), float(np.abs(v).max()))


def _sampled_axis(z, camera, rays, planar):
    """(points (k, 3), their flattest axis or None) of a strided subset of
    the pixels (the axis only picks the direction tried; the extents along
    it use every point)."""
    from .._camera_kernels import points_at

    k = max(1, z.size // _AXIS_POINTS)
    flat = np.arange(0, z.size, k)
    pts = np.empty((flat.size, 3))
    points_at(z, rays, planar, flat // z.shape[1], flat % z.shape[1], pts)
    return pts, _flattest(pts)


def depth_reach(depth, camera, *, zdeep=None) -> Reach | None:
    """The :class:`Reach` of a depth image's reconstruction before it is
    built: its pixels' points and, with `zdeep` (the back's limit, camera
    space z), their rays' points there. None when no pixel has a point."""
    from .._camera_kernels import extent_along

    z = np.ascontiguousarray(depth, np.float64)
    rays = camera.ray_source()
    planar = camera.depth == "planar"
    _, n = _sampled_axis(z, camera, rays, planar)
    if n is None:
        return None
    lo, hi, big = extent_along(z, rays, planar, n, zdeep)
    if not hi >= lo:
        return None
    return Reach(n, lo, hi, big)


def plane_reach(depth, camera, tol_rel: float):
    """(Reach, box) of a depth image whose points all lie within
    ``tol_rel * L`` of one plane across their flattest axis, L the largest
    coordinate magnitude about the centre of their box (the local
    frame's); None for any other.

    `box` (2, 3) is the points' camera-space box, from the same pass. The
    strided subset the axis comes from must lie within the same bound of
    its own box's: an image off the plane is ruled out before the pass (a
    plane's points are off it by their float32 rounding and pass both)."""
    from .._camera_kernels import extent_along

    z = np.ascontiguousarray(depth, np.float64)
    rays = camera.ray_source(reads=z.size)
    planar = camera.depth == "planar"
    pts, n = _sampled_axis(z, camera, rays, planar)
    if n is None:
        return None
    p = pts[np.isfinite(pts).all(-1)]
    along = p @ n
    half = 0.5 * float((p.max(0) - p.min(0)).max())
    if np.ptp(along) > tol_rel * half:
        return None
    lo, hi, big = extent_along(z, rays, planar, np.vstack([n, np.eye(3)]))
    half = 0.5 * float((hi[1:] - lo[1:]).max())
    if not (hi[0] >= lo[0] and hi[0] - lo[0] <= tol_rel * half):
        return None
    return Reach(n, float(lo[0]), float(hi[0]), big), np.stack([lo[1:], hi[1:]])


def _light_low(light, n) -> float:
    """The smallest ``n . x`` over a light's points; -inf when a
    directional light's rays go down `n` (their hull has no lower end)."""
    if light.type == "directional":
        up = -np.asarray(light.direction, np.float64)
        # a ray p + t up, t > 0, never goes below n . p unless up turns down
        return np.inf if float(n @ up) >= 0.0 else -np.inf
    pos = np.asarray(light.position, np.float64)
    if light.type == "sphere":
        return float(n @ pos) - float(light.radius)
    if light.type == "rect":
        u, v = np.asarray(light.u, np.float64), np.asarray(light.v, np.float64)
        return float(min(n @ c for c in (pos, pos + u, pos + v, pos + u + v)))
    return float(n @ pos)


def cannot_shadow(reach: Reach, depth, camera, lights, *, offset: float = 0.0) -> bool:
    """True when no shadow ray from a receiver's pixels to any of the
    `lights` can meet the caster of `reach` (module docstring); False when
    that cannot be told.

    Parameters
    ----------
    reach : Reach
    depth : ndarray of shape (M, N)
        The receiver's depth its rays start from (`camera`'s convention).
    camera : Camera
    lights : sequence of Light
        Lights that cast shadows, in the same camera space.
    offset : float, optional
        The largest offset of a ray's origin off its point beyond the usual
        one (a quantized depth's step).
    """
    if not lights:
        return True
    lights = list(lights)
    # Either way round, the lights first (no pass over the pixels)
    sides = []
    for sign in (1.0, -1.0):
        n = sign * reach.normal
        high = reach.high if sign > 0 else -reach.low
        if all(_light_low(light, n) > high for light in lights):
            sides.append((sign, high))
    if not sides:
        return False
    from .._camera_kernels import extent_along

    z = np.ascontiguousarray(depth, np.float64)
    lo, hi, big = extent_along(z, camera.ray_source(), camera.depth == "planar",
                               reach.normal)  # fmt: skip
    if not hi >= lo:
        return True  # no receiver point: no ray
    # The usual origin offset is RAY_OFFSET_REL of a coordinate, far inside
    # CULL_MARGIN_REL (reshadow._constants), as is float32 rounding
    scale = max(reach.scale, big, 1.0)
    for light in lights:
        scale = max(scale, float(np.abs(np.asarray(light.position, float)).max()))
    margin = CULL_MARGIN_REL * scale + RAY_OFFSET_ABS + float(offset)
    for sign, high in sides:
        floor = lo if sign > 0 else -hi
        n = sign * reach.normal
        if floor - margin > high + margin and all(
            _light_low(light, n) > high + margin for light in lights
        ):
            return True
    return False


def out_of_reach(depth, receiver, caster, lights, settings) -> bool:
    """Whether a plane keeps `receiver` (a DepthImage whose rays start at
    `depth`, its geometry depth) and `lights` from `caster` (a
    :class:`~reshadow.shadows.geometry.Caster`): then no exact ray from a
    pixel's centre meets it, every blocked fraction is 0 and nothing
    darkens (a dome's row too, where its sky is not used). Not for sub-pixel
    receiver points (``supersample``), a self map (the receiver darkens
    itself) or the approximate backends: False there.

    `depth` may be a callable returning it, called only when the test is
    made."""
    if (
        caster.reach is None
        or settings.method != "raycast"
        or settings.supersample != 1
        or settings.double == "selfmap"
    ):
        return False
    lights = [light for light in lights if light.casts_shadows]
    z = depth() if callable(depth) else depth
    return cannot_shadow(caster.reach, z, receiver.camera, lights,
                         offset=receiver.zstep or 0.0)  # fmt: skip
