"""Compiled per-cell kernels of :mod:`reshadow.surface`.

One pass per cell instead of numpy temporaries of shape (M, N, 4, 3): at
1080p those are hundreds of megabytes each and dominate the build time. The
loops are C (the ``_reshadow_native`` extension module, built from
``reshadow/_native/``), which loads in milliseconds where a JIT's kernels
cost every process a compiler's start-up. These entry points convert their
array arguments to the types the loops take; outputs are preallocated by
the callers (C-contiguous, of the documented types).
"""

from __future__ import annotations

import _reshadow_native as _native
import numpy as np

__all__ = [
    "centre_front",
    "boundary_edges",
    "back_rays",
    "back_faces",
    "masked_mean",
    "face_bounds",
    "keep_triangles",
    "gather_faces",
    "compact",
    "grid_normals",
    "grid_normals_at",
    "grid_normals_of_depth",
    "shadow_rays",
    "label_corners",
    "label_segments",
    "nondegenerate",
    "corner_ids",
    "finite_rows",
]


def _f64(x):
    return np.ascontiguousarray(x, np.float64)


def _i64(x):
    return np.ascontiguousarray(x, np.int64)


def _bool(x):
    return np.ascontiguousarray(x, np.bool_)


def centre_front(points, valid, labels, rel, *, grids=True):
    """The front surface of a centre-sampled grid, every vertex in use.

    Each valid pixel's four triangles join its corners k, k + 1 and its
    middle point; a corner vertex is the mean of the valid pixels around
    it of the pixel's label (`labels` None: one label), and a triangle is
    kept when its doubled area exceeds ``rel`` times its longest edge
    squared. Vertices are numbered corners first (row-major, slot by slot),
    then middle points, and only those a kept triangle uses.

    Returns
    -------
    vertices : (V, 3) float64
    faces : (F, 3) int32, cell by cell, k = 0..3
    cid : (h, w, 4) int64, mid : (h, w) int64
        Each pixel's corner and middle vertex ids (-1: unused); None
        without `grids` (a surface that gets no back needs them not).
    keep : (h, w, 4) bool, or None without `grids`
    """
    valid = _bool(valid)
    h, w = valid.shape
    keep = cid = mid = None
    if grids:
        keep = np.empty((h, w, 4), np.bool_)
        cid = np.empty((h, w, 4), np.int64)
        mid = np.empty((h, w), np.int64)
    lab = None if labels is None else _i64(labels)
    vb, fb = _native.centre_front(_f64(points), valid, lab, float(rel), keep,
                                  cid, mid)  # fmt: skip
    vertices = np.frombuffer(vb, np.float64).reshape(-1, 3)
    faces = np.frombuffer(fb, np.int32).reshape(-1, 3)
    return vertices, faces, cid, mid, keep


def boundary_edges(cid, mid, sel):
    """Edges (n, 2) of the selected triangles (sel (h, w, 4)) that no other
    selected triangle shares: outer edges k = 0..3 unmatched across the
    cell's side, then the spokes into each corner k (triangle k without
    triangle k - 1, then k - 1 without k), row-major within each kind.
    """
    eb = _native.boundary_edges(_i64(cid), _i64(mid), _bool(sel))
    return np.frombuffer(eb, np.int64).reshape(-1, 2)


def back_rays(vertices, front, fseg, bk, camera):
    """The vertices `front` (F, 3) uses, for their back twins.

    `fseg` (F,): each face's segment; `bk`: the segments' completion
    (:class:`reshadow.surface.back._Back`). Returns ``(used, vseg, d, zb)``:
    the used vertex ids (ascending), their segments, the unit directions
    (n, 3) of their own pixel rays in `camera`, and the mirror's planar
    depth of each twin (twice the silhouette's depth on the ray less the
    vertex's own).
    """
    c = np.asarray(camera.camera_to_ndc, np.float64)
    a, b, wc = c[:3, 0], c[:3, 1], c[:3, 3]
    # The affine direction of Camera.ndc_rays
    k0, ku, kv = np.cross(a, b), np.cross(b, wc), -np.cross(a, wc)
    nseg = len(bk.twin) - 1
    bu, bs, bd, bz = _native.back_rays(
        _f64(vertices), _i64(front), _i64(fseg), nseg, _f64(c), _f64(k0),
        _f64(ku), _f64(kv), _f64(bk.planes), _f64(bk.zs), _f64(bk.centres),
    )  # fmt: skip
    return (
        np.frombuffer(bu, np.int64), np.frombuffer(bs, np.int64),
        np.frombuffer(bd, np.float64).reshape(-1, 3), np.frombuffer(bz, np.float64),
    )  # fmt: skip


