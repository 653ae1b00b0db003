"""Visible-surface reconstruction from a depth image (thesis section 4.1).

Every pixel becomes four triangles that share a vertex at the pixel's middle.
For centre-sampled images the middle vertex is the pixel's own point and each
corner is the mean of the non-null points of the (up to four) pixels around
that corner (thesis fig. 4.5); for corner-sampled images the samples are the
corners of a grid of cells and each cell's middle vertex is the mean of its
non-null corners (fig. 4.4). A triangle with a null vertex is dropped.

Where the thesis is vague this module decides, and says so:

* In a centre-sampled image a valid pixel contributes to each of its own four
  corners, so none of its corners is ever null: only corner-sampled images
  drop triangles at silhouettes, and only they change with `extrapolate`.
* `extrapolate` (fig. 4.7, "sampled depth values are assigned to all parts of
  the pixel") puts a null corner on its own pixel ray at the depth of the
  cell's middle vertex. Assigning the middle *point* itself, as a literal
  reading suggests, would give zero-area triangles (removed as degenerate);
  the depth gives the "flanged" triangles parallel to the image plane that
  the thesis describes.
* Triangles of zero area (collinear or coincident vertices, e.g. depth 0 in a
  pinhole camera) are removed at build, so no face has an undefined normal.
* With `labels`, no triangle crosses a label boundary: corners are averaged
  over same-label pixels only, and pixels of different labels never share a
  vertex (thesis section 4.2: objects are reconstructed separately).
* `back` (beyond the thesis) closes each connected segment with a back
  surface, stitched to the front along the silhouette: the front-only
  surface misses the part of a shadow that an object's hidden back casts.
  Every front vertex moves back along its own pixel ray, so the back covers
  exactly the segment's silhouette (a prism-like sweep of the outline), to
  a depth that each completion estimates:

  - 'mirror': the front mirrored about the segment's silhouette plane.
    Right for objects symmetric about that plane (spheres, cylinders seen
    side-on); a box comes out too deep (its top face mirrors far behind it).
  - 'slab': the segment's planar facets (clusters of its pixel normals)
    each span a slab, from the facet's own plane to the segment's deepest
    point along that normal; a vertex moves to where its ray leaves the
    intersection of the slabs. For a box whose visible faces are seen whole
    that intersection *is* the box; a single flat facet gets no thickness.
  - 'auto': 'slab' for segments whose facets cover ``FACET_COVERAGE`` of
    their interior pixels, 'mirror' for the others (curved segments). A
    segment that is one flat facet is a card: the image cannot show how
    deep it is, and no guess is made. Where the file says,
    ``reshadow:thickness`` gives such a facet that depth behind it (under
    'slab' too), and a ``Zback`` channel (the depth where each pixel's ray
    leaves its surface, as deep renderers write it) places the back of any
    completion wherever it is known.

  A back never reaches deeper than ``2 zmax - zmin`` of its segment (planar
  depth), or for a flat facet given a thickness t ``zmax + t /
  FLAT_FACET_COS``, or the deepest ``Zback`` of the segment, which bounds
  it for shadow-volume culling (:func:`reshadow.plan.caster_bounds`), and
  segments that are background seen through the frame
  (``MIRROR_BORDER_FRACTION``) get none.
"""

from __future__ import annotations

import logging
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from ._constants import (
    BACK_MOVE_REL,
    DEGENERATE_AREA_REL,
    FACET_ANGLE_DEG,
    FACET_COVERAGE,
    FACET_MAX,
    FACET_MIN_SHARE,
    FLAT_FACET_COS,
    MIRROR_BORDER_FRACTION,
)
from ._instrument import count
from ._validation import check_depth, validate_method

__all__ = ["Mesh", "reconstruct", "segments", "planar_zback", "BACKS", "HIDDEN"]

#: Back-surface completions of :func:`reconstruct`.
BACKS = ("none", "mirror", "slab", "auto")
#: Hidden-surface completions of :func:`reconstruct`.
HIDDEN = ("none", "extend")
_NONE, _MIRROR, _SLAB = 0, 1, 2

log = logging.getLogger(__name__)

# Corner order around a pixel or cell: top-left, top-right, bottom-right,
# bottom-left (row offset, column offset). Triangle k joins corners k, k + 1
# and the middle vertex; in the contract's camera space (+y up) that winding
# gives normals facing the camera.
_CORNERS = ((0, 0), (0, 1), (1, 1), (1, 0))


