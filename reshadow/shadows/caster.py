"""Shadow maps by ray casting against a reconstructed caster (thesis 5.1).

From every receiver point a ray goes to each light; a ray that meets the
caster's reconstruction before reaching the light makes the point shadowed
from that light. Area lights are sampled, giving fractional (soft) results.

Numerics: the caster's BVH is built in coordinates relative to the centre of
its bounding box (ray origins are moved the same way, in float64, before the
float32 conversion Embree needs). Far from the camera-space origin
(|x| = 1e4..1e6) this keeps the float32 grid as fine as the mesh's own extent
allows instead of as coarse as its distance from the origin. Ray origins are
pushed off the receiver by ``RAY_OFFSET_REL`` times their magnitude in that
frame plus ``RAY_OFFSET_ABS`` (see :mod:`reshadow._constants`), along the
surface normal when one is given (to the light's side; a light within
``GRAZING_SIDE_COS`` of the receiver's plane counts as on the camera's side),
else along the ray. A ray to a point light then aims from the pushed origin
at the light and stops twice the push short of it, so that a light exactly
at a caster vertex lights what it would light from just off the caster on
its own side: aiming parallel to the unpushed ray would shift the ray's end
sideways by the push, into the faces around that vertex.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Literal

import numpy as np

from .._constants import GRAZING_SIDE_COS, RAY_OFFSET_ABS, RAY_OFFSET_REL
from .._instrument import count
from .._validation import validate_method
from ..arrays import pixel_values
from .lights import Light, light_shares

__all__ = ["ShadowCaster", "shadow_fraction", "shadow_map", "grid_normals"]

Engine = Literal["auto", "heightfield", "embree_direct", "embree"]

#: Receiver points per batch of rays: bounds the temporaries (~150 MB).
CHUNK = 1 << 20


class ShadowCaster:
    """A caster mesh in a ray-casting BVH, reusable for many shadow queries.

    Parameters
    ----------
    mesh : Mesh or callable
        The caster's surface in camera space (:func:`reshadow.surface.reconstruct`),
        or a function of no arguments that builds it: it is then called
        when the first ray that `proxy` lets through is cast, and never if
        none is (a caster no shadow ray reaches costs nothing to build).
    engine : {'auto', 'heightfield', 'embree_direct', 'embree'}, optional
        Ray backend (:func:`reshadow.shadows.ray.get_backend`). 'auto' takes
        'heightfield' when `camera` is given and every vertex is in front of
        it, else the fastest installed BVH backend.
    camera : Camera, optional
        The camera `mesh` was reconstructed in (the downsampled one at a
        ``density`` > 1): the heightfield backend needs it.
    proxy : ProxyScene, optional
        With a callable `mesh`: which rays may meet it
        (:class:`reshadow.shadows.ray._proxy.ProxyScene`); its box and
        origin are the caster's.
    scene : PlaneScene, optional
        With a callable `mesh` instead of a `proxy`: the scene that answers
        for that mesh without building it (a caster that is one plane,
        :class:`reshadow.shadows.ray._plane.PlaneScene`); its box and
        origin are the caster's, and `mesh` is called only when the mesh
        itself is asked for.

    Attributes
    ----------
    backend : str
        The backend the scene was built with ('' when the mesh is empty or
        not built yet).
    bounds : ndarray of shape (2, 3) or None
        The mesh's bounding box in camera space (None when empty); a
        deferred mesh is built when it is asked for.
    """

    def __init__(self, mesh, *, engine: str = "auto", camera=None, proxy=None,
                 scene=None):  # fmt: skip
        from .ray import BACKENDS

        validate_method(engine, ("auto", *BACKENDS), "engine")
        self.engine = engine
        self.camera = camera
        self.backend = ""
        self._scene = None
        self._make = None
        # A built deferred caster's maker, where its mesh is not kept
        self._remake = None
        self._proxy = None
        self.origin = np.zeros(3)
        self._bounds = None
        # A deferred mesh is built once, by the first thread whose rays need
        # it; the others wait for it
        self._lock = threading.Lock()
        if callable(mesh) and scene is not None:
            self._mesh = None
            self._scene, self._remake, self.backend = scene, mesh, "plane"
            self._bounds, self.origin = scene.bounds, scene.origin
            return
        if callable(mesh):
            if proxy is None:
                raise TypeError("a deferred caster mesh needs its `proxy`")
            self._mesh = None
            if not proxy.is_empty:
                # The local frame is the proxy's, which holds the mesh
                self._make, self._proxy = mesh, proxy
                self.origin = proxy.origin
            return
        self._mesh = mesh
        if mesh.is_empty:
            return
        # Local frame: the centre of the bounding box (why: module docstring)
        self._bounds = mesh.bounds
        lo, hi = self._bounds
        self.origin = 0.5 * (lo + hi)
        self._build(mesh)

    @property
    def bounds(self):
        """The mesh's box (2, 3) in camera space, None when empty."""
        self._realize()
        return self._bounds

    def _build(self, mesh) -> None:
        from .ray import get_backend

        if mesh.is_empty:
            return
        engine, camera = self.engine, self.camera
        if engine in ("auto", "heightfield") and camera is not None:
            from .ray import _heightfield

            # In the local frame, rounded to float32 as the scene stores
            # them: the float64 difference cast on output, the values of
            # (vertices - origin).astype(float32) without its float64 copy
            local = np.empty(mesh.vertices.shape, np.float32)
            np.subtract(mesh.vertices, self.origin, out=local, casting="same_kind")
            self._scene = _heightfield.build(
                local, mesh.faces, camera=camera, origin=self.origin
            )
            del local
            if self._scene is not None:
                self.backend = "heightfield"
                return
        if engine == "heightfield":
            raise ValueError(
                "engine 'heightfield' needs the `camera` the caster was "
                "reconstructed in, with every vertex in front of it"
            )
        name = get_backend(engine).__name__ if engine == "auto" else engine
        self.backend = name.rsplit("._", 1)[-1]
        self._scene = get_backend(engine).build(mesh.vertices - self.origin, mesh.faces)

    @property
    def mesh(self):
        """The caster's surface (built now if it was deferred).

        A deferred one in a heightfield scene is made again at each call, a
        new mesh each time: the scene keeps its own float32 copy of the
        vertices, not the mesh, and the caster keeps the function that
        made it (its depth and labels) instead.
        """
        self._realize()
        if self._mesh is None and self._remake is not None:
            return self._remake()
        return self._mesh

    def _realize(self) -> None:
        if self._make is None and (self._mesh is not None or self._remake is not None):
            return
        with self._lock:
            if self._make is None:
                if self._mesh is None and self._remake is None:
                    from ..surface import Mesh

                    self._mesh = Mesh.empty()
                return
            # Forgotten once it succeeds: a build that raises raises again
            # at the next query (never read as a caster with nothing in it).
            # The scene is in place before the maker goes: a thread reading
            # is_empty meanwhile never sees neither
            mesh = self._make()
            if not mesh.is_empty:
                self._bounds = mesh.bounds
            self._build(mesh)
            if self.backend == "heightfield":
                # The scene holds the vertices (float32, local): the mesh's
                # float64 ones are not kept beside them (`mesh` makes it
                # again for a caller who asks)
                self._remake = self._make
            else:
                self._mesh = mesh
            self._make = None
            count("deferred_caster_builds")

    @property
    def is_empty(self) -> bool:
        """True when the caster has no triangles (it shadows nothing)."""
        return self._scene is None and self._make is None

    def scene_occluded(self, origins, directions, tmax) -> np.ndarray:
        """Hit test of rays whose origins are already in the local frame."""
        n = len(origins)
        if self.is_empty or n == 0:
            return np.zeros(n, bool)
        if self._make is not None:
            # Built for the first ray that may meet it; then every ray is
            # the built scene's (its pyramid rejects a miss as fast as the
            # proxy's)
            count("deferred_caster_rays", n)
            if not self._proxy.any_maybe(origins, directions, tmax):
                return np.zeros(n, bool)
            self._realize()
            if self._scene is None:
                return np.zeros(n, bool)
        return self._scene.occluded(origins, directions, tmax)

    def occluded(self, origins, directions, tmax) -> np.ndarray:
        """Hit test of rays given in camera space (origins float64 (n, 3))."""
        return self.scene_occluded(
            np.asarray(origins, np.float64) - self.origin, directions, tmax
        )


