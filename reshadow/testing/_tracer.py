"""The reference renderer's rays: analytic intersections (float64) and the
tracer of a scene's objects (:class:`_Tracer`, meshes in a BVH backend)."""

from __future__ import annotations

import numpy as np

from .._instrument import count
from .scene import Scene


def _xform(v, m):
    """Row vectors (N, 3) times a 3x3 matrix.

    einsum, not ``@``: numpy hands ``(N, 3) @ (3, 3)`` to BLAS as a skinny
    matrix product, which is some 20 times slower than the plain loop.
    """
    return np.einsum("ij,jk->ik", v, m)


def _to_camera(p, m):
    """World points (N, 3) to camera space through the 4x4 row-vector `m`."""
    h = np.einsum("ij,jk->ik", p, m[:3]) + m[3]
    return h[:, :3] / h[:, 3:4]


# ---------------------------------------------------------------------------
# analytic intersections (float64); each returns the nearest t > tmin or inf


def _hit_sphere(o, d, center, radius, tmin=0.0):
    f = o - center
    b = -np.einsum("...j,...j->...", f, d)
    # Stable discriminant r^2 - |f + b d|^2: no cancellation between b^2 and
    # |f|^2 - r^2 for rays from far away (Haines et al., Ray Tracing Gems ch. 7)
    perp = f + b[:, None] * d
    disc = radius * radius - np.einsum("ij,ij->i", perp, perp)
    t = np.full(len(d), np.inf)
    ok = disc >= 0
    if not ok.any():
        return t
    bb, sq = b[ok], np.sqrt(disc[ok])
    c = np.einsum("...j,...j->...", f, f) - radius * radius
    c = c[ok] if np.ndim(c) else c
    # q = b + sign(b) sqrt(disc): the root pair c/q, q without cancellation
    q = bb + np.where(bb >= 0, sq, -sq)
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = c / q
    t1 = q
    near, far = np.minimum(t0, t1), np.maximum(t0, t1)
    near = np.where(np.isnan(near), far, near)
    tm = tmin[ok] if np.ndim(tmin) else tmin
    t[ok] = np.where(near > tm, near, np.where(far > tm, far, np.inf))
    return t


def _hit_plane(o, d, point, normal, tmin=0.0):
    denom = d @ normal
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((point - o) @ normal) / denom
    return np.where(t > tmin, t, np.inf)


def _hit_quad(o, d, corner, u, v, tmin=0.0):
    n = np.cross(u, v)
    t = _hit_plane(o, d, corner, n, tmin)
    ok = np.isfinite(t)
    if not ok.any():
        return t
    oo = o[ok] if o.ndim == 2 else o
    w = oo + t[ok, None] * d[ok] - corner
    nn = n @ n
    # Parallelogram coordinates of the hit, w = a u + b v, by the triple
    # products (w x v).n = w.(v x n) and (u x w).n = w.(n x u)
    a = w @ (np.cross(v, n) / nn)
    b = w @ (np.cross(n, u) / nn)
    inside = (a >= 0) & (a <= 1) & (b >= 0) & (b <= 1)
    tt = t[ok]
    tt[~inside] = np.inf
    t[ok] = tt
    return t


def _hit_box(o, d, center, half, axes, tmin=0.0):
    # Slab test in the box's frame (axes rows are its local x, y, z)
    ol = _xform(np.atleast_2d(o - center), axes.T)
    dl = _xform(d, axes.T)
    # A zero direction component becomes tiny: its slab is then +-inf wide
    dl = np.where(np.abs(dl) < 1e-300, 1e-300, dl)
    t1 = (-half - ol) / dl
    t2 = (half - ol) / dl
    tnear = np.minimum(t1, t2).max(axis=-1)
    tfar = np.maximum(t1, t2).min(axis=-1)
    hit = (tnear <= tfar) & (tfar > tmin)
    t = np.where(tnear > tmin, tnear, tfar)
    return np.where(hit, t, np.inf)


def _box_normal(p, center, half, axes):
    q = _xform(p - center, axes.T) / half
    k = np.argmax(np.abs(q), axis=-1)
    nl = np.zeros_like(q)
    rows = np.arange(len(q))
    nl[rows, k] = np.sign(q[rows, k])
    return _xform(nl, axes)