@dataclass
class Mesh:
    """A triangle mesh in camera space.

    Parameters
    ----------
    vertices : ndarray of float64, shape (V, 3)
        Vertex positions (camera space of the image it was built from).
    faces : ndarray of int32, shape (F, 3)
        Vertex indices of each triangle.
    """

    vertices: np.ndarray
    faces: np.ndarray

    def __post_init__(self):
        self.vertices = np.ascontiguousarray(self.vertices, np.float64).reshape(-1, 3)
        self.faces = np.ascontiguousarray(self.faces, np.int32).reshape(-1, 3)

    @classmethod
    def empty(cls) -> Mesh:
        """A mesh with no vertices and no faces."""
        return cls(np.zeros((0, 3)), np.zeros((0, 3), np.int32))

    @property
    def is_empty(self) -> bool:
        """True when the mesh has no faces."""
        return len(self.faces) == 0

    @property
    def bounds(self) -> np.ndarray | None:
        """(2, 3) array of the minimum and maximum corner; None when empty."""
        if self.is_empty:
            return None
        used = np.zeros(len(self.vertices), bool)
        used[self.faces.ravel()] = True
        v = self.vertices[used]
        return np.stack([v.min(axis=0), v.max(axis=0)])

    @property
    def face_normals(self) -> np.ndarray:
        """Unit normal of each face, shape (F, 3)."""
        v = self.vertices[self.faces]
        n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    def to_trimesh(self):
        """The mesh as a :class:`trimesh.Trimesh` (no merging or repair)."""
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)

    def export(self, path: str | os.PathLike, file_type: str | None = None) -> None:
        """Write the mesh (PLY, OBJ, glTF/GLB, ... by suffix) atomically.

        The file is written next to `path` under a temporary name and renamed,
        so a reader never sees a half-written mesh.
        """
        path = Path(path)
        file_type = file_type or path.suffix.lstrip(".").lower()
        if not file_type:
            raise ValueError(f"cannot tell the mesh format of {str(path)!r}")
        fd, tmp = tempfile.mkstemp(
            prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent or "."
        )
        os.close(fd)
        try:
            self.to_trimesh().export(tmp, file_type=file_type)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    @staticmethod
    def concatenate(meshes) -> Mesh:
        """One mesh holding all faces of `meshes`."""
        meshes = [m for m in meshes if not m.is_empty]
        if not meshes:
            return Mesh.empty()
        offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
        return Mesh(
            np.concatenate([m.vertices for m in meshes]),
            np.concatenate([m.faces + o for m, o in zip(meshes, offsets, strict=True)]),
        )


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
    import cv2

    valid = np.asarray(valid, bool)
    if labels is None:
        _, seg = cv2.connectedComponents(valid.astype(np.uint8), connectivity=8)
        return seg.astype(np.int32)
    from ._surface_kernels import label_segments

    # Union-find over same-label 8-neighbour links, numbered in order of
    # first appearance
    seg = np.empty(valid.shape, np.int32)
    label_segments(valid, np.ascontiguousarray(labels, np.int64), seg)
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
        from ._surface_kernels import corner_ids, label_corners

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


def _tri(cid, mid):
    """Vertex ids (h, w, 4, 3) of the four triangles of every cell."""
    tri = np.empty(cid.shape + (3,), np.int64)
    for k in range(4):
        tri[..., k, 0] = cid[..., k]
        tri[..., k, 1] = cid[..., (k + 1) % 4]
        tri[..., k, 2] = mid
    return tri


def _faces(vertices, cid, mid, ok):
    """Which of the four triangles of each cell are kept, (h, w, 4) bool.

    A triangle is kept when its cell is valid, none of its vertices is null
    and it is not degenerate (doubled area at most ``DEGENERATE_AREA_REL``
    times its longest edge squared).
    """
    from ._surface_kernels import keep_triangles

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
    from ._surface_kernels import gather_faces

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
    from ._surface_kernels import compact

    used, faces = compact(len(vertices), np.ascontiguousarray(faces, np.int64))
    remap = np.where(used, np.cumsum(used) - 1, -1)

    def renumber(ids):
        return np.where(ids >= 0, remap[np.maximum(ids, 0)], -1)

    layers = [(renumber(c), renumber(m), ok) for c, m, ok in layers]
    return vertices[used], faces.astype(np.int64), layers


def _compact(vertices, faces):
    """Drop unreferenced vertices; renumber faces."""
    if len(faces) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int32)
    from ._surface_kernels import compact

    used, remap = compact(len(vertices), np.ascontiguousarray(faces, np.int64))
    return vertices[used], remap


# ---------------------------------------------------------------------------
# back-surface completion