def back_faces(vertices, used, d, zb, zlim, front, edges, move_rel, rel):
    """Twins (k, 3) and faces (m, 3) of a back completion.

    Each used vertex moves along its ray `d` to the planar depth `zb`,
    clamped between its own depth and ``max(zlim, its depth)``; one that
    moves by no more than ``move_rel`` times its largest coordinate is its
    own twin, the others are appended (twins) after the vertices. The faces:
    the `front` faces reversed on the twins (but those on unmoved vertices
    only), then the stitch quads ``(b, a, a'), (b, a', b')`` of every
    silhouette edge (a, b) of `edges` (n, 2), degenerate ones (``rel``)
    dropped. Faces int32, as the mesh's.
    """
    bq, bf = _native.back_faces(
        _f64(vertices), _i64(used), _f64(d), _f64(zb), _f64(zlim), _i64(front),
        _i64(edges).reshape(-1, 2), float(move_rel), float(rel),
    )  # fmt: skip
    return (np.frombuffer(bq, np.float64).reshape(-1, 3),
            np.frombuffer(bf, np.int32).reshape(-1, 3))  # fmt: skip


def masked_mean(x, mask):
    """``x[mask].mean(0)`` of rows x (n, 3) (mask (n,) bool), bit for bit:
    numpy's row-by-row sums and its division, in one compiled pass."""
    out = np.empty(3)
    _native.masked_mean(_f64(x), _bool(mask), out)
    return out


def face_bounds(vertices, faces):
    """(2, 3) minimum and maximum corner of the vertices the faces use
    (``faces`` (F, 3) int32; +inf / -inf rows when there is none)."""
    out = np.empty((2, 3))
    _native.face_bounds(_f64(vertices), np.ascontiguousarray(faces, np.int32), out)
    return out


def keep_triangles(vertices, cid, mid, ok, rel, keep):
    """keep[r, c, k]: triangle k of cell (r, c) exists and is not degenerate.

    Triangle k joins corners k and k + 1 (``cid`` (h, w, 4)) and the middle
    vertex ``mid[r, c]``; it exists where ``ok[r, c]`` and no id is negative,
    and is degenerate where its doubled area is at most ``rel`` times its
    longest edge squared (or not finite). Edges are taken relative to the
    middle vertex: exact differences even far from the origin.
    """
    _native.keep_triangles(_f64(vertices), _i64(cid), _i64(mid), _bool(ok),
                           float(rel), keep)  # fmt: skip


def gather_faces(cid, mid, keep):
    """Kept triangles as (F, 3) vertex ids, cell by cell, k = 0..3."""
    keep = _bool(keep)
    out = np.empty((np.count_nonzero(keep), 3), np.int64)
    _native.gather_faces(_i64(cid), _i64(mid), keep, out)
    return out


def compact(nv, faces):
    """(used vertex mask, faces renumbered over the used vertices as int32).

    `faces` (F, k): vertex ids in range(nv), int32 (taken as they are) or
    any other integer type (as int64).
    """
    if not (isinstance(faces, np.ndarray) and faces.dtype == np.int32):
        faces = _i64(faces)
    faces = np.ascontiguousarray(faces)
    used = np.empty(nv, np.bool_)
    out = np.empty(faces.shape, np.int32)
    _native.compact(int(nv), faces, used, out)
    return used, out


def grid_normals(p, out):
    """Unit normals of a point grid (h, w, 3) by central differences.

    One-sided where a neighbour is NaN; NaN where a direction has no
    neighbour at all. Turned to face the camera (negative z). `out` is
    (h * w, 3), row-major.
    """
    _native.grid_normals(_f64(p), out)


def grid_normals_valid(p, valid, out):
    """:func:`grid_normals` of `p` (h, w, 3) with NaN wherever `valid` (h,
    w) is False, at the valid pixels only: out (count of valid, 3), in
    row-major order (no masked copy of `p`, no (h, w, 3) normals)."""
    _native.grid_normals_valid(_f64(p), _bool(valid), out)


def grid_normals_at(p, rows, cols, out):
    """:func:`grid_normals` at pixels (rows[i], cols[i]) only, into out (n, 3)."""
    _native.grid_normals_at(_f64(p), _i64(rows), _i64(cols), out)


