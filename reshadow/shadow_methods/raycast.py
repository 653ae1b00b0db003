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

    Returns
    -------
    blocked : ndarray of float32, shape (M, N) or (L, M, N)
        0 lit .. 1 blocked; NaN where `points` is NaN.
    """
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
