"""Bounds for culling: can a caster's reconstruction shadow a receiver?

The bounding-volume test, conservatively: the caster's reconstruction lies
inside the frustum piece spanned by its pixels' rectangle (one pixel wider
on each side) between its nearest planar depth and its farthest (``4 zmax -
3 zmin`` with a back completion: a mirrored back surface lies no deeper, and
at least ``zmax + t / FLAT_FACET_COS`` for a ``reshadow:thickness`` t, and
the deepest ``Zback`` the file gives). Its
axis-aligned box ``C`` in camera space is tested against the shadow volume
of the receiver's box ``R`` toward a light ``L``: the set of segments from
``R`` to ``L`` is the convex hull of ``R`` and ``L`` (both convex), swept to
infinity for a directional light. Whether that hull meets ``C`` is a linear
feasibility problem (convex weights of the hull's vertices landing inside
``C``), solved exactly by scipy's HiGHS; boxes are widened by
``CULL_MARGIN_REL`` first, and a solver failure counts as "can reach".
"""

from __future__ import annotations

import numpy as np

from .._constants import CULL_MARGIN_REL
from .._instrument import count
from .._validation import validate_method

__all__ = ["can_shadow", "caster_bounds", "receiver_bounds"]


# --------------------------------------------------------------------------
# bounding volumes


_RAY_CACHE: dict = {}


def _margin(*boxes) -> float:
    scale = max(float(np.abs(b).max()) for b in boxes if b is not None)
    return CULL_MARGIN_REL * max(scale, 1.0)


def _pixel_rays(cam):
    """(o, q, c) with a pixel's point ``o + (depth - c) q`` (cached per view).

    Planar depth: ``q = d / d_z`` and ``c = o_z``; ray depth: ``q = d``,
    ``c = 0`` (the algebra of :meth:`Camera.points`, rounded differently:
    the bounds are widened by ``CULL_MARGIN_REL`` anyway).
    """
    key = (cam.world_to_camera.tobytes(), cam.world_to_ndc.tobytes(),
           cam.width, cam.height, cam.sampling, cam.depth)  # fmt: skip
    hit = _RAY_CACHE.get(key)
    if hit is None:
        o, d = cam.rays()
        if cam.depth == "planar":
            with np.errstate(divide="ignore", invalid="ignore"):
                hit = (o, d / d[..., 2:3], o[..., 2])
        else:
            hit = (o, d, np.zeros(o.shape[:2]))
        if len(_RAY_CACHE) >= 4:
            _RAY_CACHE.pop(next(iter(_RAY_CACHE)))
        _RAY_CACHE[key] = hit
    return hit


def _points(image):
    cam = image.require_camera("planning shadows")
    if image.z.shape != cam.shape:
        raise ValueError(
            f"{image.name}: depth has shape {image.z.shape}, expected {cam.shape}"
        )
    o, q, c = _pixel_rays(cam)
    good = np.isfinite(image.z)
    z = np.where(good, image.z, 0.0)
    p = o + (z - c)[..., None] * q
    return p, good & np.isfinite(p).all(-1), cam


def receiver_bounds(image) -> np.ndarray | None:
    """Camera-space box (2, 3) of a depth image's points; None if it has none."""
    p, good, _ = _points(image)
    if not good.any():
        return None
    p = p[good]
    return np.stack([p.min(0), p.max(0)])


def caster_bounds(image, *, back: str = "mirror", margin: int = 1) -> np.ndarray | None:
    """Camera-space box (2, 3) holding every reconstruction of a depth image.

    The frustum piece over the caster's pixel rectangle (widened by `margin`
    pixels: a caster reconstructed from every n-th pixel reaches n - 1
    pixels past its own)
    between its nearest and farthest planar depth, the farthest being
    ``4 zmax - 3 zmin`` with any back completion (module docstring:
    :func:`reshadow.surface.reconstruct` clamps its back vertices to their
    segment's ``2 (zmax + shift) - zmin`` along the vertex's own pixel ray,
    the shift at most the segment's depth range), at least ``zmax + t /
    FLAT_FACET_COS`` for a ``reshadow:thickness`` t and the deepest
    ``Zback``. None when the image has no depth.
    """
    from ..shadows.knobs import BACKS

    validate_method(back, BACKS, "back")
    p, good, cam = _points(image)
    if not good.any():
        return None
    zs = p[..., 2][good]
    zlo, zhi = float(zs.min()), float(zs.max())
    if image.zstep:
        # De-terraced geometry moves within half a quantization step
        zlo, zhi = max(zlo - image.zstep, 0.0), zhi + image.zstep
    if back != "none":
        from ..shadows.geometry import ZBACK, thickness
        from ..surface import back_limit, planar_zback

        zb = image.channels.get(ZBACK)
        zbp = None if zb is None else planar_zback(zb, image.z, cam)
        zhi = back_limit(zlo, zhi, thickness=thickness(image), zback=zbp)
    rows = np.flatnonzero(good.any(1))
    cols = np.flatnonzero(good.any(0))
    # Pixel rectangle in NDC, `margin` pixels wider than the footprints
    u = np.array([cols[0] - margin, cols[-1] + 1.0 + margin]) / cam.width
    v = np.array([rows[0] - margin, rows[-1] + 1.0 + margin]) / cam.height
    ndc = np.array([[a, b] for a in u for b in v])
    o, d = cam.ndc_rays(ndc)
    corners = []
    for z in (zlo, zhi):
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (z - o[:, 2]) / d[:, 2]
        corners.append(o + t[:, None] * d)
    c = np.concatenate(corners)
    if not np.isfinite(c).all():
        return np.array([[-np.inf] * 3, [np.inf] * 3])
    return np.stack([c.min(0), c.max(0)])