@dataclass
class _Back:
    """Per-segment back completion (index = segment number)."""

    twin: np.ndarray  # bool: the segment gets a back
    zs: np.ndarray  # deepest silhouette depth (mirror fallback)
    planes: np.ndarray  # silhouette plane (n, offset) for the mirror
    zlim: np.ndarray  # deepest planar depth a back vertex may reach
    mode: np.ndarray  # _NONE, _MIRROR or _SLAB
    slabs: dict  # segment -> (normals, centre, lo, hi) for _SLAB
    centres: np.ndarray  # mirror centre (pinhole cameras), NaN: the plane


def _boundary_edges(tri, keep):
    """Front-surface edges used by one kept triangle only: (n, 2) vertex ids.

    Found on the cell grid (no edge sort): an outer edge is shared with the
    neighbouring cell's opposite triangle when that one is kept with the same
    two vertices; a spoke to the middle vertex with the cell's previous or
    next triangle.
    """
    edges = []
    # Outer edge k of cell (r, c) against edge k + 2 of the cell across it
    across = {0: (-1, 0), 1: (0, 1), 2: (1, 0), 3: (0, -1)}
    for k, (dr, dc) in across.items():
        j = (k + 2) % 4
        nb_tri = _shift(tri[..., j, :2], dr, dc, -1)
        nb_keep = _shift(keep[..., j], dr, dc, False)
        shared = (
            nb_keep
            & (nb_tri[..., 0] == tri[..., k, 1])
            & (nb_tri[..., 1] == tri[..., k, 0])
        )
        b = keep[..., k] & ~shared
        edges.append(tri[..., k, :2][b])
    # Spoke into corner k: edge (mid -> corner k) of triangle k, shared with
    # edge (corner k -> mid) of triangle k - 1
    for k in range(4):
        p = (k - 1) % 4
        b = keep[..., k] & ~keep[..., p]
        edges.append(np.stack([tri[..., k, 2][b], tri[..., k, 0][b]], -1))
        b = keep[..., p] & ~keep[..., k]
        edges.append(np.stack([tri[..., p, 1][b], tri[..., p, 2][b]], -1))
    return np.concatenate(edges) if edges else np.zeros((0, 2), np.int64)


