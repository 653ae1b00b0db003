"""Compiled kernel of the sparse engine's point-test composite.

A C loop of the ``_reshadow_native`` extension module: the arithmetic of
:func:`reshadow.composite._sparse._point_blend`, in the same float32
operations and order, in one pass per pixel instead of a dozen passes and
their image-sized temporaries.
"""

from __future__ import annotations

import _reshadow_native as _native

__all__ = ["blend"]


def blend(A, za, B, zb, zeroisinf, out_rgba, out_z):
    """Point-test composite of float32 layers A, B (h, w, 4) with depths
    za, zb (h, w) into out_rgba (h, w, 4) and out_z (h, w): every array
    float32 and C-contiguous, the outputs not aliasing the inputs."""
    _native.blend(A.reshape(-1, 4), za.reshape(-1), B.reshape(-1, 4),
                  zb.reshape(-1), bool(zeroisinf), out_rgba.reshape(-1, 4),
                  out_z.reshape(-1))  # fmt: skip