def _box_corners(box) -> np.ndarray:
    lo, hi = box
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                     for z in (lo[2], hi[2])])  # fmt: skip


def _light_geometry(light):
    """(points (k, 3) of a convex set holding the light, sweep direction)."""
    if light.type == "directional":
        d = -np.asarray(light.direction, np.float64)
        return None, d / np.linalg.norm(d)
    pos = np.asarray(light.position, np.float64)
    if light.type == "sphere":
        r = float(light.radius)
        return _box_corners(np.stack([pos - r, pos + r])), None
    if light.type == "rect":
        u, v = np.asarray(light.u, np.float64), np.asarray(light.v, np.float64)
        return np.stack([pos, pos + u, pos + v, pos + u + v]), None
    return pos[None], None


def can_shadow(caster_box, receiver_box, light) -> bool:
    """Whether any segment from the receiver's box to the light meets the caster.

    Parameters
    ----------
    caster_box, receiver_box : ndarray of shape (2, 3)
        Camera-space boxes (min corner, max corner).
    light : Light
        In the same camera space.

    Returns
    -------
    bool
        False only when no point of the receiver's box can be shadowed from
        any point of the light by anything inside the caster's box.

    Examples
    --------
    >>> import numpy as np
    >>> from reshadow.shadows.lights import Light
    >>> up = Light("point", position=(0.0, 10.0, 0.0))
    >>> floor = np.array([[-1, 0, -1], [1, 0, 1]], float)
    >>> can_shadow(np.array([[-.5, 2, -.5], [.5, 3, .5]]), floor, up)
    True
    >>> can_shadow(np.array([[5, 2, 5], [6, 3, 6]]), floor, up)
    False
    """
    if caster_box is None or receiver_box is None:
        return False
    if light.type == "dome":
        return True  # the sky comes from every direction above the receiver
    cb = np.asarray(caster_box, np.float64)
    rb = np.asarray(receiver_box, np.float64)
    if not np.isfinite(cb).all():
        return True
    pts, sweep = _light_geometry(light)
    m = _margin(cb, rb, pts)
    lo, hi = cb[0] - m, cb[1] + m
    rb = np.stack([rb[0] - m, rb[1] + m])
    verts = _box_corners(rb) if pts is None else np.concatenate([_box_corners(rb), pts])
    # Quick reject: the hull's own box misses the caster's
    vlo, vhi = verts.min(0), verts.max(0)
    if sweep is not None:
        vlo = np.where(sweep < 0, -np.inf, vlo)
        vhi = np.where(sweep > 0, np.inf, vhi)
    if np.any(vhi < lo) or np.any(vlo > hi):
        return False
    # Exact test: convex weights of the hull's vertices (plus a sweep along
    # the light direction) that land inside the caster's box
    from scipy.optimize import linprog

    n = len(verts)
    cols = verts.T  # (3, n)
    if sweep is not None:
        cols = np.concatenate([cols, sweep[:, None]], axis=1)
    k = cols.shape[1]
    a_ub = np.concatenate([cols, -cols])
    b_ub = np.concatenate([hi, -lo])
    a_eq = np.zeros((1, k))
    a_eq[0, :n] = 1.0
    res = linprog(
        np.zeros(k), A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=[1.0],
        bounds=[(0, None)] * k, method="highs",
    )  # fmt: skip
    count("cull_tests")
    if res.status == 2:  # infeasible: no segment meets the box
        return False
    return True