def _twins(depth_pts, valid, seg, back, camera, seen=None, thickness=None,
           zback=None):  # fmt: skip
    """Which segments get a back surface, and how (a :class:`_Back`).

    `thickness` (scene units) is the depth a lone flat facet gets behind its
    plane; `zback` (M, N) planar depth where each pixel's ray leaves its
    surface (NaN: unknown) lifts a segment's depth limit to what it says.
    """
    h, w = valid.shape
    nseg = int(seg.max())
    if nseg == 0:
        return None
    # Boundary pixels: a 4-neighbour outside the segment (or off the image)
    pad = np.pad(seg, 1, constant_values=0)
    inner = np.ones_like(valid)
    for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0)):
        inner &= pad[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w] == seg
    boundary = valid & ~inner
    border = np.zeros_like(valid)
    border[0, :] = border[-1, :] = border[:, 0] = border[:, -1] = True
    nb = np.bincount(seg[boundary], minlength=nseg + 1)
    nbord = np.bincount(seg[boundary & border], minlength=nseg + 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = nbord / np.maximum(nb, 1)
    twin = (frac <= MIRROR_BORDER_FRACTION) & (nb > 0)
    twin[0] = False
    # Silhouette depth: deepest boundary pixel off the image border
    z = depth_pts[..., 2]
    sil = boundary & ~border
    zs = np.full(nseg + 1, -np.inf)
    np.maximum.at(zs, seg[sil], z[sil])
    twin &= np.isfinite(zs)
    skipped = int(((frac > MIRROR_BORDER_FRACTION) & (nb > 0))[1:].sum())
    if skipped:
        log.info(
            "back=%r: %d segment(s) touch the image border on more than "
            "%.0f%% of their outline (background): no back surface",
            back,
            skipped,
            100 * MIRROR_BORDER_FRACTION,
        )
    if not twin.any():
        return None
    # Depth range of each segment's points
    zall = z[valid]
    sall = seg[valid]
    zmax = np.full(nseg + 1, -np.inf)
    zmin = np.full(nseg + 1, np.inf)
    np.maximum.at(zmax, sall, zall)
    np.minimum.at(zmin, sall, zall)
    # Silhouette surface: the least-squares plane through each segment's
    # silhouette points (a flat object's twin then has no thickness)
    planes = np.full((nseg + 1, 4), np.nan)
    zshift = np.zeros(nseg + 1)
    centres = np.full((nseg + 1, 3), np.nan)
    perspective = camera.is_perspective
    pts = depth_pts[sil]
    sid = seg[sil]
    order = np.argsort(sid, kind="stable")
    pts, sid = pts[order], sid[order]
    starts = np.searchsorted(sid, np.arange(nseg + 2))
    for k in np.flatnonzero(twin):
        q = pts[starts[k] : starts[k + 1]]
        if len(q) < 3:
            continue
        c = q.mean(0)
        _, sv, vt = np.linalg.svd(q - c, full_matrices=False)
        if len(sv) < 2 or not sv[1] > 0:
            continue
        # Facing away from the camera, and moved back to the deepest
        # silhouette point: a sphere's outline circle is tilted by
        # perspective and this recovers its far half (a flat object's outline
        # lies in its plane, so nothing moves)
        n = vt[-1] if vt[-1][2] >= 0 else -vt[-1]
        offset = float((q @ n).max())
        planes[k] = (*n, offset)
        if perspective and offset > 0:
            # Seen from a pinhole, a sphere's outline is a circle (radius a,
            # at distance s along its axis) a^2 / s in front of the centre
            # (the tangent cone), and every chord's midpoint is the centre's
            # projection on the ray: mirror about that point, not the
            # outline's plane (too shallow by 2 a^2 / s in the middle). `a`
            # from the outline's narrower principal axis (a circle's
            # variance is a^2 / 2 along each), so that a cylinder seen
            # side-on takes its radius, not its length; the shift at most
            # the segment's depth range, the bound reshadow.plan assumes
            a2 = 2.0 * float(sv[1]) ** 2 / len(q)
            shift = min(a2 / offset, float(zmax[k] - zmin[k]))
            centres[k] = c + n * (offset - float(c @ n) + shift)
            zshift[k] = shift
    # Depth limit of each back: 2 (zmax + shift) - zmin of the segment's
    # points, at most 4 zmax - 3 zmin (the bound that shadow-volume culling,
    # reshadow.plan, relies on)
    zlim = 2.0 * (zmax + zshift) - zmin
    if zback is not None:
        # The file says how deep its surfaces are: no guess limits that
        known = valid & np.isfinite(zback)
        np.maximum.at(zlim, seg[known], zback[known])
    # Completion of each segment: mirror, or slabs of its planar facets
    mode = np.where(twin, _MIRROR, _NONE)
    slabs: dict = {}
    if back in ("slab", "auto"):
        from ._surface_kernels import grid_normals

        nrm = np.empty_like(depth_pts)
        grid_normals(np.where(valid[..., None], depth_pts, np.nan), nrm.reshape(-1, 3))
        # Facet normals from interior pixels only: a boundary pixel's
        # difference may reach into another segment
        usable = (inner & valid & np.isfinite(nrm).all(-1))[valid]
        pv, nv = depth_pts[valid], nrm[valid]
        sv = np.ones(len(pv), bool) if seen is None else seen[valid]
        order = np.argsort(sall, kind="stable")
        bounds = np.searchsorted(sall[order], np.arange(nseg + 2))
        for k in np.flatnonzero(twin):
            ix = order[bounds[k] : bounds[k + 1]]
            fit = _slab_fit(pv[ix], nv[ix][usable[ix]])
            if fit is None:
                continue
            normals, coverage, centre, lo, hi = fit
            if back == "slab" or coverage >= FACET_COVERAGE:
                mode[k] = _SLAB
                if thickness and len(normals) == 1:
                    lo, hi = _thicken(normals[0], centre, lo, hi, camera,
                                      thickness)  # fmt: skip
                    zlim[k] = max(zlim[k], zmax[k] + thickness / FLAT_FACET_COS)
                slabs[k] = (normals, centre, lo, hi)
        log.debug(
            "back=%r: %d segment(s) mirrored, %d completed by facet slabs",
            back,
            int((mode == _MIRROR).sum()),
            int((mode == _SLAB).sum()),
        )
    return _Back(twin, zs, planes, zlim, mode, slabs, centres)


def _dominant_normals(nrm: np.ndarray):
    """Greedy clusters of unit normals (n, 3): (centres (K, 3), covered share).

    Each round takes the normal with the most others within
    ``FACET_ANGLE_DEG`` (candidates and counts from an even subsample, so a
    round costs O(n)), refines the centre to the mean of its members and
    removes them; a round that gathers under ``FACET_MIN_SHARE`` of the
    normals ends the search (what is left is edges and curvature).
    """
    cos_t = np.cos(np.radians(FACET_ANGLE_DEG))
    total = len(nrm)
    rest = nrm
    centres = []
    covered = 0
    for _ in range(FACET_MAX):
        if len(rest) < max(3, FACET_MIN_SHARE * total):
            break
        sub = rest[:: max(1, len(rest) // 4096)]
        cand = sub[:: max(1, len(sub) // 64)]
        c = cand[int(np.argmax((sub @ cand.T > cos_t).sum(0)))]
        for _ in range(2):
            near = rest @ c > cos_t
            m = rest[near].mean(0)
            c = m / np.linalg.norm(m)
        near = rest @ c > cos_t
        if near.sum() < FACET_MIN_SHARE * total:
            break
        centres.append(c)
        covered += int(near.sum())
        rest = rest[~near]
    return np.asarray(centres).reshape(-1, 3), covered / max(total, 1)


def _slab_fit(q: np.ndarray, nrm: np.ndarray):
    """Facet slabs of one segment: points q (n, 3), interior normals (m, 3).

    Returns (normals (K, 3), coverage, centre (3,), lo (K,), hi (K,)) with
    ``lo <= n_k . (p - centre) <= hi`` holding for every point p; None when
    no facet was found.
    """
    if len(nrm) < 3:
        return None
    normals, coverage = _dominant_normals(nrm)
    if len(normals) == 0:
        return None
    centre = q.mean(0)
    s = (q - centre) @ normals.T
    return normals, coverage, centre, s.min(0), s.max(0)


def _thicken(n, centre, lo, hi, camera, thickness):
    """The slab of a lone flat facet widened away from the camera.

    n is the facet's normal, (lo, hi) its slab: ``lo <= n . (x - centre) <=
    hi``; the side the camera does not see moves back by `thickness`.
    """
    _, d = camera.ndc_rays(camera.project(centre[None]))
    lo, hi = lo.copy(), hi.copy()
    # The slab coordinate n . (x - centre) grows away from the camera when n
    # points along the ray
    if float(d[0] @ n) > 0:
        hi[0] += thickness
    else:
        lo[0] -= thickness
    return lo, hi


def _slab_depth(p, d, normals, centre, lo, hi):
    """Planar depth where rays p + s d (s >= 0) leave the slabs' polytope.

    p, d : (n, 3). Each slab ``lo_k <= n_k . (x - centre) <= hi_k`` is left
    through the side the ray heads for; the polytope is left at the first.
    A ray (nearly) parallel to every slab stays at its point.
    """
    x = p - centre
    s_exit = np.full(len(p), np.inf)
    for n, a, b in zip(normals, lo, hi, strict=True):
        nd = d @ n
        nx = x @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(nd < 0, (a - nx) / nd, (b - nx) / nd)
        # Parallel to this slab's planes: it never leaves through them
        s = np.where(np.abs(nd) > 1e-9, np.maximum(s, 0.0), np.inf)
        s_exit = np.minimum(s_exit, s)
    s_exit = np.where(np.isfinite(s_exit), s_exit, 0.0)
    return p[:, 2] + s_exit * d[:, 2]


def _vertex_zback(p, vseg, zback, pixel_seg, camera):
    """Known back depth at vertices p (n, 3), NaN where none is known.

    Bilinear in the pixels around each vertex, over those of its own
    segment whose back is known (weights renormalised): a pixel's middle
    vertex takes its own pixel's value, a corner vertex the mean of the
    pixels that share it.
    """
    h, w = zback.shape
    # Continuous pixel coordinates with pixel centres on integers
    uv = camera.project(p)[:, :2] * (w, h) - 0.5
    uv = np.where(np.isfinite(uv), uv, -2.0)
    base = np.floor(uv)
    frac = uv - base
    acc = np.zeros(len(p))
    wsum = np.zeros(len(p))
    for dc in (0, 1):
        for dr in (0, 1):
            c = np.clip(base[:, 0].astype(np.int64) + dc, 0, w - 1)
            r = np.clip(base[:, 1].astype(np.int64) + dr, 0, h - 1)
            wt = (frac[:, 0] if dc else 1 - frac[:, 0]) * (
                frac[:, 1] if dr else 1 - frac[:, 1]
            )
            z = zback[r, c]
            ok = (pixel_seg[r, c] == vseg) & np.isfinite(z) & (wt > 0)
            acc += np.where(ok, wt * np.where(ok, z, 0.0), 0.0)
            wsum += np.where(ok, wt, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(wsum > 0, acc / wsum, np.nan)


def _complete_back(vertices, tri, keep, cell_seg, bk, camera, zback=None,
                   pixel_seg=None):  # fmt: skip
    """Append back faces and silhouette stitches for the twin segments."""
    twin, zs, planes = bk.twin, bk.zs, bk.planes
    sel = keep & twin[cell_seg][..., None]
    if not sel.any():
        return vertices, np.zeros((0, 3), np.int64)
    front = tri[sel]
    mark = np.zeros(len(vertices), bool)
    mark[front.ravel()] = True
    used = np.flatnonzero(mark)
    # Segment of each used vertex (8-connected segments never share one)
    vseg = np.zeros(len(vertices), np.int64)
    segs = np.broadcast_to(cell_seg[..., None], sel.shape)[sel]
    vseg[front] = segs[:, None]
    p = vertices[used]
    o, d = camera.ndc_rays(camera.project(p))
    # Silhouette depth on each vertex's ray: where it meets the segment's
    # silhouette plane; the deepest silhouette pixel where the ray runs
    # (nearly) inside that plane or no plane was fitted
    pl = planes[vseg[used]]
    with np.errstate(invalid="ignore", divide="ignore"):
        nd = (pl[:, :3] * d).sum(1)
        ts = (pl[:, 3] - (pl[:, :3] * o).sum(1)) / nd
        zsil = o[:, 2] + ts * d[:, 2]
    fallback = zs[vseg[used]]
    bad = ~np.isfinite(zsil) | (np.abs(nd) < 1e-3)
    zsil = np.where(bad, fallback, zsil)
    # Pinhole: the mirror point on each ray is the mirror centre's
    # projection on it (_twins)
    cen = bk.centres[vseg[used]]
    at_centre = np.isfinite(cen).all(1)
    zmid = o[:, 2] + ((cen - o) * d).sum(1) * d[:, 2]
    zsil = np.where(at_centre, zmid, zsil)
    zb = 2.0 * zsil - p[:, 2]
    # Facet segments: where each vertex's ray leaves its segment's slabs
    vs = vseg[used]
    for k, (normals, centre, lo, hi) in bk.slabs.items():
        on = vs == k
        if on.any():
            zb[on] = _slab_depth(p[on], d[on], normals, centre, lo, hi)
    if zback is not None:
        # Where the file gives the back depth, it replaces every guess: the
        # deepest known back of the pixels around the vertex in its segment
        known = _vertex_zback(p, vs, zback, pixel_seg, camera)
        zb = np.where(np.isfinite(known), known, zb)
    zb = np.clip(zb, p[:, 2], np.maximum(bk.zlim[vs], p[:, 2]))
    # Move each vertex along its own pixel ray to the mirrored planar depth
    with np.errstate(invalid="ignore", divide="ignore"):
        q = p + d * ((zb - p[:, 2]) / d[:, 2])[:, None]
    bad = ~np.isfinite(q).all(1)
    q[bad] = p[bad]
    # A vertex the mirror leaves in place (on the silhouette) is its own twin:
    # front and back then share it and the closed mesh has no slit
    # (moves within rounding of the plane fit are no move: a flat object)
    moved = zb - p[:, 2] > BACK_MOVE_REL * np.abs(p).max(1)
    twin_id = np.full(len(vertices), -1, np.int64)
    twin_id[used] = used
    twin_id[used[moved]] = len(vertices) + np.arange(int(moved.sum()))
    q = q[moved]
    back = twin_id[front][:, ::-1]
    # A back face on unmoved vertices only is its front face reversed: it
    # blocks nothing the front does not, and would double the BVH's work
    back = back[(back != front[:, ::-1]).any(1)]
    # Stitch: quad between each boundary edge (a, b) and its twin (a', b')
    e = _boundary_edges(tri, sel)
    a, b = e[:, 0], e[:, 1]
    at, bt = twin_id[a], twin_id[b]
    stitch = np.concatenate([np.stack([b, a, at], 1), np.stack([b, at, bt], 1)])
    faces = np.ascontiguousarray(np.concatenate([back, stitch]))
    allv = np.concatenate([vertices, q])
    # Drop stitches that collapsed (front and back meet at the silhouette)
    from ._surface_kernels import nondegenerate

    good = np.empty(len(faces), bool)
    nondegenerate(allv, faces, DEGENERATE_AREA_REL, good)
    return allv, faces[good]


# ---------------------------------------------------------------------------


def reconstruct(
    depth,
    camera,
    *,
    extrapolate: bool = False,
    mask=None,
    labels=None,
    back: Literal["none", "mirror", "slab", "auto"] = "none",
    hidden: Literal["none", "extend"] = "none",
    seen=None,
    zback=None,
    thickness: float | None = None,
) -> Mesh:
    """Triangulate the visible surface of a depth image (thesis section 4.1).

    Parameters
    ----------
    depth : array_like of shape (M, N)
        Depth in `camera`'s convention; +inf or NaN = no depth (null).
    camera : Camera
        The image's camera (:class:`reshadow.camera.Camera`); its
        ``sampling`` picks centre- or corner-sampled reconstruction.
    extrapolate : bool, optional
        Put null corners of a cell on their own ray at the depth of the
        cell's middle vertex instead of dropping the triangles that use them
        (thesis fig. 4.7). Only corner-sampled images have null corners.
    mask : ndarray of bool, shape (M, N), optional
        Reconstruct only these pixels (the others count as null).
    labels : ndarray of int, shape (M, N), optional
        Region labels: no triangle crosses a label boundary and corners are
        averaged over same-label pixels only.
    back : {'none', 'mirror', 'slab', 'auto'}, optional
        Close each connected segment (8-connected, within one label) with a
        back surface stitched to the front along its silhouette (module
        docstring): 'mirror' mirrors the front about the segment's
        silhouette plane; 'slab' moves it to where each pixel ray leaves the
        slabs of the segment's planar facets; 'auto' takes 'slab' for
        planar-faceted segments and 'mirror' for curved ones. Segments with
        more than ``MIRROR_BORDER_FRACTION`` of their boundary on the image
        border (a background such as a ground plane filling the frame) get
        none. 'none' (default) is the thesis' front surface only.
    hidden : {'none', 'extend'}, optional
        'extend': also reconstruct, as extra faces, each region continued
        behind the nearer regions that hide part of it
        (:func:`reshadow.hidden.complete_hidden` on `labels`): the region's
        visible pixels plus its hidden continuation are triangulated (with
        the same `back`) into a separate mesh appended to the visible one.
        The continuation always lies behind its occluder; it duplicates the
        region's visible faces, which costs triangles but lets the back
        completion see the whole region. Without `labels` nothing is added:
        one surface hides no part of itself (the regions come from a
        segmentation, e.g. :func:`segmentation.segment_depth` of `depth`).
        'none' (default): visible surface only.
    seen : ndarray of bool, shape (M, N), optional
        The pixels that the image itself shows, when `depth` also holds
        completed (hidden) surface: the depth that 'auto' gives a flat
        facet is measured on the seen pixels only (a continuation guessed
        behind an occluder says nothing about an object's width). None:
        every pixel is seen.
    zback : array_like of shape (M, N), optional
        The contract's ``Zback``: depth (in `depth`'s convention) where each
        pixel's ray leaves the surface it entered; +inf, NaN or not beyond
        `depth`: unknown. Where known it places the back surface of any
        `back` completion but 'none'.
    thickness : float, optional
        The contract's ``reshadow:thickness`` (scene units): the depth a
        segment that is one flat facet gets behind it under 'slab' and
        'auto' (without it such a facet is a card: no thickness).

    Returns
    -------
    mesh : Mesh
        Vertices (float64, camera space) and faces (int32), four faces per
        reconstructed cell at most, no degenerate faces, no unused vertices.

    Raises
    ------
    ValueError
        If `depth` does not match the camera, or `mask`/`labels` do not match
        `depth`.

    Examples
    --------
    >>> import numpy as np
    >>> from reshadow.camera import Camera
    >>> cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=3, height=2)
    >>> len(reconstruct(np.full((2, 3), 5.0), cam).faces)
    24
    """
    back = validate_method(back, BACKS, "back")
    hidden = validate_method(hidden, HIDDEN, "hidden")
    z = check_depth(depth)
    if z.shape != camera.shape:
        raise ValueError(
            f"`depth` has shape {z.shape}, expected {camera.shape} for the camera"
        )
    mask = _check_grid(mask, z.shape, "mask", "bool")
    labels = _check_grid(labels, z.shape, "labels", "int")
    seen = _check_grid(seen, z.shape, "seen", "bool")
    # World coordinate retrieval (thesis 4.1.1), in camera space
    points = camera.points(z.astype(np.float64))
    valid = np.isfinite(z) & np.isfinite(points).all(-1)
    if mask is not None:
        valid &= mask
    # Surface construction (4.1.2): corner/middle vertices per cell
    if camera.sampling == "center":
        vertices, cid, mid, ok = _centre_grid(
            points, valid, labels, camera, extrapolate, z
        )
        layers = [(cid, mid, ok)]
        cell_valid = valid
    else:
        if min(z.shape) < 2:
            return Mesh.empty()
        vertices, cids, mids, oks = _corner_grid(
            points, valid, labels, camera, extrapolate
        )
        layers = list(zip(cids, mids, oks, strict=True))
        cell_valid = None
    keeps = [_faces(vertices, cid, mid, ok) for cid, mid, ok in layers]
    faces = np.concatenate(
        [_gather(c, m, k) for (c, m, _), k in zip(layers, keeps, strict=True)]
    )
    zb_planar = None
    if zback is not None and back != "none":
        zb_planar = planar_zback(zback, z, camera)
    if back != "none" and len(faces):
        seg = segments(valid, labels)
        bk = _twins(points, valid, seg, back, camera, seen, thickness, zb_planar)
        if bk is not None:
            vertices, faces, layers = _compact_grid(vertices, faces, layers)
            extra = []
            for (cid, mid, _), keep in zip(layers, keeps, strict=True):
                tri = _tri(cid, mid)
                if cell_valid is not None:
                    cell_seg = seg
                else:
                    # A cell's valid corners are 8-adjacent: one segment
                    cs = np.stack(
                        [
                            seg[dr : dr + tri.shape[0], dc : dc + tri.shape[1]]
                            for dr, dc in _CORNERS
                        ],
                        -1,
                    )
                    cell_seg = cs.max(-1)
                vertices, f = _complete_back(
                    vertices, tri, keep, cell_seg, bk, camera, zb_planar, seg
                )
                extra.append(f)
            faces = np.concatenate([faces] + extra)
    vertices, faces = _compact(vertices, faces)
    count("triangles", len(faces))
    mesh = Mesh(vertices, faces)
    if hidden == "extend":
        extra = _hidden_meshes(z, camera, mask, labels, extrapolate, back, thickness)
        if extra:
            mesh = Mesh.concatenate([mesh, *extra])
    return mesh


def planar_zback(zback, z, camera) -> np.ndarray:
    """Camera-space z of the known back depths (NaN where unknown)."""
    zb = np.asarray(zback, np.float64)
    if zb.shape != z.shape:
        raise ValueError(f"`zback` has shape {zb.shape}, expected {z.shape}")
    with np.errstate(invalid="ignore"):
        known = np.isfinite(zb) & (zb > z)
    if camera.depth == "planar":
        return np.where(known, zb, np.nan)
    return np.where(known, camera.points(np.where(known, zb, np.inf))[..., 2], np.nan)


def _hidden_meshes(z, camera, mask, labels, extrapolate, back, thickness) -> list:
    """Meshes of the regions continued behind their occluders (see reconstruct)."""
    from .hidden import complete_hidden

    if labels is None:
        return []  # one region: nothing hides a part of it
    zz = z if mask is None else np.where(mask, z, np.inf)
    labels = np.where(np.isfinite(zz), labels, 0)
    hz, hl = complete_hidden(zz, labels)
    ids = np.unique(hl[hl > 0])
    # Greedy layers of regions whose visible + hidden pixels do not overlap:
    # one reconstruction per layer
    meshes = []
    todo = [int(i) for i in ids]
    while todo:
        taken = np.zeros(z.shape, bool)
        dz = np.full(z.shape, np.inf, np.float32)
        dl = np.zeros(z.shape, np.int64)
        rest = []
        for i in todo:
            vis = labels == i
            hid = hl == i
            foot = vis | hid
            if (foot & taken).any():
                rest.append(i)
                continue
            taken |= foot
            dz[vis] = zz[vis]
            dz[hid] = hz[hid]
            dl[foot] = i
        # Reconstructed in the footprint's bounding box (2 pixels of margin,
        # so that only the image's own border counts as border for `back`):
        # a full-frame reconstruction costs as much for a few regions as for
        # the whole image
        rows, cols = np.nonzero(taken)
        r0, r1 = max(rows.min() - 2, 0), min(rows.max() + 3, z.shape[0])
        c0, c1 = max(cols.min() - 2, 0), min(cols.max() + 3, z.shape[1])
        seen = np.isfinite(zz) & (labels == dl)
        meshes.append(
            reconstruct(
                dz[r0:r1, c0:c1],
                _crop_camera(camera, r0, r1, c0, c1),
                extrapolate=extrapolate,
                labels=dl[r0:r1, c0:c1],
                back=back,
                seen=seen[r0:r1, c0:c1],
                thickness=thickness,
            )
        )
        todo = rest
    return meshes


def _crop_camera(camera, r0: int, r1: int, c0: int, c1: int):
    """The camera of the window rows [r0, r1), columns [c0, c1) of its image."""
    from dataclasses import replace

    h, w = r1 - r0, c1 - c0
    # NDC of the window: u' = (u W - c0) / w (row-vector homogeneous form)
    a = np.eye(4)
    a[0, 0], a[3, 0] = camera.width / w, -c0 / w
    a[1, 1], a[3, 1] = camera.height / h, -r0 / h
    return replace(camera, world_to_ndc=camera.world_to_ndc @ a, width=w, height=h)
