"""The visible (front) surface of a depth image as a triangle grid.

Every pixel (or cell of corner samples) becomes four triangles around a
middle vertex (thesis figs. 4.4, 4.5); :func:`segments` numbers the
connected parts that are reconstructed apart. The choices made where
the thesis is vague are listed in :mod:`reshadow.surface.reconstruction`.
"""

from __future__ import annotations

import numpy as np

from .._constants import (
    DEGENERATE_AREA_REL,
)

__all__ = ["segments"]


# Corner order around a pixel or cell: top-left, top-right, bottom-right,
# bottom-left (row offset, column offset). Triangle k joins corners k, k + 1
# and the middle vertex; in the contract's camera space (+y up) that winding
# gives normals facing the camera.
_CORNERS = ((0, 0), (0, 1), (1, 1), (1, 0))


# ---------------------------------------------------------------------------
# helpers


def _ray_points(camera, ndc: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Camera-space points at `depth` (camera's convention) on NDC rays."""
    origin, direction = camera.ndc_rays(ndc)
    if camera.depth == "ray":
        t = depth
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (depth - origin[..., 2]) / direction[..., 2]
    return origin + t[..., None] * direction


def _shift(a: np.ndarray, dr: int, dc: int, fill) -> np.ndarray:
    """`a` (rows, cols, ...) read at (r + dr, c + dc); `fill` outside."""
    out = np.full_like(a, fill)
    h, w = a.shape[:2]
    rs, re = max(0, -dr), min(h, h - dr)
    cs, ce = max(0, -dc), min(w, w - dc)
    if rs < re and cs < ce:
        out[rs:re, cs:ce] = a[rs + dr : re + dr, cs + dc : ce + dc]
    return out


def _check_grid(arr, shape, name, kind):
    if arr is None:
        return None
    a = np.asarray(arr)
    if a.shape != tuple(shape):
        raise ValueError(f"`{name}` must have shape {tuple(shape)}, got {a.shape}")
    if kind == "bool":
        return a.astype(bool)
    if not np.issubdtype(a.dtype, np.integer):
        raise TypeError(f"`{name}` must be an integer array, got dtype {a.dtype}")
    return a.astype(np.int64)


def segments(valid: np.ndarray, labels: np.ndarray | None = None) -> np.ndarray:
    """Connected segments of the valid pixels, 8-connected within one label.

    Parameters
    ----------
    valid : ndarray of bool, shape (M, N)
    labels : ndarray of int, shape (M, N), optional
        Pixels of different labels never join one segment.

    Returns
    -------
    seg : ndarray of int32, shape (M, N)
        0 where not valid, else the segment number (1, 2, ...).
    """
    from ._kernels import label_segments

    valid = np.asarray(valid, bool)
    if labels is not None:
        labels = np.ascontiguousarray(labels, np.int64)
    # Union-find over the rows' runs of one label, 8-connected, numbered in
    # order of first appearance
    seg = np.empty(valid.shape, np.int32)
    label_segments(valid, labels, seg)
    return seg


# ---------------------------------------------------------------------------
# grid construction: corner ids (h, w, 4), middle ids (h, w), vertex array


def _centre_grid(points, valid, labels, camera, extrapolate, depth):
    """Cells = pixels; middle vertex = the pixel's point (fig. 4.5)."""
    h, w = valid.shape
    pz = np.where(valid[..., None], points, 0.0)
    if labels is None:
        # Corner (i, j) = mean of the valid pixels (i-1..i, j-1..j)
        s = np.zeros((h + 1, w + 1, 3))
        n = np.zeros((h + 1, w + 1))
        for dr, dc in _CORNERS:
            s[dr : dr + h, dc : dc + w] += pz
            n[dr : dr + h, dc : dc + w] += valid
        with np.errstate(invalid="ignore", divide="ignore"):
            corner_pts = (s / n[..., None]).reshape(-1, 3)
        gid = np.arange((h + 1) * (w + 1)).reshape(h + 1, w + 1)
        cid = np.stack([gid[dr : dr + h, dc : dc + w] for dr, dc in _CORNERS], -1)
        cid = np.where(valid[..., None], cid, -1)
    else:
        # Around grid corner (i, j) sit four pixels, slot s at (i-1+sr, j-1+sc).
        # A corner vertex is owned by the first slot holding its label; its
        # position is the mean over the valid pixels of that label.
        from ._kernels import corner_ids, label_corners

        # Around grid corner (i, j) sit four pixels, slot s at (i-1+sr,
        # j-1+sc). A corner vertex is owned by the first slot holding its
        # label; its position is the mean over the valid pixels of that label
        corner_pts = np.empty((h + 1, w + 1, 4, 3))
        counts = np.empty((h + 1, w + 1, 4))
        owner = np.empty((h + 1, w + 1, 4), np.int64)
        label_corners(
            np.ascontiguousarray(pz, np.float64),
            np.ascontiguousarray(valid),
            np.ascontiguousarray(labels, np.int64),
            corner_pts,
            counts,
            owner,
        )
        corner_pts = corner_pts.reshape(-1, 3)
    if extrapolate:
        # Silhouette corners (a pixel around them null or of another label)
        # move onto their own ray at the mean depth of their pixels: the
        # surface then covers whole pixels instead of stopping at the pixel
        # centres, and stays watertight (the vertex is still shared)
        hh, ww = h + 1, w + 1
        gi, gj = np.mgrid[0:hh, 0:ww]
        ndc = np.stack([gj / w, gi / h], -1).astype(np.float64)
        zc = np.where(valid, depth, 0.0).astype(np.float64)
        if labels is None:
            zs = np.zeros((hh, ww))
            for dr, dc in _CORNERS:
                zs[dr : dr + h, dc : dc + w] += zc
            with np.errstate(invalid="ignore", divide="ignore"):
                zm = zs / n
            part = (n > 0) & (n < 4)
            corner_pts[part.ravel()] = _ray_points(camera, ndc[part], zm[part])
        else:
            lab = np.full((h + 2, w + 2), -1, np.int64)
            lab[1:-1, 1:-1] = np.where(valid, labels, -1)
            sl = [lab[sr : sr + hh, sc : sc + ww] for sr, sc in _CORNERS]
            zp = np.zeros((h + 2, w + 2))
            zp[1:-1, 1:-1] = zc
            sz = [zp[sr : sr + hh, sc : sc + ww] for sr, sc in _CORNERS]
            cp = corner_pts.reshape(hh, ww, 4, 3)
            for s in range(4):
                zsum = np.zeros((hh, ww))
                for t in range(4):
                    zsum += np.where(sl[t] == sl[s], sz[t], 0.0)
                part = (counts[:, :, s] > 0) & (counts[:, :, s] < 4)
                zm = zsum[part] / counts[:, :, s][part]
                cp[:, :, s][part] = _ray_points(camera, ndc[part], zm)
    if labels is not None:
        # Only the owned slots become vertices (about one in four: copying
        # all four slots per corner costs more than this gather), and each
        # pixel's corner k is the owner of the slot opposite k (one pass)
        owned = counts.reshape(-1) > 0
        remap = np.cumsum(owned) - 1
        corner_pts = corner_pts[owned]
        cid = np.empty((h, w, 4), np.int64)
        corner_ids(np.ascontiguousarray(valid), owner, remap, cid)
    nc = len(corner_pts)
    mid = np.where(valid, nc + np.arange(h * w).reshape(h, w), -1)
    vertices = np.concatenate([corner_pts, points.reshape(-1, 3)])
    return vertices, cid, mid, valid


def _corner_grid(points, valid, labels, camera, extrapolate):
    """Cells between samples; middle vertex = mean of valid corners (fig. 4.4)."""
    hh, ww = valid.shape
    h, w = hh - 1, ww - 1
    gid = np.arange(hh * ww).reshape(hh, ww)
    cv = np.stack([valid[dr : dr + h, dc : dc + w] for dr, dc in _CORNERS], -1)
    cp = np.stack([points[dr : dr + h, dc : dc + w] for dr, dc in _CORNERS], -2)
    cg = np.stack([gid[dr : dr + h, dc : dc + w] for dr, dc in _CORNERS], -1)
    if labels is None:
        cl = np.where(cv, 0, -1)
    else:
        cl = np.stack([labels[dr : dr + h, dc : dc + w] for dr, dc in _CORNERS], -1)
        cl = np.where(cv, cl, -1)
    # One layer per distinct label among a cell's corners (at most four)
    layers = []
    for m in range(1 if labels is None else 4):
        lab_m = cl[..., m] if labels is not None else np.zeros((h, w), np.int64)
        active = cv[..., m] if labels is not None else cv.any(-1)
        for t in range(m):
            active &= cl[..., t] != lab_m
        member = cv & (cl == lab_m[..., None]) & active[..., None]
        n = member.sum(-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            centre = (np.where(member[..., None], cp, 0.0).sum(-2)) / n[..., None]
        layers.append((active & (n > 0), member, centre))
    extra_pts = []
    nsamp = hh * ww
    base = nsamp
    out_cid, out_mid, out_ok, mids = [], [], [], []
    if extrapolate:
        # The corner's own ray, to put a null corner at the middle's depth
        ndc = np.stack(
            [camera.pixel_ndc()[dr : dr + h, dc : dc + w] for dr, dc in _CORNERS],
            -2,
        )
    for active, member, centre in layers:
        cid = np.where(member, cg, -1)
        if extrapolate:
            need = active[..., None] & ~member
            zc = camera.depth_of(centre)
            ext = _ray_points(camera, ndc, np.broadcast_to(zc[..., None], need.shape))
            k = int(need.sum())
            ids = np.full(need.shape, -1, np.int64)
            ids[need] = base + np.arange(k)
            extra_pts.append(ext[need])
            base += k
            cid = np.where(need, ids, cid)
        mids.append((active, centre))
        out_cid.append(cid)
        out_ok.append(active)
    # Middle vertices after samples and extrapolated corners
    allmid = []
    for active, centre in mids:
        k = int(active.sum())
        mid = np.full((h, w), -1, np.int64)
        mid[active] = base + np.arange(k)
        base += k
        allmid.append(centre[active])
        out_mid.append(mid)
    vertices = np.concatenate([points.reshape(-1, 3), *extra_pts, *allmid])
    return vertices, out_cid, out_mid, out_ok


def _faces(vertices, cid, mid, ok):
    """Which of the four triangles of each cell are kept, (h, w, 4) bool.

    A triangle is kept when its cell is valid, none of its vertices is null
    and it is not degenerate (doubled area at most ``DEGENERATE_AREA_REL``
    times its longest edge squared).
    """
    from ._kernels import keep_triangles

    keep = np.empty(cid.shape, bool)
    keep_triangles(
        np.ascontiguousarray(vertices, np.float64),
        np.ascontiguousarray(cid, np.int64),
        np.ascontiguousarray(mid, np.int64),
        np.ascontiguousarray(ok, bool),
        DEGENERATE_AREA_REL,
        keep,
    )
    return keep


def _gather(cid, mid, keep):
    """Faces (F, 3) int64 of the kept triangles, cell by cell."""
    from ._kernels import gather_faces

    return gather_faces(
        np.ascontiguousarray(cid, np.int64),
        np.ascontiguousarray(mid, np.int64),
        np.ascontiguousarray(keep, bool),
    )


def _compact_grid(vertices, faces, layers):
    """:func:`_compact` that also renumbers the grid's (cid, mid) id arrays.

    The centre grid holds up to four vertices per corner, most of them
    unused: the back completion, which copies and indexes the vertex array,
    then works on the used ones only. Ids of unused vertices become -1.
    """
    from ._kernels import compact

    used, faces = compact(len(vertices), faces)
    remap = np.where(used, np.cumsum(used) - 1, -1)

    def renumber(ids):
        return np.where(ids >= 0, remap[np.maximum(ids, 0)], -1)

    layers = [(renumber(c), renumber(m), ok) for c, m, ok in layers]
    return vertices[used], faces.astype(np.int64), layers


def _compact(vertices, faces):
    """Drop unreferenced vertices; renumber faces."""
    if len(faces) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int32)
    from ._kernels import compact

    used, remap = compact(len(vertices), faces)
    # A reconstruction mostly uses every vertex it made: no gathered copy then
    return (vertices if used.all() else vertices[used]), remap
