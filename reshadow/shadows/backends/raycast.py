"""Exact shadows: rays against the caster's reconstruction (Embree).

The reference backend, :func:`reshadow.shadows.caster.shadow_fraction` behind the
shared interface of :mod:`reshadow.shadows.backends`: one shadow ray per
receiver point and light sample, tested against the BVH of the caster's
mesh. Its only approximations are the reconstruction's own.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..._instrument import count
from ..._validation import check_depth, validate_method
from ...arrays import pixel_values
from ..lights import Light

__all__ = ["fraction", "fraction_of_depth", "CASTER", "area_step", "light_steps"]

#: What the backend takes as its caster: a reconstructed mesh.
CASTER = "mesh"

#: Pixels of an image's longer side per step of an area light's sparse
#: receivers (:func:`area_step`), and the steps allowed
AREA_STEP_PIXELS = 480
AREA_STEPS = (2, 4)


def area_step(shape) -> int:
    """The receivers' step for an area light sampled with several rays, on
    an image of `shape` (rows, columns): one step per
    :data:`AREA_STEP_PIXELS` of its longer side, within :data:`AREA_STEPS`.

    An area light's shadow changes smoothly over its penumbra and not at
    all over its umbra and the lit ground: the pixels between samples take
    their mix, and only the edges between (depth edges, a contact's sharp
    outline, a shadow the samples around it miss, which each pixel's own
    ray to the light's centre sees) cast every sample of their own. The
    steps were chosen by the PSNR and shadow IoU of area-light scenes
    against their full renders (README, "Area lights").
    """
    n = round(max(int(shape[0]), int(shape[1])) / AREA_STEP_PIXELS)
    return int(min(max(n, AREA_STEPS[0]), AREA_STEPS[1]))


def light_steps(lights, samples: int, receiver_density, shape) -> list[int]:
    """Each light's receiver step: `receiver_density` where given, else
    :func:`area_step` for an area light sampled with more than one ray and
    1 (every pixel) for the rest: a point light's one ray a pixel is as
    cheap as any guard of it, and a shadow narrower than a step would go.
    `shape` None: the receivers are no grid, and every one casts its rays."""
    if receiver_density is not None:
        return [int(receiver_density)] * len(lights)
    sparse = area_step(shape) if int(samples) > 1 and shape is not None else 1
    return [sparse if lt.is_area else 1 for lt in lights]


def _check_density(receiver_density) -> None:
    if receiver_density is not None and (
        int(receiver_density) != receiver_density or receiver_density < 1
    ):
        raise ValueError(
            f"`receiver_density` must be an integer >= 1, got {receiver_density}"
        )


def _by_step(lights, steps, dense, grid, caster, *, samples, per_light, engine,
             guarded, whole=None):  # fmt: skip
    """(L, M, N) (or their share-weighted sum) of the lights: the group of
    step 1 from ``dense(group)`` -> (len(group), M, N), each other group
    from :func:`_sparse_fraction` of `grid` at its step."""
    from ..caster import ShadowCaster
    from ..lights import light_shares

    if not isinstance(caster, ShadowCaster):
        caster = ShadowCaster(caster, engine=engine)

    def one(group, step):
        if step == 1:
            return dense(group)
        return _sparse_fraction(grid, caster, group, step, samples=samples,
                                per_light=True, engine=engine, whole=whole,
                                guarded=guarded)  # fmt: skip

    lights = list(lights)
    groups = {}
    for i, st in enumerate(steps):
        groups.setdefault(st, []).append(i)
    if len(groups) == 1:
        ((st, _),) = groups.items()
        out = one(lights, st)
    else:
        out = None
        for st, idx in groups.items():
            f = one([lights[i] for i in idx], st)
            if out is None:
                out = np.empty((len(lights), *f.shape[1:]), np.float32)
            out[idx] = f
    if per_light:
        return out
    wts = light_shares(lights).astype(np.float32)
    return np.tensordot(wts, out, axes=1).astype(np.float32)


def fraction(
    points,
    caster,
    lights: Sequence[Light],
    *,
    samples: int = 1,
    per_light: bool = False,
    engine: str = "auto",
    offset=None,
    normals="auto",
    receiver_density: int | None = None,
) -> np.ndarray:
    """Fraction of the light a caster blocks, by ray casting.

    Parameters
    ----------
    points : ndarray of shape (M, N, 3)
        Receiver points in the shared camera space; NaN where no depth.
    caster : Mesh or ShadowCaster
        The caster's reconstruction; a :class:`reshadow.shadows.caster.ShadowCaster`
        reuses its BVH across calls.
    lights : sequence of Light
        Lights in the same camera space.
    samples : int, optional
        Shadow rays per area light.
    per_light : bool, optional
        Return (L, M, N) instead of the share-weighted sum.
    engine, offset, normals
        As :func:`reshadow.shadows.caster.shadow_fraction`.
    receiver_density : int, optional
        n > 1: rays from every n-th pixel of each row and column of the
        grid (and the last) only; the pixels between take the samples'
        bilinear mix where they agree, else try the next finer lattice
        (:mod:`reshadow.shadows.sparse`), and cast their own rays where no
        lattice does: next to a depth edge (``RECEIVER_DEPTH_REL``) or a
        shadow edge (fractions differing by more than
        ``RECEIVER_SPREAD``; for an area light sampled with several rays,
        one sample's share of it). Sampled and re-cast pixels get exactly
        the values of n = 1; a shadow narrower than n pixels that falls
        between samples is missed. Needs a grid of points (M, N, 3). None
        (the default): :func:`light_steps` (area lights sampled with
        several rays sparse, the rest at every pixel), and every pixel
        casts one ray to each sparse area light's centre, and all its
        samples where that ray contradicts its mix
        (:func:`reshadow.shadows.sparse.refine`'s guard).

    Returns
    -------
    blocked : ndarray of float32, shape (M, N) or (L, M, N)
        0 lit .. 1 blocked; NaN where `points` is NaN.
    """
    _check_density(receiver_density)
    lights = list(lights)
    pts = np.asarray(points)
    steps = light_steps(lights, samples, receiver_density,
                        pts.shape[:2] if pts.ndim == 3 else None)  # fmt: skip

    def dense(group, per_light=True):
        return _dense(points, caster, group, samples=samples, per_light=per_light,
                      engine=engine, offset=offset, normals=normals)  # fmt: skip

    if not lights or max(steps) == 1:
        return dense(lights, per_light)
    return _by_step(lights, steps, dense, _PointGrid(points, normals, offset), caster,
                    samples=samples, per_light=per_light, engine=engine,
                    guarded=receiver_density is None)  # fmt: skip


def _dense(points, caster, lights, *, samples, per_light, engine, offset, normals):
    """:func:`fraction` at every point."""
    from ..caster import shadow_fraction

    out = shadow_fraction(
        points, caster, lights, samples=samples, per_light=per_light,
        engine=engine, offset=offset, normals=normals,
    )  # fmt: skip
    # Work: one query per receiver point and light sample (the points with
    # depth are where the result is not NaN: one float32 pass, not three
    # float64 ones)
    _count_queries(out[0] if (per_light and len(out)) else out, lights, samples)
    return out


def _count_queries(first, lights, samples) -> None:
    """Count one query per receiver point with depth and light sample."""
    n = int(np.isfinite(first).sum()) if lights else 0
    count("shadow_queries", n * sum(samples if lt.is_area else 1 for lt in lights))


def _spread(lights, samples) -> float:
    """The most by which a cell's samples may differ and still be mixed:
    one sample's share of the light where an area light is sampled with
    several rays (a wide penumbra changes by less between samples; a
    shadow a few pixels wide, by more), else ``RECEIVER_SPREAD`` (a point
    light's fractions are 0 or 1: any spread below 1 mixes the same)."""
    from ..._constants import RECEIVER_SPREAD

    if int(samples) > 1 and any(lt.is_area for lt in lights):
        return 1.0 / int(samples)
    return RECEIVER_SPREAD


def _guard(grid, caster, lights, samples, whole):
    """(L, M, N) float32: each pixel's one ray to the centre of each area
    light sampled with several rays (1 blocked, 0 not; NaN for the other
    lights and where no depth), or None when no light has one."""
    from dataclasses import replace

    from ...arrays import nonzero_pixels
    from ..caster import shadow_fraction

    area = [i for i, lt in enumerate(lights) if lt.is_area and int(samples) > 1]
    if not area:
        return None
    centres = [replace(lights[i], type="point", position=tuple(lights[i].centre),
                       radius=0.0) for i in area]  # fmt: skip
    h, w = grid.shape
    guard = np.full((len(lights), h, w), np.nan, np.float32)
    if whole is not None:
        pts, nrm = whole()
        # (from fraction_of_depth: a depth grid, the default offsets)
        guard[area] = shadow_fraction(pts, caster, centres, per_light=True,
                                      normals=nrm)  # fmt: skip
    else:
        rows, cols = nonzero_pixels(np.isfinite(grid.depth))
        if rows.size == 0:
            return None  # no receiver: nothing to guard
        pts, nrm = grid.frame_at(rows, cols)
        g = shadow_fraction(pts, caster, centres, per_light=True, normals=nrm,
                            offset=grid.offset_at(rows, cols))  # fmt: skip
        for k, i in enumerate(area):
            guard[i, rows, cols] = g[k]
    # Work: one query per guarded light and receiver with depth
    count("shadow_queries", int(np.isfinite(guard[area[0]]).sum()) * len(area))
    return guard


class _PointGrid:
    """Receivers given as a grid of points (M, N, 3)."""

    def __init__(self, points, normals, offset):
        p = np.ascontiguousarray(points, np.float64)
        if p.ndim != 3 or p.shape[-1] != 3 or p.size == 0:
            raise ValueError(
                "`receiver_density` > 1 needs a non-empty grid of points "
                f"(M, N, 3), got shape {p.shape}"
            )
        self._p = p
        self.shape = p.shape[:2]
        # camera-space z: one surface's is smooth, a depth edge's jumps
        self.depth = p[..., 2]
        self._nrm = normals
        if isinstance(normals, str):
            validate_method(normals, ("auto",), "normals")
        elif normals is not None:
            self._nrm = np.broadcast_to(np.asarray(normals, np.float64), p.shape)
        self._off = None if offset is None else np.broadcast_to(
            np.asarray(offset, np.float64), self.shape)  # fmt: skip

    def points_at(self, rows, cols):
        return pixel_values(self._p, rows, cols)

    def normals_at(self, rows, cols):
        if isinstance(self._nrm, str):
            from ...surface._kernels import grid_normals_at

            out = np.empty((rows.size, 3))
            grid_normals_at(self._p, rows, cols, out)  # the full grid's normals
            return out
        return None if self._nrm is None else pixel_values(self._nrm, rows, cols)

    def frame_at(self, rows, cols):
        """The points and normals (K, 3) at the pixels (normals None where
        the grid has none)."""
        return self.points_at(rows, cols), self.normals_at(rows, cols)

    def offset_at(self, rows, cols):
        return None if self._off is None else self._off[rows, cols]


class _DepthGrid:
    """Receivers given as a depth image and its camera: points and grid
    normals at the pixels asked for, each from its own rays; the points of
    every pixel (48 MB at 1080p) only once a query of normals reads most of
    them (:func:`~reshadow.shadows.caster.depth_normals_at`)."""

    def __init__(self, depth, camera):
        self.depth = check_depth(depth)
        self.shape = self.depth.shape
        self._camera = camera
        self._planar = camera.depth == "planar"
        self._points = None  # every pixel's, once a query made them
        self._z = None  # the depth as the kernels read it, once a query asks

    @property
    def _depth64(self) -> np.ndarray:
        # float64 and C-ordered, made once for every query of the pass (each
        # would convert the whole image again)
        if self._z is None:
            self._z = np.ascontiguousarray(self.depth, np.float64)
        return self._z

    def points_at(self, rows, cols):
        from ..._camera_kernels import points_at

        if self._points is not None:
            return pixel_values(self._points, rows, cols)
        out = np.empty((rows.size, 3))
        rays = self._camera.ray_source(reads=rows.size)
        points_at(self._depth64, rays, self._planar, rows, cols, out)
        return out

    def frame_at(self, rows, cols):
        """The points and normals (K, 3) at the pixels, in one pass: each
        normal is made around its pixel's own point."""
        from ..caster import depth_normals_at

        pts = np.empty((rows.size, 3))
        nrm, self._points = depth_normals_at(
            self._depth64, self._camera, rows, cols, points=self._points, own=pts
        )
        return pts, nrm

    def offset_at(self, rows, cols):
        return None


def fraction_of_depth(
    depth,
    camera,
    caster,
    lights: Sequence[Light],
    *,
    samples: int = 1,
    per_light: bool = False,
    engine: str = "auto",
    receiver_density: int | None = None,
    frame=None,
) -> np.ndarray:
    """:func:`fraction` of the receivers of a depth image.

    The same values as ``fraction(camera.points(depth), ...)`` (grid
    normals, default offsets); with `receiver_density` > 1 the points are
    made only where rays start.

    Parameters
    ----------
    depth : ndarray of shape (M, N)
        The receivers' depth in `camera`'s convention; +inf or NaN: none.
    camera : Camera
    caster, lights, samples, per_light, engine, receiver_density
        As :func:`fraction`.
    frame : callable, optional
        ``frame()`` -> the receivers' points and normals, (M, N, 3) each,
        as ``camera.points(depth)`` and their grid normals give them (made
        once for every pass of a receiver that needs them: a dome's sky
        reads them too); used by the lights cast at every pixel and by the
        area lights' guard rays. None: made here.

    Returns
    -------
    blocked : ndarray of float32, shape (M, N) or (L, M, N)
    """
    _check_density(receiver_density)
    lights = list(lights)
    z = check_depth(depth)
    steps = light_steps(lights, samples, receiver_density, z.shape)
    made = []

    def whole():
        # Every pixel's points and normals, once for every group that reads
        # them
        if not made:
            made.append((camera.points(z), "auto") if frame is None else frame())
        return made[0]

    def dense(group, per_light=True):
        pts, nrm = whole()
        return _dense(pts, caster, group, samples=samples, per_light=per_light,
                      engine=engine, offset=None, normals=nrm)  # fmt: skip

    if not lights or max(steps) == 1:
        return dense(lights, per_light)
    return _by_step(lights, steps, dense, _DepthGrid(z, camera), caster,
                    samples=samples, per_light=per_light, engine=engine,
                    guarded=receiver_density is None, whole=whole)  # fmt: skip


def _sparse_fraction(grid, caster, lights, step, *, samples, per_light, engine,
                     whole=None, guarded=True):  # fmt: skip
    """:func:`fraction` from every `step`-th receiver, refined where the
    samples disagree (:func:`reshadow.shadows.sparse.refine`), and where an
    area light's guard (one ray a pixel to its centre) disagrees with the
    mix (`guarded`). `whole()` -> every pixel's points and normals, where
    the grid has them made already (the guard reads them)."""
    from ..._constants import RECEIVER_DEPTH_REL
    from ..caster import ShadowCaster, shadow_fraction
    from ..lights import light_shares
    from ..sparse import refine

    lights = list(lights)
    h, w = grid.shape
    if not isinstance(caster, ShadowCaster):
        caster = ShadowCaster(caster, engine=engine)

    def exact(rows, cols):
        """Per-light fractions (L, n) at pixels (rows, cols), as n = 1 gives."""
        pts, nrm = grid.frame_at(rows, cols)
        f = shadow_fraction(
            pts, caster, lights, samples=samples,
            per_light=True, offset=grid.offset_at(rows, cols), normals=nrm,
        )  # fmt: skip
        if lights:
            _count_queries(f[0], lights, samples)
        return f

    guard = _guard(grid, caster, lights, samples, whole) if guarded else None
    # Rays from the lattice's pixels, mixes between samples that agree,
    # rays from the pixels at the edges between
    out = refine(grid.depth, step, exact, layers=len(lights),
                 spread=_spread(lights, samples), depth_rel=RECEIVER_DEPTH_REL,
                 guard=guard)  # fmt: skip
    if per_light:
        return out
    if not lights:
        return np.where(np.isfinite(grid.depth), 0.0, np.nan).astype(np.float32)
    # weighted as shadow_fraction weights its per-light maps
    wts = light_shares(lights).astype(np.float32)
    return np.tensordot(wts, out, axes=1).astype(np.float32)