def grid_normals(points) -> np.ndarray:
    """Unit normals of a grid of points (M, N, 3) by central differences.

    One-sided differences where a neighbour has no point; NaN where neither
    side has one. Oriented towards the camera (negative z component).
    """
    from ..surface._kernels import grid_normals as kernel

    p = np.ascontiguousarray(points, np.float64)
    if p.ndim != 3 or p.shape[-1] != 3:
        raise ValueError(f"`points` must have shape (M, N, 3), got {p.shape}")
    out = np.empty_like(p)
    kernel(p, out.reshape(-1, 3))
    return out


def depth_normals_at(depth, camera, rows, cols, *, points=None, own=None):
    """:func:`grid_normals` of a depth image's points at pixels (rows, cols).

    A normal reads its own point and its four edge neighbours'. For fewer
    normals than a third of the pixels each of those rays is made as it is
    read; for more, the points of every pixel once (one ray each, and an
    array of 24 bytes a pixel of fresh memory) cost less, and are returned
    for the next query. The same values either way.

    Parameters
    ----------
    depth : ndarray of float64, shape (M, N)
        `camera`'s convention; not finite: no point.
    camera : Camera
    rows, cols : ndarray of int, shape (K,)
    points : ndarray of shape (M, N, 3), optional
        ``camera.points(depth)`` where it is made already.
    own : ndarray of float64, shape (K, 3), optional
        Filled with each pixel's own point (the one its normal is made
        around: the grid's, or as :func:`~reshadow._camera_kernels.points_at`
        makes it), in the same pass.

    Returns
    -------
    normals : ndarray of float64, shape (K, 3)
    points : ndarray of shape (M, N, 3) or None
        The points of every pixel where they were used.
    """
    from ..surface._kernels import grid_normals_at, grid_normals_of_depth

    out = np.empty((len(rows), 3))
    if points is None and 3 * len(rows) < depth.size:
        rays = camera.ray_source(reads=5 * len(rows))
        grid_normals_of_depth(depth, rays, camera.depth == "planar", rows, cols, out,
                              points=own)  # fmt: skip
        return out, None
    if points is None:
        points = camera.points(depth)
    grid_normals_at(points, rows, cols, out)
    if own is not None:
        pixel_values(points, rows, cols, out=own)
    return out, points


