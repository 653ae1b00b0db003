"""Compiled Embree ray loops for :mod:`reshadow.shadows.ray._embree_direct` (numba).

The Embree entry points are bound by symbol name (``ExternalFunction``) once
the library is loaded into the process, so the compiled loops can be cached
on disk: no absolute addresses are baked into them.
"""

from __future__ import annotations

import numpy as np
from numba import types

from reshadow.jit import numba

__all__ = ["load", "occluded", "intersect"]

_loaded: list[str] = []

# void rtcOccluded1(RTCScene, RTCRay*, RTCOccludedArguments*)
_occluded1 = types.ExternalFunction(
    "rtcOccluded1", types.void(types.uintp, types.uintp, types.uintp)
)
# void rtcIntersect1(RTCScene, RTCRayHit*, RTCIntersectArguments*)
_intersect1 = types.ExternalFunction(
    "rtcIntersect1", types.void(types.uintp, types.uintp, types.uintp)
)

#: Rays per parallel work item: enough to hide the scheduling cost.
_BLOCK = 256
_INVALID = 0xFFFFFFFF
# Embree's largest ray extent (inf is accepted too; this keeps it finite)
_FAR = np.float32(3.0e38)


def load(path: str) -> None:
    """Make the Embree library's symbols visible to the compiled code."""
    if path not in _loaded:
        import llvmlite.binding as llvm

        llvm.load_library_permanently(path)
        _loaded.append(path)


@numba.njit(cache=True)
def _aligned(buf, align):  # pragma: no cover - jit
    """A view of float32 `buf` that starts on an `align`-byte boundary."""
    off = (align - buf.ctypes.data % align) % align
    return buf[off // 4 :]


@numba.njit(cache=True, nogil=True)
def _crosses_box(ox, oy, oz, dx, dy, dz, tmax, lo, hi):  # pragma: no cover - jit
    """The segment o + t d, 0 <= t <= tmax, meets the box [lo, hi]."""
    t0 = 0.0
    t1 = min(tmax, _FAR)
    for k in range(3):
        ok = (ox, oy, oz)[k]
        dk = (dx, dy, dz)[k]
        if dk == 0.0:
            if ok < lo[k] or ok > hi[k]:
                return False
            continue
        a = (lo[k] - ok) / dk
        b = (hi[k] - ok) / dk
        if a > b:
            a, b = b, a
        t0 = max(t0, a)
        t1 = min(t1, b)
        if t0 > t1:
            return False
    return True


@numba.njit(cache=True, nogil=True)
def _cast(scene, ray, bits, ptr, ox, oy, oz, dx, dy, dz, tmax):  # pragma: no cover
    """One rtcOccluded1 call: True on a hit."""
    ray[0] = ox
    ray[1] = oy
    ray[2] = oz
    ray[3] = 0.0
    ray[4] = dx
    ray[5] = dy
    ray[6] = dz
    ray[7] = 0.0
    ray[8] = min(tmax, _FAR)
    bits[9] = _INVALID
    bits[10] = 0
    bits[11] = 0
    _occluded1(scene, ptr, 0)
    # Embree sets tfar to -inf on a hit
    return ray[8] < 0.0


@numba.njit(cache=True, parallel=True, nogil=True)
def occluded(scene, o, d, tmax, out, lo, hi, rel, absolute):  # pragma: no cover - jit
    """out[i] = the segment o[i] + t d[i], 0 <= t <= tmax[i], hits the scene.

    With a box (`lo`, `hi` of 3 values; empty: off), a ray that misses but
    crosses the box is cast once more, moved sideways by
    ``rel * |o|_inf + absolute``: Embree's
    robust mode is watertight across shared edges but lets about 3 % of the
    rays through a vertex shared by a flat fan of four triangles slip
    through it; the moved ray passes that vertex by far more than the
    rounding that made the gap.
    """
    n = o.shape[0]
    nb = (n + _BLOCK - 1) // _BLOCK
    retry = lo.size == 3
    for b in numba.prange(nb):
        # RTCRay: org xyz, tnear, dir xyz, time, tfar, mask, id, flags
        # (48 bytes, 16-byte aligned)
        ray = _aligned(np.empty(16, np.float32), 16)
        bits = ray.view(np.uint32)
        ptr = ray.ctypes.data
        for i in range(b * _BLOCK, min(n, (b + 1) * _BLOCK)):
            ox, oy, oz = o[i, 0], o[i, 1], o[i, 2]
            dx, dy, dz = d[i, 0], d[i, 1], d[i, 2]
            hit = _cast(scene, ray, bits, ptr, ox, oy, oz, dx, dy, dz, tmax[i])
            if (
                not hit
                and retry
                and _crosses_box(ox, oy, oz, dx, dy, dz, tmax[i], lo, hi)
            ):
                # Sideways unit vector: d x (the axis d is least along)
                ax, ay, az = abs(dx), abs(dy), abs(dz)
                if ax <= ay and ax <= az:
                    ex, ey, ez = 0.0, dz, -dy
                elif ay <= az:
                    ex, ey, ez = -dz, 0.0, dx
                else:
                    ex, ey, ez = dy, -dx, 0.0
                en = np.sqrt(ex * ex + ey * ey + ez * ez)
                if en > 0:
                    m = max(abs(ox), abs(oy), abs(oz))
                    s = (rel * m + absolute) / en
                    hit = _cast(
                        scene, ray, bits, ptr,
                        ox + s * ex, oy + s * ey, oz + s * ez, dx, dy, dz, tmax[i],
                    )  # fmt: skip
            out[i] = hit


@numba.njit(cache=True, parallel=True, nogil=True)
def intersect(scene, o, d, t, prim):  # pragma: no cover - jit
    """t[i], prim[i] = distance and face of the first hit (left as is if none)."""
    n = o.shape[0]
    nb = (n + _BLOCK - 1) // _BLOCK
    for b in numba.prange(nb):
        # RTCRayHit: the 48-byte ray, then Ng xyz, u, v, primID, geomID, instID
        rh = _aligned(np.empty(28, np.float32), 16)
        bits = rh.view(np.uint32)
        ptr = rh.ctypes.data
        for i in range(b * _BLOCK, min(n, (b + 1) * _BLOCK)):
            rh[0] = o[i, 0]
            rh[1] = o[i, 1]
            rh[2] = o[i, 2]
            rh[3] = 0.0
            rh[4] = d[i, 0]
            rh[5] = d[i, 1]
            rh[6] = d[i, 2]
            rh[7] = 0.0
            rh[8] = _FAR
            bits[9] = _INVALID
            bits[10] = 0
            bits[11] = 0
            bits[17] = _INVALID
            bits[18] = _INVALID
            bits[19] = _INVALID
            _intersect1(scene, ptr, 0)
            if bits[18] != _INVALID:
                t[i] = rh[8]
                prim[i] = bits[17]