def grid_normals_of_depth(depth, rays, planar, rows, cols, out, points=None):
    """:func:`grid_normals_at` of the camera's point grid of `depth`, whose
    points are computed for each pixel and its four edge neighbours only
    (the corners of its 3 x 3 neighbourhood are never read).

    `rays`: the camera's pixel rays, as
    :func:`reshadow._camera_kernels.points_at` takes them. A neighbour
    outside the image counts as one without depth, as at the full grid's
    border: the same normals. `points` (n, 3), optional: also each pixel's
    own point, as :func:`~reshadow._camera_kernels.points_at` gives it.
    """
    from .._camera_kernels import kernel_rays

    args = (_f64(depth), kernel_rays(rays), bool(planar), _i64(rows), _i64(cols), out)
    if points is None:
        _native.grid_normals_of_depth(*args)
    else:
        _native.grid_normals_of_depth(*args, points)


def shadow_rays(p, origin, target, direction, nrm, off, rel, absolute, graze, o, d, t,
                idx=None):  # fmt: skip
    """float32 rays from points p (n, 3) towards one light sample.

    `target` (3,) is a point light's position, or `direction` (3,) the way
    to a directional light (target then NaN). Origins are taken relative to
    `origin` (the caster's local frame) and pushed off the receiver by
    ``rel * |p|_inf + absolute`` (or `off` where larger), along the normal
    turned to the light when `nrm` is finite, else along the ray; a light
    within `graze` (cosine) of the receiver's plane counts as on the
    normal's side (the side the camera sees). A ray to a point light aims
    from the pushed origin at the light itself and stops short of it by
    twice the push. t <= 0 marks a ray not to cast (the light at the point).
    `nrm` (n, 3) and `off` (n,) may be empty (none); o, d (n, 3) and t (n,)
    are float32 outputs. With `idx` (k,), the rays of points p[idx] (and
    their `nrm`, `off`) only, o, d (k, 3) and t (k,): no gathered copies.
    """
    if idx is not None and len(idx) == 0:
        return  # no ray (an empty index would read as every point)
    _native.shadow_rays(
        _f64(p), np.zeros(0, np.int64) if idx is None else _i64(idx),
        _f64(origin), _f64(target), _f64(direction),
        _f64(nrm).reshape(-1, 3), _f64(off).reshape(-1),
        float(rel), float(absolute), float(graze), o, d, t,
    )  # fmt: skip


def label_corners(points, valid, labels, corner_pts, counts, owner):
    """Per-label corner vertices of a centre-sampled grid.

    For grid corner (i, j) and slot s: ``owner[i, j, s]`` is the first slot
    holding slot s's label (-1: slot s has no valid pixel); the first slot
    of each label gets the mean of that label's valid pixels around the
    corner in ``corner_pts[i, j, s]`` and their number in ``counts``; other
    slots get NaN and 0. Slot s of corner (i, j) is pixel (i - 1 + sr,
    j - 1 + sc), (sr, sc) = (0, 0), (0, 1), (1, 1), (1, 0) for s = 0..3.
    """
    _native.label_corners(_f64(points), _bool(valid), _i64(labels), corner_pts,
                          counts, owner)  # fmt: skip


def label_segments(valid, labels, out, connectivity: int = 8):
    """8- or 4-connected components of `valid` within equal `labels` (None:
    one label), by union-find over the rows' runs of one label.

    ``out`` (int32, like `valid`): 0 where not valid, else 1, 2, ... in order
    of first appearance (row-major).
    """
    labels = None if labels is None else _i64(labels)
    _native.label_segments(_bool(valid), labels, out, int(connectivity))


def several_components(valid, connectivity: int = 8) -> bool:
    """Whether `valid` holds more than one 8- or 4-connected component (the
    components of :func:`label_segments` without labels), from its rows'
    runs: no label per pixel is made."""
    return _native.several_components(_bool(valid), int(connectivity))


def nondegenerate(vertices, faces, rel, out):
    """out[f]: face f is finite and its doubled area exceeds rel * edge^2."""
    _native.nondegenerate(_f64(vertices), _i64(faces), float(rel), out)


def corner_ids(valid, owner, remap, cid):
    """Vertex id of corner k of every valid pixel (centre grid, labels).

    Corner k of pixel (r, c) is grid corner (r + sr, c + sc) (the slot
    offsets of :func:`label_corners`), where the pixel sits in slot
    (k + 2) % 4; its vertex is that slot's owner's, ``remap[4 * corner +
    owner]`` (remap: slot -> vertex number). -1 for pixels without depth.
    """
    _native.corner_ids(_bool(valid), _i64(owner), _i64(remap), cid)


def finite_rows(p, out=None):
    """out[i] = all three coordinates of point p[i] are finite.

    `p` (..., 3); `out` (n,) bool, or None: a new array of p's leading
    shape, returned.
    """
    p = _f64(p)
    ret = np.empty(p.shape[:-1], np.bool_) if out is None else out
    _native.finite_rows(p.reshape(-1, 3), ret.reshape(-1))
    return ret