def _check_points(points) -> np.ndarray:
    arr = np.asarray(points, np.float64)
    if arr.ndim < 2 or arr.shape[-1] != 3 or arr.size == 0:
        raise ValueError(
            f"`points` must be a non-empty array of shape (M, N, 3), got shape "
            f"{arr.shape}"
        )
    return arr


def _light_rays(light: Light, samples: int):
    """(targets (S, 3) or None, direction (3,) or None) of one light."""
    if light.type == "directional":
        d = -np.asarray(light.direction, np.float64)
        return None, d / np.linalg.norm(d)
    n = samples if light.is_area else 1
    return light.sample_points(n), None


def shadow_fraction(
    points,
    caster,
    lights: Sequence[Light],
    *,
    samples: int = 1,
    offset=None,
    normals="auto",
    per_light: bool = False,
    engine: str = "auto",
) -> np.ndarray:
    """Fraction of the light that a caster blocks at each receiver point.

    Parameters
    ----------
    points : ndarray of shape (M, N, 3)
        Receiver points in the shared camera space; NaN where the receiver
        has no depth. Any leading shape (..., 3) works.
    caster : Mesh or ShadowCaster
        The caster's reconstructed surface; pass a :class:`ShadowCaster` to
        reuse its BVH across calls.
    lights : sequence of Light
        Lights in the same camera space.
    samples : int, optional
        Shadow rays per area light (sphere, rect); point and directional
        lights always take one.
    offset : float or ndarray of shape (M, N), optional
        Distance the ray origin is pushed off the receiver. None: scaled to
        each point's magnitude (``RAY_OFFSET_REL``, ``RAY_OFFSET_ABS``).
    normals : ndarray of shape (M, N, 3) or 'auto' or None, optional
        Receiver normals: the offset goes along the normal (turned towards
        the light), which stays off the surface at grazing light where an
        offset along the ray does not. 'auto' (default) estimates them from
        the grid of `points` (:func:`grid_normals`) when `points` is 3-D;
        None offsets along the ray.
    per_light : bool, optional
        Return one map per light, shape (L, M, N), instead of their sum
        weighted by :func:`reshadow.shadows.lights.light_shares`.
    engine : {'auto', 'heightfield', 'embree_direct', 'embree'}, optional
        Ray backend; a bare mesh has no camera, so 'auto' takes a BVH
        backend (pass a :class:`ShadowCaster` built with its camera for the
        heightfield).

    Returns
    -------
    blocked : ndarray of float32, shape (M, N) or (L, M, N)
        0 where the light reaches the point, 1 where all of it is blocked;
        NaN where `points` is NaN. A point light at the receiver point itself
        counts as reaching it. With no lights, zeros.

    Raises
    ------
    ValueError
        If `points` is not of shape (..., 3), or `samples` < 1.

    Examples
    --------
    >>> import numpy as np
    >>> from reshadow.surface import Mesh
    >>> from reshadow.shadows.lights import Light
    >>> plane = np.zeros((4, 4, 3)); plane[..., 2] = 5.0
    >>> light = Light("point", position=(0.0, 5.0, 0.0))
    >>> float(shadow_fraction(plane, Mesh.empty(), [light]).max())
    0.0
    """
    pts = _check_points(points)
    if int(samples) != samples or samples < 1:
        raise ValueError(f"`samples` must be an integer >= 1, got {samples}")
    lights = list(lights)
    if not isinstance(caster, ShadowCaster):
        caster = ShadowCaster(caster, engine=engine)
    shape = pts.shape[:-1]
    flat = pts.reshape(-1, 3)
    # Points with depth, in one compiled pass
    from ..surface._kernels import finite_rows

    good = np.empty(flat.shape[0], bool)
    finite_rows(np.ascontiguousarray(flat), good)
    out = np.zeros((len(lights), flat.shape[0]), np.float32)
    nrm = None
    if isinstance(normals, str):
        validate_method(normals, ("auto",), "normals")
        normals = grid_normals(pts) if pts.ndim == 3 else None
    if normals is not None:
        nrm = np.asarray(normals, np.float64).reshape(-1, 3)
        if nrm.shape != flat.shape:
            raise ValueError(
                f"`normals` must have shape {pts.shape}, got "
                f"{np.asarray(normals).shape}"
            )
    off = None
    if offset is not None:
        off = np.broadcast_to(np.asarray(offset, np.float64), shape).reshape(-1)
    every = bool(good.all())
    # Every point has depth (a receiver filling the frame): chunks are
    # slices; else the ray set-up reads the points with depth by index (no
    # gathered copies)
    idx = None if every else np.flatnonzero(good)
    n = len(good) if every else len(idx)
    # Contiguous once (a scalar offset is a broadcast view until here), not
    # at every chunk
    flat = np.ascontiguousarray(flat)
    if nrm is not None:
        nrm = np.ascontiguousarray(nrm)
    if off is not None:
        off = np.ascontiguousarray(off)
    count("shadow_points", n * len(lights))
    if not caster.is_empty and n:
        for li, light in enumerate(lights):
            if not light.casts_shadows:
                continue  # a dome: no shadow here (its row stays 0)
            targets, direction = _light_rays(light, int(samples))
            for s in range(0, n, CHUNK):
                if every:
                    sel = slice(s, s + CHUNK)
                    out[li, sel] = _blocked(
                        caster, flat[sel], targets, direction,
                        None if nrm is None else nrm[sel],
                        None if off is None else off[sel], light=light,
                    )  # fmt: skip
                else:
                    sel = idx[s : s + CHUNK]
                    out[li, sel] = _blocked(
                        caster, flat, targets, direction, nrm, off, light=light,
                        at=sel,
                    )  # fmt: skip
    # NaN where no point, by a broadcast where (a boolean index on the
    # second axis takes numpy's general path)
    np.copyto(out, np.nan, where=~good)
    out = out.reshape((len(lights),) + shape)
    if per_light:
        return out
    if not lights:
        res = np.zeros(shape, np.float32)
        res[~good.reshape(shape)] = np.nan
        return res
    w = light_shares(lights).astype(np.float32)
    return np.tensordot(w, out, axes=1).astype(np.float32)