class _Tracer:
    """The rendered objects, ready for primary and shadow rays."""

    def __init__(self, scene: Scene, ids: list[int], engine: str):
        self.analytic = []  # (oid, kind, geometry)
        mesh_v, mesh_f, mesh_oid = [], [], []
        nv = 0
        for oid in ids:
            o = scene.objects[oid - 1]
            g = o.geometry
            if o.type == "sphere":
                self.analytic.append((oid, "sphere", g))
            elif o.type == "box":
                self.analytic.append((oid, "box", g))
            elif o.type == "plane" and "normal" in g:
                self.analytic.append((oid, "plane", g))
            elif o.type in ("plane", "quad"):
                self.analytic.append((oid, "quad", g))
            else:
                mesh_v.append(g["vertices"])
                mesh_f.append(g["faces"] + nv)
                mesh_oid.append(np.full(len(g["faces"]), oid))
                nv += len(g["vertices"])
        self.bvh = None
        if mesh_v:
            from ..shadows.ray import get_backend

            v = np.concatenate(mesh_v)
            f = np.concatenate(mesh_f)
            self.bvh = get_backend(engine).build(v, f)
            self.face_oid = np.concatenate(mesh_oid)
            tri = v[f]
            n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            norm = np.linalg.norm(n, axis=-1, keepdims=True)
            self.face_normal = n / np.where(norm > 0, norm, 1.0)

    @staticmethod
    def _hit(kind, g, o, d, tmin):
        if kind == "sphere":
            return _hit_sphere(o, d, g["center"], g["radius"], tmin)
        if kind == "plane":
            return _hit_plane(o, d, g["point"], g["normal"], tmin)
        if kind == "quad":
            return _hit_quad(o, d, g["corner"], g["u"], g["v"], tmin)
        return _hit_box(o, d, g["center"], g["half"], g["axes"], tmin)

    def intersect(self, o, d):
        """Nearest hit: t (inf: none), object id (0: none), unit normal."""
        n = len(d)
        best = np.full(n, np.inf)
        oid = np.zeros(n, np.int64)
        which = np.full(n, -1, np.int64)  # index into analytic, or -2: mesh
        face = None
        for k, (i, kind, g) in enumerate(self.analytic):
            t = self._hit(kind, g, o, d, 0.0)
            closer = t < best
            best[closer], oid[closer], which[closer] = t[closer], i, k
        if self.bvh is not None:
            oo = np.broadcast_to(o, d.shape)
            tm, face = self.bvh.intersect(oo, d)
            tm = tm.astype(np.float64)
            closer = (face >= 0) & (tm < best)
            best[closer], which[closer] = tm[closer], -2
            oid[closer] = self.face_oid[face[closer]]
        count("render_rays", n)
        # Normals of the hit surfaces
        normal = np.zeros((n, 3))
        # Hit points where there is a hit (inf * 0 elsewhere would make NaN)
        p = np.zeros((n, 3))
        hit = oid > 0
        p[hit] = (o[hit] if o.ndim == 2 else o) + best[hit, None] * d[hit]
        for k, (_, kind, g) in enumerate(self.analytic):
            m = which == k
            if not m.any():
                continue
            if kind == "sphere":
                normal[m] = (p[m] - g["center"]) / g["radius"]
            elif kind == "plane":
                normal[m] = g["normal"]
            elif kind == "quad":
                nq = np.cross(g["u"], g["v"])
                normal[m] = nq / np.linalg.norm(nq)
            else:
                normal[m] = _box_normal(p[m], g["center"], g["half"], g["axes"])
        if face is not None:
            m = which == -2
            normal[m] = self.face_normal[face[m]]
        return best, oid, normal

    def exit(self, o, d, t, oid):
        """Where rays that entered an object at t leave it again.

        Spheres and boxes: their far intersection; a plane, quad or mesh has
        no inside: NaN (the contract's "unknown").
        """
        out = np.full(len(d), np.nan)
        for i, kind, g in self.analytic:
            m = oid == i
            if kind not in ("sphere", "box") or not m.any():
                continue
            oo = o[m] if o.ndim == 2 else o
            tx = self._hit(kind, g, oo, d[m], t[m])
            out[m] = np.where(np.isfinite(tx), tx, t[m])
        return out

    def occluded(self, o, d, tmax):
        """True where an object lies on o + t d, 0 < t < tmax."""
        occ = np.zeros(len(d), bool)
        for _, kind, g in self.analytic:
            todo = ~occ
            if not todo.any():
                break
            t = self._hit(kind, g, o[todo], d[todo], 0.0)
            occ[todo] = t < tmax[todo]
        if self.bvh is not None:
            todo = ~occ
            if todo.any():
                occ[todo] = self.bvh.occluded(o[todo], d[todo], tmax[todo])
        count("render_shadow_rays", len(d))
        return occ
