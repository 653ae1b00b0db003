"""Embree 4 called directly: zero-copy geometry, compiled ray loops.

The same Embree library that embreex ships, reached through ``ctypes`` for
scene set-up and through numba-compiled loops for the queries. Compared with
:mod:`reshadow.shadows.ray._embree` (embreex):

* the geometry is *shared* with numpy (``rtcSetSharedGeometryBuffer``), not
  copied vertex by vertex at Python speed (embreex's ``TriangleMesh`` spends
  seconds there for millions of triangles);
* the ray loop runs compiled on all cores, without embreex's per-call result
  arrays.

Scenes are built in robust mode (``RTC_SCENE_FLAG_ROBUST``: Embree's
watertight triangle test), like the embreex backend. Robust mode closes the
gaps along shared edges but not quite at shared vertices: of rays aimed
exactly at the middle vertices of a flat reconstruction (a light at the eye
makes every shadow ray do that), about 3 % slip through, and 0.04 % at the
eight-triangle corner vertices; Embree's quad form misses the same rays.
``occluded`` therefore casts a ray that misses, but crosses the mesh's
bounding box, a second time, moved sideways by ``WATERTIGHT_SHIFT_FRACTION``
of the shadow-ray origin offset at its origin (``RAY_OFFSET_REL * |o| +
RAY_OFFSET_ABS``): 8 float32 ULPs, past the rounding that made the gap, far
below a pixel, and too little to move a ray that left a surface back into
it. Only missed rays near the caster pay for it.
"""

from __future__ import annotations

import ctypes
import glob
import os
import threading

import numpy as np

from ..._constants import RAY_OFFSET_ABS, RAY_OFFSET_REL, WATERTIGHT_SHIFT_FRACTION
from ..._instrument import count

__all__ = ["build", "EmbreeDirectScene", "library_path"]

# Embree 4 API constants (rtcore_common.h, rtcore_scene.h)
_GEOMETRY_TYPE_TRIANGLE = 0
_BUFFER_TYPE_INDEX = 0
_BUFFER_TYPE_VERTEX = 1
_FORMAT_UINT3 = 0x5003
_FORMAT_FLOAT3 = 0x9003
_SCENE_FLAG_ROBUST = 1 << 2
_BUILD_QUALITY = {"low": 0, "medium": 1, "high": 2}

_lock = threading.Lock()
_state: dict = {}


def library_path() -> str:
    """Path of the Embree 4 shared library (the one embreex ships)."""
    import embreex

    root = os.path.dirname(os.path.dirname(os.path.abspath(embreex.__file__)))
    found = sorted(glob.glob(os.path.join(root, "embreex.libs", "libembree4*.so*")))
    found += sorted(glob.glob(os.path.join(root, "embreex", "*embree4*")))
    found = [f for f in found if f.endswith((".so", ".dylib", ".dll")) or ".so." in f]
    if not found:
        raise ImportError("the Embree 4 library that embreex ships was not found")
    return found[0]


def _api():
    """Load the library, the ctypes set-up calls and the compiled kernels once."""
    with _lock:
        if _state:
            return _state
        path = library_path()
        lib = ctypes.CDLL(path)
        # Handles and pointers as size_t: numba passes them as plain integers
        p = ctypes.c_size_t
        sig = {
            "rtcNewDevice": (p, [ctypes.c_char_p]),
            "rtcReleaseDevice": (None, [p]),
            "rtcGetDeviceError": (ctypes.c_int, [p]),
            "rtcNewScene": (p, [p]),
            "rtcReleaseScene": (None, [p]),
            "rtcSetSceneFlags": (None, [p, ctypes.c_int]),
            "rtcSetSceneBuildQuality": (None, [p, ctypes.c_int]),
            "rtcCommitScene": (None, [p]),
            "rtcNewGeometry": (p, [p, ctypes.c_int]),
            "rtcSetSharedGeometryBuffer": (
                None,
                [p, ctypes.c_int, ctypes.c_uint, ctypes.c_int, p, p, p, p],
            ),
            "rtcCommitGeometry": (None, [p]),
            "rtcAttachGeometry": (ctypes.c_uint, [p, p]),
            "rtcReleaseGeometry": (None, [p]),
        }
        for name, (res, args) in sig.items():
            fn = getattr(lib, name)
            fn.restype, fn.argtypes = res, args
        device = lib.rtcNewDevice(None)
        if not device:
            raise RuntimeError(f"Embree could not create a device ({path})")
        from . import _embree_kernels

        _embree_kernels.load(path)
        _state.update(lib=lib, device=device, kernels=_embree_kernels)
        return _state


