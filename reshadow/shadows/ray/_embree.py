"""Embree backend through embreex (Embree 4, robust mode: watertight)."""

from __future__ import annotations

import numpy as np

from ..._constants import RAY_OFFSET_ABS, RAY_OFFSET_REL, WATERTIGHT_SHIFT_FRACTION
from ..._instrument import count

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
            # For the vertex-gap retry (unused vertices only widen it)
            lo, hi = vertices.min(0), vertices.max(0)
            self._box = (lo.astype(np.float64), hi.astype(np.float64))
            count("bvh_builds")
            count("bvh_triangles", self.n_triangles)

    def occluded(
        self, origins, directions, tmax=None, *, watertight: bool = True
    ) -> np.ndarray:
        """True where the segment origin + t * direction, 0 < t < tmax, hits.

        `watertight`: rays that miss but cross the mesh's box are cast once
        more, moved sideways (:mod:`reshadow.shadows.ray._embree_direct` says why).
        """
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
        if watertight:
            out = self._retry(origins, directions, tmax, out)
        return out

    def _retry(self, o, d, tmax, out):
        """Cast missed rays through the mesh's box again, moved sideways."""
        lo, hi = self._box
        miss = np.flatnonzero(~out)
        if len(miss) == 0:
            return out
        om, dm = o[miss].astype(np.float64), d[miss].astype(np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            a = (lo - om) / dm
            b = (hi - om) / dm
        a = np.where(dm == 0, np.where((om >= lo) & (om <= hi), -np.inf, np.inf), a)
        b = np.where(dm == 0, np.where((om >= lo) & (om <= hi), np.inf, -np.inf), b)
        t0 = np.maximum(np.minimum(a, b).max(1), 0.0)
        t1 = np.minimum(np.maximum(a, b).min(1), tmax[miss])
        near = t0 <= t1
        miss, om, dm = miss[near], om[near], dm[near]
        if len(miss) == 0:
            return out
        # Sideways: d x (the axis d is least along)
        axis = np.eye(3)[np.argmin(np.abs(dm), axis=1)]
        e = np.cross(dm, axis)
        e /= np.linalg.norm(e, axis=1, keepdims=True)
        shift = WATERTIGHT_SHIFT_FRACTION * (
            RAY_OFFSET_REL * np.abs(om).max(1) + RAY_OFFSET_ABS
        )
        moved = om + shift[:, None] * e
        res = self._scene.run(
            np.ascontiguousarray(moved, np.float32),
            np.ascontiguousarray(dm, np.float32),
            dists=np.ascontiguousarray(tmax[miss], np.float32),
            query="OCCLUDED",
        )
        out[miss] = res != -1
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