def _blocked(caster, p, targets, direction, nrm, off, *, light=None,
             at=None) -> np.ndarray:  # fmt: skip
    """Blocked fraction for points p (n, 3) from one light's samples.

    `at` (k,): for the points p[at] only (and their `nrm`, `off`), read by
    index.

    With several samples of an area `light`, each sample's ray counts by its
    irradiance at the point (:func:`reshadow.shadows.radiometry.sample_weights`,
    normals `nrm` or none): ``sum_k w_k hit_k / sum_k w_k``, the fraction of
    the light's irradiance blocked; the plain mean where the weights sum to 0
    (a light behind the surface). Without `light`, the plain mean.
    """
    from ..surface._kernels import shadow_rays

    wts = None
    if light is not None and light.is_area and targets is not None and len(targets) > 1:
        from .radiometry import sample_weights

        if at is not None:
            # The weights take the points themselves: gathered once here
            p = p[at]
            nrm = None if nrm is None else nrm[at]
            off = None if off is None else off[at]
            at = None

        normals = np.full((len(p), 3), np.nan) if nrm is None else nrm
        wts = sample_weights(light, p, normals, len(targets))

    n = len(p) if at is None else len(at)
    p = np.ascontiguousarray(p, np.float64)
    nrm = np.zeros((0, 3)) if nrm is None else np.ascontiguousarray(nrm, np.float64)
    off = np.zeros(0) if off is None else np.ascontiguousarray(off, np.float64)
    o = np.empty((n, 3), np.float32)
    d = np.empty((n, 3), np.float32)
    t = np.empty(n, np.float32)
    nan3 = np.full(3, np.nan)
    if direction is not None:
        rays = [(nan3, np.asarray(direction, np.float64))]
    else:
        rays = [(np.asarray(x, np.float64), nan3) for x in targets]
    acc = np.zeros(n, np.float64 if wts is not None else np.float32)
    for k, (target, dvec) in enumerate(rays):
        # Ray set-up in one compiled pass: local frame, offset (why: module
        # docstring), direction, extent; t <= 0: light at the point (lit)
        shadow_rays(
            p, caster.origin, target, dvec, nrm, off,
            RAY_OFFSET_REL, RAY_OFFSET_ABS, GRAZING_SIDE_COS, o, d, t, idx=at,
        )  # fmt: skip
        ok = t > 0
        if ok.all():
            hit = caster.scene_occluded(o, d, t)
        elif ok.any():
            hit = np.zeros(n, bool)
            hit[ok] = caster.scene_occluded(o[ok], d[ok], t[ok])
        else:
            continue
        if wts is None:
            acc += hit
        else:
            acc += wts[k] * hit
    if wts is None:
        return acc / len(rays)
    total = wts.sum(0)
    # Hits again, unweighted, only where no sample gives light (rare: a
    # light wholly behind the surface); elsewhere the weighted mean
    dark = ~(total > 0)
    if dark.any():
        acc[dark] = _blocked(
            caster, p[dark], targets, direction,
            nrm[dark] if len(nrm) else None, off[dark] if len(off) else None,
        )  # fmt: skip
        total[dark] = 1.0
    return (acc / total).astype(np.float32)


def shadow_map(points, caster, lights, **kwargs) -> np.ndarray:
    """The thesis' shadow map: ``1 - shadow_fraction(...)`` (1 lit, 0 shadowed).

    Takes the arguments of :func:`shadow_fraction`.
    """
    return (1.0 - shadow_fraction(points, caster, lights, **kwargs)).astype(np.float32)