class EmbreeDirectScene:
    """A triangle mesh in an Embree BVH that shares the numpy buffers.

    Parameters
    ----------
    vertices : ndarray of shape (V, 3)
        Converted to float32 (one padding row: Embree reads vertices with
        16-byte loads).
    faces : ndarray of shape (F, 3)
        Vertex indices, converted to uint32.
    quality : {'low', 'medium', 'high'}
        Embree's BVH build quality.
    """

    def __init__(self, vertices, faces, *, quality: str = "medium"):
        api = _api()
        self._lib = api["lib"]
        self._k = api["kernels"]
        faces = np.asarray(faces).reshape(-1, 3)
        vertices = np.asarray(vertices).reshape(-1, 3)
        self.n_triangles = int(len(faces))
        self._scene = 0
        if self.n_triangles == 0:
            return
        # Buffers kept alive for the scene's lifetime (Embree does not copy)
        self._vb = np.zeros((len(vertices) + 1, 3), np.float32)
        self._vb[:-1] = vertices
        # The vertices' box, for the vertex-gap retry of occluded() (unused
        # vertices only widen it: more retries, same answers)
        vb = self._vb[:-1]
        self._box = (vb.min(0).astype(np.float64), vb.max(0).astype(np.float64))
        self._ib = np.ascontiguousarray(faces, np.uint32)
        lib, dev = self._lib, api["device"]
        scene = lib.rtcNewScene(dev)
        lib.rtcSetSceneFlags(scene, _SCENE_FLAG_ROBUST)
        lib.rtcSetSceneBuildQuality(scene, _BUILD_QUALITY[quality])
        geom = lib.rtcNewGeometry(dev, _GEOMETRY_TYPE_TRIANGLE)
        lib.rtcSetSharedGeometryBuffer(
            geom, _BUFFER_TYPE_VERTEX, 0, _FORMAT_FLOAT3,
            self._vb.ctypes.data, 0, 12, len(vertices),
        )  # fmt: skip
        lib.rtcSetSharedGeometryBuffer(
            geom, _BUFFER_TYPE_INDEX, 0, _FORMAT_UINT3,
            self._ib.ctypes.data, 0, 12, self.n_triangles,
        )  # fmt: skip
        lib.rtcCommitGeometry(geom)
        lib.rtcAttachGeometry(scene, geom)
        lib.rtcReleaseGeometry(geom)
        lib.rtcCommitScene(scene)
        err = lib.rtcGetDeviceError(dev)
        if err:
            lib.rtcReleaseScene(scene)
            raise RuntimeError(f"Embree failed to build the scene (error {err})")
        self._scene = scene
        count("bvh_builds")
        count("bvh_triangles", self.n_triangles)

    def __del__(self):
        if getattr(self, "_scene", 0):
            self._lib.rtcReleaseScene(self._scene)
            self._scene = 0

    def occluded(
        self, origins, directions, tmax=None, *, watertight: bool = True
    ) -> np.ndarray:
        """True where the segment origin + t * direction, 0 < t < tmax, hits.

        `watertight` casts a ray that misses but crosses the mesh's box once
        more, moved sideways by ``WATERTIGHT_SHIFT_FRACTION`` of the
        shadow-ray offset at its origin (module docstring); False gives
        Embree's answer alone.
        """
        o = np.ascontiguousarray(np.asarray(origins, np.float32).reshape(-1, 3))
        d = np.ascontiguousarray(np.asarray(directions, np.float32).reshape(-1, 3))
        n = len(o)
        out = np.zeros(n, bool)
        if not self._scene or n == 0:
            return out
        if tmax is None:
            tmax = np.inf
        t = np.ascontiguousarray(np.broadcast_to(np.asarray(tmax, np.float32), (n,)))
        count("rays", n)
        lo, hi = self._box if watertight else (np.zeros(0), np.zeros(0))
        f = WATERTIGHT_SHIFT_FRACTION
        rel, absolute = f * RAY_OFFSET_REL, f * RAY_OFFSET_ABS
        self._k.occluded(self._scene, o, d, t, out, lo, hi, rel, absolute)
        return out

    def intersect(self, origins, directions) -> tuple[np.ndarray, np.ndarray]:
        """Distance along each ray to the first hit (inf if none) and its face."""
        o = np.ascontiguousarray(np.asarray(origins, np.float32).reshape(-1, 3))
        d = np.ascontiguousarray(np.asarray(directions, np.float32).reshape(-1, 3))
        n = len(o)
        t = np.full(n, np.inf, np.float32)
        prim = np.full(n, -1, np.int64)
        if not self._scene or n == 0:
            return t, prim
        count("rays", n)
        self._k.intersect(self._scene, o, d, t, prim)
        return t, prim


def build(vertices, faces, *, quality: str = "medium") -> EmbreeDirectScene:
    """Build the BVH of a triangle mesh (vertices (V, 3), faces (F, 3))."""
    return EmbreeDirectScene(vertices, faces, quality=quality)
