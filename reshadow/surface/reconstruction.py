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
  it for shadow-volume culling (:func:`reshadow.jobs.caster_bounds`), and
  segments that are background seen through the frame
  (``MIRROR_BORDER_FRACTION``) get none.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from .._constants import DEGENERATE_AREA_REL, FLAT_FACET_COS
from .._instrument import count
from .._validation import check_depth, validate_method
from ._kernels import centre_front, finite_rows
from .back import _complete_back, _twins
from .front import (
    _CORNERS,
    _centre_grid,
    _check_grid,
    _compact,
    _compact_grid,
    _corner_grid,
    _faces,
    _gather,
    segments,
)
from .mesh import Mesh

__all__ = ["reconstruct", "planar_zback", "back_limit", "BACKS", "HIDDEN"]


#: Back-surface completions of :func:`reconstruct`.
BACKS = ("none", "mirror", "slab", "auto")
#: Hidden-surface completions of :func:`reconstruct`.
HIDDEN = ("none", "extend")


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
    points=None,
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
        (:func:`reshadow.surface.hidden.complete_hidden` on `labels`): the region's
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
    points : ndarray of float64, shape (M, N, 3), optional
        ``camera.points(depth)`` where it is made already (it is only read);
        None: made here.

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
    if points is None:
        points = camera.points(z.astype(np.float64))
    elif np.shape(points) != (*z.shape, 3):
        raise ValueError(
            f"`points` has shape {np.shape(points)}, expected {(*z.shape, 3)}"
        )
    valid = np.isfinite(z) & finite_rows(points)
    if mask is not None:
        valid &= mask
    if zback is not None and np.shape(zback) != z.shape:
        raise ValueError(f"`zback` has shape {np.shape(zback)}, expected {z.shape}")
    window = _window(valid) if camera.sampling == "center" else None
    if window is not None:
        # An object filling part of the frame costs its own pixels only: the
        # same surface from the window round it, 2 pixels wider (so that
        # only the image's own border counts as border for `back`), in the
        # window's camera (the same camera space)
        r0, r1, c0, c1 = window
        win = np.s_[r0:r1, c0:c1]
        z, points, valid = z[win], points[win], valid[win]
        mask, labels, seen, zback = (
            None if a is None else np.asarray(a)[win]
            for a in (mask, labels, seen, zback)
        )
        camera = _crop_camera(camera, r0, r1, c0, c1)
    zb_planar = None
    if zback is not None and back != "none":
        zb_planar = planar_zback(zback, z, camera)
    if camera.sampling != "center" and min(z.shape) < 2:
        return Mesh.empty()  # a corner-sampled grid of one row has no cell
    # Which segments get a back, decided before the front is built: the
    # front's vertex-id grids are made only for a back to follow
    seg = bk = None
    if back != "none" and valid.any():
        seg = segments(valid, labels)
        bk = _twins(points, valid, seg, back, camera, seen, thickness, zb_planar)
    # Surface construction (4.1.2): corner/middle vertices per cell
    compacted = False
    if camera.sampling == "center" and not extrapolate:
        # One pass per pixel, every vertex in use (the same mesh as the
        # grid below after compaction)
        vertices, faces, cid, mid, keep = centre_front(
            points, valid, labels, DEGENERATE_AREA_REL, grids=bk is not None
        )
        layers, keeps, cell_valid, compacted = [(cid, mid, valid)], [keep], valid, True
    elif camera.sampling == "center":
        vertices, cid, mid, ok = _centre_grid(
            points, valid, labels, camera, extrapolate, z
        )
        layers = [(cid, mid, ok)]
        cell_valid = valid
    else:
        vertices, cids, mids, oks = _corner_grid(
            points, valid, labels, camera, extrapolate
        )
        layers = list(zip(cids, mids, oks, strict=True))
        cell_valid = None
    if not compacted:
        keeps = [_faces(vertices, cid, mid, ok) for cid, mid, ok in layers]
        faces = np.concatenate(
            [_gather(c, m, k) for (c, m, _), k in zip(layers, keeps, strict=True)]
        )
    if bk is not None and len(faces):
        if not compacted:
            vertices, faces, layers = _compact_grid(vertices, faces, layers)
        extra = []
        for (cid, mid, _), keep in zip(layers, keeps, strict=True):
            if cell_valid is not None:
                cell_seg = seg
            else:
                # A cell's valid corners are 8-adjacent: one segment
                hc, wc = mid.shape
                cs = np.stack(
                    [seg[dr : dr + hc, dc : dc + wc] for dr, dc in _CORNERS],
                    -1,
                )
                cell_seg = cs.max(-1)
            vertices, f = _complete_back(
                vertices, cid, mid, keep, cell_seg, bk, camera, zb_planar, seg
            )
            extra.append(f)
        faces = np.concatenate([faces] + extra)
        compacted = False  # a twin may have lost its faces as degenerate
    if not compacted:
        vertices, faces = _compact(vertices, faces)
    count("triangles", len(faces))
    mesh = Mesh(vertices, faces)
    if hidden == "extend":
        extra = _hidden_meshes(z, camera, mask, labels, extrapolate, back, thickness)
        if extra:
            mesh = Mesh.concatenate([mesh, *extra])
    return mesh


def back_limit(zmin: float, zmax: float, *, thickness=None, zback=None) -> float:
    """Planar depth that no back vertex of a reconstruction passes.

    A segment's back stops at ``2 (zmax + shift) - zmin`` of its own points,
    the shift at most its depth range (the pinhole's outline correction):
    within ``4 zmax - 3 zmin`` of the image's; a flat facet given a
    thickness t at ``zmax + t / FLAT_FACET_COS``; a back the file gives
    (the planar ``Zback``, NaN where unknown) as deep as it says. `zmin`,
    `zmax`: the planar depth range of the reconstructed points.
    """
    deep = 4.0 * zmax - 3.0 * zmin
    if thickness:
        deep = max(deep, zmax + thickness / FLAT_FACET_COS)
    if zback is not None:
        zb = np.asarray(zback, np.float64)
        if np.isfinite(zb).any():
            deep = max(deep, float(np.nanmax(zb)))
    return deep


def _window(valid) -> tuple[int, int, int, int] | None:
    """Rows [r0, r1) and columns [c0, c1) round the valid pixels, 2 pixels
    wider within the image; None when that is the whole image or empty."""
    rows = np.flatnonzero(valid.any(1))
    if len(rows) == 0:
        return None
    cols = np.flatnonzero(valid.any(0))
    h, w = valid.shape
    r0, r1 = max(int(rows[0]) - 2, 0), min(int(rows[-1]) + 3, h)
    c0, c1 = max(int(cols[0]) - 2, 0), min(int(cols[-1]) + 3, w)
    if (r0, r1, c0, c1) == (0, h, 0, w):
        return None
    return r0, r1, c0, c1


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
