"""Back completion: closing each segment of the front surface behind it.

The completions 'mirror', 'slab' and 'auto' of
:func:`reshadow.surface.reconstruct` (described in
:mod:`reshadow.surface.reconstruction`): twin vertices moved back along
their pixel rays, stitched to the front along the silhouette.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from .._constants import (
    BACK_MOVE_REL,
    DEGENERATE_AREA_REL,
    FACET_ANGLE_DEG,
    FACET_COVERAGE,
    FACET_MAX,
    FACET_MIN_SHARE,
    FLAT_FACET_COS,
    MIRROR_BORDER_FRACTION,
)
from ..arrays import masked_rows

log = logging.getLogger(__name__)
_NONE, _MIRROR, _SLAB = 0, 1, 2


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


def interior(seg: np.ndarray) -> np.ndarray:
    """(M, N) bool: the pixels whose four neighbours are in their own
    segment of `seg` (off the image: in none), the interior whose normals
    give a segment's facets (:func:`_twins`)."""
    h, w = seg.shape
    pad = np.pad(seg, 1, constant_values=0)
    inner = np.ones(seg.shape, bool)
    for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0)):
        inner &= pad[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w] == seg
    return inner


def _twins(depth_pts, valid, seg, back, camera, seen=None, thickness=None,
           zback=None):  # fmt: skip
    """Which segments get a back surface, and how (a :class:`_Back`).

    `thickness` (scene units) is the depth a lone flat facet gets behind its
    plane; `zback` (M, N) planar depth where each pixel's ray leaves its
    surface (NaN: unknown) lifts a segment's depth limit to what it says.
    """
    nseg = int(seg.max())
    if nseg == 0:
        return None
    # Boundary pixels: a 4-neighbour outside the segment (or off the image)
    inner = interior(seg)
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
    pts = masked_rows(depth_pts, sil)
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
            # the segment's depth range, the bound reshadow.jobs.plan assumes
            a2 = 2.0 * float(sv[1]) ** 2 / len(q)
            shift = min(a2 / offset, float(zmax[k] - zmin[k]))
            centres[k] = c + n * (offset - float(c @ n) + shift)
            zshift[k] = shift
    # Depth limit of each back: 2 (zmax + shift) - zmin of the segment's
    # points, at most 4 zmax - 3 zmin (the bound that shadow-volume culling,
    # reshadow.jobs.plan, relies on)
    zlim = 2.0 * (zmax + zshift) - zmin
    if zback is not None:
        # The file says how deep its surfaces are: no guess limits that
        known = valid & np.isfinite(zback)
        np.maximum.at(zlim, seg[known], zback[known])
    # Completion of each segment: mirror, or slabs of its planar facets
    mode = np.where(twin, _MIRROR, _NONE)
    slabs: dict = {}
    if back in ("slab", "auto"):
        from ._kernels import finite_rows, grid_normals_valid

        # The valid pixels' normals, the others counting as no point
        nv = np.empty((len(zall), 3))
        grid_normals_valid(depth_pts, valid, nv)
        # Facet normals from interior pixels only: a boundary pixel's
        # difference may reach into another segment
        usable = inner[valid] & finite_rows(nv)
        pv = masked_rows(depth_pts, valid)
        sv = np.ones(len(pv), bool) if seen is None else seen[valid]
        order = np.argsort(sall, kind="stable")
        bounds = np.searchsorted(sall[order], np.arange(nseg + 2))
        for k in np.flatnonzero(twin):
            ix = order[bounds[k] : bounds[k + 1]]
            # np.take: the rows fancy indexing gives, by its faster path
            fit = _slab_fit(np.take(pv, ix, axis=0),
                            np.take(nv, ix, axis=0)[usable[ix]])  # fmt: skip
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
    from ._kernels import masked_mean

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
            m = masked_mean(rest, near)  # rest[near].mean(0), bit for bit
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
    # Each facet's row contiguous for its min and max: numpy reduces the
    # first axis of an (n, K) array a row at a time, ten times slower
    s = np.ascontiguousarray(((q - centre) @ normals.T).T)
    return normals, coverage, centre, s.min(1), s.max(1)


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


def _complete_back(vertices, cid, mid, keep, cell_seg, bk, camera, zback=None,
                   pixel_seg=None):  # fmt: skip
    """Append back faces and silhouette stitches for the twin segments.

    `cid` (h, w, 4), `mid` (h, w): the cells' corner and middle vertex ids;
    `keep` (h, w, 4): their kept triangles (corners k, k + 1, middle).
    """
    from ._kernels import back_faces, back_rays, boundary_edges, gather_faces

    sel = keep & bk.twin[cell_seg][..., None]
    if not sel.any():
        return vertices, np.zeros((0, 3), np.int64)
    front = gather_faces(cid, mid, sel)
    # Each face's segment: sel's flat index over (h, w, 4) is four times its
    # cell's plus k (the order of boolean indexing, without a broadcast)
    fseg = cell_seg.ravel()[np.flatnonzero(sel) >> 2]
    # Each used vertex's segment (8-connected segments never share one), its
    # pixel ray and the mirror's depth on it: the silhouette plane's, the
    # mirror centre's projection on the ray for pinholes (_twins)
    used, vs, d, zb = back_rays(vertices, front, fseg, bk, camera)
    # Facet segments: where each vertex's ray leaves its segment's slabs.
    # The used vertices' rows by np.take (the rows of the same array as
    # indexing gives, without its slower general path)
    p = None
    for k, (normals, centre, lo, hi) in bk.slabs.items():
        on = vs == k
        if on.any():
            p = np.take(vertices, used, axis=0) if p is None else p
            zb[on] = _slab_depth(p[on], d[on], normals, centre, lo, hi)
    if zback is not None:
        # Where the file gives the back depth, it replaces every guess: the
        # deepest known back of the pixels around the vertex in its segment
        p = np.take(vertices, used, axis=0) if p is None else p
        known = _vertex_zback(p, vs, zback, pixel_seg, camera)
        zb = np.where(np.isfinite(known), known, zb)
    # Each vertex moves along its own pixel ray to its depth, within its
    # segment's limit; the back faces and the stitches of the silhouette
    # (the quads between each boundary edge and its twin), degenerate ones
    # dropped (front and back meet at the silhouette)
    twins, faces = back_faces(
        vertices, used, d, zb, bk.zlim[vs], front, boundary_edges(cid, mid, sel),
        BACK_MOVE_REL, DEGENERATE_AREA_REL,
    )  # fmt: skip
    return np.concatenate([vertices, twins]), faces
