"""Embree backend through embreex (Embree 4, robust mode: watertight)."""

from __future__ import annotations

import numpy as np

from .._instrument import count

__all__ = ["build", "EmbreeRayScene"]

#: Rays per call into Embree: bounds the temporary float32 copies (~100 MB).
CHUNK = 1 << 22


class EmbreeRayScene:
    """A triangle mesh in an Embree BVH, queried with numpy arrays."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        from embreex import mesh_construction, rtcore_scene

        vertices = np.ascontiguousarray(vertices, dtype=np.float32)
        faces = np.ascontiguousarray(faces, dtype=np.int32)
        self.n_triangles = int(len(faces))
        self._scene = None
        if self.n_triangles:
            # Robust mode: rays through shared edges and vertices never slip
            # between triangles (Embree is watertight only in this mode)
            self._scene = rtcore_scene.EmbreeScene(robust=True)
            self._mesh = mesh_construction.TriangleMesh(self._scene, vertices, faces)
            count("bvh_builds")
            count("bvh_triangles", self.n_triangles)

    def occluded(self, origins, directions, tmax=None) -> np.ndarray:
        """True where the segment origin + t * direction, 0 < t < tmax, hits."""
        origins = np.asarray(origins, np.float32).reshape(-1, 3)
        directions = np.asarray(directions, np.float32).reshape(-1, 3)
        n = len(origins)
        out = np.zeros(n, bool)
        if self._scene is None or n == 0:
            return out
        if tmax is None:
            tmax = np.full(n, np.inf, np.float32)
        tmax = np.broadcast_to(np.asarray(tmax, np.float32), (n,))
        # Embree's "infinite" far distance (inf itself is accepted too)
        tmax = np.minimum(tmax, np.float32(3.0e38))
        count("rays", n)
        for s in range(0, n, CHUNK):
            e = min(s + CHUNK, n)
            res = self._scene.run(
                np.ascontiguousarray(origins[s:e]),
                np.ascontiguousarray(directions[s:e]),
                dists=np.ascontiguousarray(tmax[s:e]),
                query="OCCLUDED",
            )
            out[s:e] = res != -1
        return out

    def intersect(self, origins, directions) -> tuple[np.ndarray, np.ndarray]:
        """Distance along each ray to the first hit (inf if none) and its face."""
        origins = np.asarray(origins, np.float32).reshape(-1, 3)
        directions = np.asarray(directions, np.float32).reshape(-1, 3)
        n = len(origins)
        t = np.full(n, np.inf, np.float32)
        prim = np.full(n, -1, np.int64)
        if self._scene is None or n == 0:
            return t, prim
        count("rays", n)
        for s in range(0, n, CHUNK):
            e = min(s + CHUNK, n)
            res = self._scene.run(
                np.ascontiguousarray(origins[s:e]),
                np.ascontiguousarray(directions[s:e]),
                output=1,
            )
            hit = res["primID"] >= 0
            t[s:e][hit] = res["tfar"][hit]
            prim[s:e][hit] = res["primID"][hit]
        return t, prim


def build(vertices, faces) -> EmbreeRayScene:
    """Build the BVH of a triangle mesh (vertices (V, 3), faces (F, 3))."""
    return EmbreeRayScene(vertices, faces)
