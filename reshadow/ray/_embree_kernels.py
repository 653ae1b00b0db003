"""Compiled Embree ray loops for :mod:`reshadow.ray._embree_direct` (numba).

The Embree entry points are bound by symbol name (``ExternalFunction``) once
the library is loaded into the process, so the compiled loops can be cached
on disk: no absolute addresses are baked into them.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import types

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


@numba.njit(cache=True, parallel=True, nogil=True)
def occluded(scene, o, d, tmax, out):  # pragma: no cover - jit
    """out[i] = the segment o[i] + t d[i], 0 <= t <= tmax[i], hits the scene."""
    n = o.shape[0]
    nb = (n + _BLOCK - 1) // _BLOCK
    for b in numba.prange(nb):
        # RTCRay: org xyz, tnear, dir xyz, time, tfar, mask, id, flags
        # (48 bytes, 16-byte aligned)
        ray = _aligned(np.empty(16, np.float32), 16)
        bits = ray.view(np.uint32)
        ptr = ray.ctypes.data
        for i in range(b * _BLOCK, min(n, (b + 1) * _BLOCK)):
            ray[0] = o[i, 0]
            ray[1] = o[i, 1]
            ray[2] = o[i, 2]
            ray[3] = 0.0
            ray[4] = d[i, 0]
            ray[5] = d[i, 1]
            ray[6] = d[i, 2]
            ray[7] = 0.0
            ray[8] = min(tmax[i], _FAR)
            bits[9] = _INVALID
            bits[10] = 0
            bits[11] = 0
            _occluded1(scene, ptr, 0)
            # Embree sets tfar to -inf on a hit
            out[i] = ray[8] < 0.0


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
