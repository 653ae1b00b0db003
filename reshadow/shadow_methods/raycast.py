"""Exact shadows: rays against the caster's reconstruction (Embree).

The reference backend, :func:`reshadow.shadow.shadow_fraction` behind the
shared interface of :mod:`reshadow.shadow_methods`: one shadow ray per
receiver point and light sample, tested against the BVH of the caster's
mesh. Its only approximations are the reconstruction's own.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .._instrument import count
from ..lights import Light

__all__ = ["fraction", "CASTER"]

#: What the backend takes as its caster: a reconstructed mesh.
CASTER = "mesh"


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
    receiver_density: int = 1,
) -> np.ndarray:
    """Fraction of the light a caster blocks, by ray casting.

    Parameters
    ----------
    points : ndarray of shape (M, N, 3)
        Receiver points in the shared camera space; NaN where no depth.
    caster : Mesh or ShadowCaster
        The caster's reconstruction; a :class:`reshadow.shadow.ShadowCaster`
        reuses its BVH across calls.
    lights : sequence of Light
        Lights in the same camera space.
    samples : int, optional
        Shadow rays per area light.
    per_light : bool, optional
        Return (L, M, N) instead of the share-weighted sum.
    engine, offset, normals
        As :func:`reshadow.shadow.shadow_fraction`.
    receiver_density : int, optional
        n > 1: rays from every n-th pixel of each row and column of the
        grid (and the last) only, and from the pixels between where the
        samples around them do not agree: a depth edge between them
        (``RECEIVER_DEPTH_REL``) or a shadow edge (their fractions differ
        by more than ``RECEIVER_SPREAD``); the other pixels take the
        samples' bilinear mix. Sampled and re-cast pixels get exactly the
        values of n = 1; a shadow narrower than n pixels that falls between
        samples is missed. Needs a grid of points (M, N, 3).

    Returns
    -------
    blocked : ndarray of float32, shape (M, N) or (L, M, N)
        0 lit .. 1 blocked; NaN where `points` is NaN.
    """
    if int(receiver_density) != receiver_density or receiver_density < 1:
        raise ValueError(
            f"`receiver_density` must be an integer >= 1, got {receiver_density}"
        )
    if receiver_density > 1:
        return _sparse_fraction(
            points, caster, lights, int(receiver_density), samples=samples,
            per_light=per_light, engine=engine, offset=offset, normals=normals,
        )  # fmt: skip
    from ..shadow import shadow_fraction

    out = shadow_fraction(
        points, caster, lights, samples=samples, per_light=per_light,
        engine=engine, offset=offset, normals=normals,
    )  # fmt: skip
    # Work: one query per receiver point and light sample (the points with
    # depth are where the result is not NaN: one float32 pass, not three
    # float64 ones)
    first = out[0] if (per_light and len(out)) else out
    n = int(np.isfinite(first).sum()) if lights else 0
    count("shadow_queries", n * sum(samples if lt.is_area else 1 for lt in lights))
    return out


def _samples(n: int, step: int) -> np.ndarray:
    """Every `step`-th index of range(n), and the last."""
    idx = np.arange(0, n, step)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def _sparse_fraction(points, caster, lights, step, *, samples, per_light, engine,
                     offset, normals):  # fmt: skip
    """:func:`fraction` from every `step`-th receiver and the edges between."""
    from .._constants import RECEIVER_DEPTH_REL, RECEIVER_SPREAD
    from .._surface_kernels import grid_normals_at
    from ..lights import light_shares
    from ..shadow import ShadowCaster, shadow_fraction
    from ._kernels import upsample_fraction

    p = np.ascontiguousarray(points, np.float64)
    if p.ndim != 3 or p.shape[-1] != 3 or p.size == 0:
        raise ValueError(
            "`receiver_density` > 1 needs a non-empty grid of points (M, N, 3), "
            f"got shape {p.shape}"
        )
    lights = list(lights)
    h, w = p.shape[:2]
    if not isinstance(caster, ShadowCaster):
        caster = ShadowCaster(caster, engine=engine)
    nrm = normals
    if not isinstance(normals, str) and normals is not None:
        nrm = np.broadcast_to(np.asarray(normals, np.float64), p.shape)
    off = None if offset is None else np.broadcast_to(
        np.asarray(offset, np.float64), (h, w))  # fmt: skip

    def exact(rows, cols):
        """Per-light fractions (L, n) at pixels (rows, cols), as n = 1 gives."""
        if isinstance(nrm, str):
            at = np.empty((rows.size, 3))
            grid_normals_at(p, rows, cols, at)  # the full grid's normals
        else:
            at = None if nrm is None else nrm[rows, cols]
        f = shadow_fraction(
            p[rows, cols], caster, lights, samples=samples, per_light=True,
            offset=None if off is None else off[rows, cols], normals=at,
        )  # fmt: skip
        if lights:
            n = int(np.isfinite(f[0]).sum())
            count(
                "shadow_queries", n * sum(samples if lt.is_area else 1 for lt in lights)
            )
        return f

    # 1. Rays from the sample pixels
    ys, xs = _samples(h, step), _samples(w, step)
    rows, cols = (g.ravel() for g in np.meshgrid(ys, xs, indexing="ij"))
    coarse = exact(rows, cols).reshape(len(lights), ys.size, xs.size)
    # 2. Mixes between samples that agree; the rest marked
    out = np.empty((len(lights), h, w), np.float32)
    need = np.empty((h, w), bool)
    q = p[np.ix_(ys, xs)]
    dist = np.sqrt(np.einsum("ijk,ijk->ij", q, q))
    upsample_fraction(
        p, ys, xs, step, dist, coarse, RECEIVER_DEPTH_REL, RECEIVER_SPREAD, out, need
    )
    # 3. Rays from the marked pixels
    rows, cols = np.nonzero(need)
    if rows.size:
        out[:, rows, cols] = exact(rows, cols)
    if per_light:
        return out
    if not lights:
        return np.where(np.isfinite(p[..., 0]), 0.0, np.nan).astype(np.float32)
    # weighted as shadow_fraction weights its per-light maps
    wts = light_shares(lights).astype(np.float32)
    return np.tensordot(wts, out, axes=1).astype(np.float32)
