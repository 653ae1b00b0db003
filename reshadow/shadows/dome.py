"""A dome light's occlusion: the part of the sky the other layer hides.

A dome (``../shared/CONTRACT.md``, "Lights": radiance I from every
direction) gives an unoccluded surface ``pi I``, and an occluded one ``pi I``
times its cosine-weighted visible fraction of the hemisphere
(:mod:`reshadow.shadows.radiometry`). A receiver rendered alone already
shows the sky its own geometry hides; compositing adds what the other layer
hides. From each receiver pixel, `samples` cosine-weighted directions
(:func:`reshadow.shadows.radiometry.hemisphere_directions`) are cast,
unbounded, against the other layer's caster and against the receiver's own
reconstruction (the same :class:`~reshadow.shadows.caster.ShadowCaster` and
ray offsets as the lights' shadow rays):

* ``V_own``: the fraction of the rays the own geometry does not block (the
  sky the receiver saw when it was rendered);
* ``blocked``: the fraction blocked by the other caster and not by the own
  geometry, divided by ``V_own`` (0 where ``V_own`` is 0): the part of the
  sky the pixel saw that the composite takes away.

The dome then darkens like any light: by its share of the pixel's
irradiance (:mod:`reshadow.shadows.shares`) times ``blocked``. A texture
(``texture``) is not looked up: the sky counts as uniform.
"""

from __future__ import annotations

import numpy as np

from .._constants import RAY_OFFSET_ABS, RAY_OFFSET_REL
from .._instrument import count
from ..arrays import abs_max_rows, pixel_values
from ..surface._kernels import finite_rows

__all__ = ["dome_occlusion", "sparse_dome_occlusion", "sky_step"]

#: Neighbouring sky samples (blocked fraction and own visibility) that
#: differ by more than this are not interpolated: the pixels between cast
#: their own rays. With 16 directions a pixel the fractions move in steps of
#: 1/16, and each pixel's pattern is turned at random: neighbours on one
#: smooth surface differ by a few steps; an object's outline seen against
#: the sky differs by far more.
SKY_SPREAD = 0.25

#: Pixels of an image's longer side per step of its sparse sky, and the
#: steps allowed (:func:`sky_step`)
SKY_STEP_PIXELS = 240
SKY_STEPS = (4, 8)


def sky_step(shape) -> int:
    """The sky's sampling step for an image of `shape` (rows, columns): one
    step per :data:`SKY_STEP_PIXELS` of its longer side, within
    :data:`SKY_STEPS`.

    The samples' mix averages the noise of each pixel's few directions, and
    the occlusion and depth edges between are cast anyway: a step too fine
    keeps the noise, one too coarse misses small occlusions between
    samples. The steps were chosen by the PSNR of dome scenes at several
    sizes against their full renders (README, "Shadows of the right
    amount").
    """
    n = round(max(int(shape[0]), int(shape[1])) / SKY_STEP_PIXELS)
    return int(min(max(n, SKY_STEPS[0]), SKY_STEPS[1]))


#: Receiver points per batch of directions: bounds the temporaries (the
#: directions of a batch, ``samples`` x 3 float64 per point, ~100 MB).
CHUNK_RAYS = 1 << 22

#: Tiles a side of the grid the sky's points are cast in the order of
#: (:func:`coherent_order`): a few pixels a tile at 1080p, the keys 16 bits.
ORDER_TILES = 256

#: Rays per query of a batch (tiles of points, all their directions): the
#: query's own copies of them stay a few MB, and each query is long enough
#: that the per-batch gathers and the kernel's start cost little beside it
#: (timings in the README).
SKY_BATCH_RAYS = 1 << 18


def dome_occlusion(points, normals, caster, own, *, samples: int, offset=None,
                   needed=None, density: int = 1):  # fmt: skip
    """Blocked fraction of a dome and the sky the receiver saw, per point.

    Parameters
    ----------
    points : ndarray of shape (M, N, 3)
        Receiver points in camera space; NaN where there is no depth.
    normals : ndarray of shape (M, N, 3)
        Their unit normals (:func:`reshadow.shadows.caster.grid_normals`);
        NaN where unknown: such a point counts as seeing the whole sky,
        none of it blocked.
    caster : ShadowCaster
        The other layer's reconstruction.
    own : ShadowCaster or None
        The receiver's own reconstruction; None: nothing of its own hides
        its sky.
    samples : int
        Directions per point (the ``samples`` knob).
    offset : float or ndarray of shape (M, N), optional
        Ray start offset along the normal where larger than the usual one
        (``RAY_OFFSET_REL * |p| + RAY_OFFSET_ABS``), as the shadow rays take
        it (a quantization step off quantized depth).
    needed : ndarray of bool, shape (M, N), optional
        Where ``V_own`` is wanted even if the caster hides none of the sky
        (pixels another light's shadow darkens: their shares count the
        sky). Elsewhere the own rays are cast only where the caster hides
        some of the sky, and ``V_own`` reads 1 where they are not. None:
        everywhere.
    density : int, optional
        n > 1 (a grid of `points` only): cast from every n-th pixel of each
        row and column; a pixel between takes the bilinear mix of the
        samples around it where they lie on its surface and agree within
        :data:`SKY_SPREAD`, else that of a finer lattice's, else its own
        rays (:mod:`reshadow.shadows.sparse`: the sky's occlusion changes
        slowly across a surface; its edges are cast exactly).

    Returns
    -------
    blocked : ndarray of float32, shape (M, N)
        0 .. 1; NaN where `points` is NaN.
    visible : ndarray of float32, shape (M, N)
        ``V_own``, 0 .. 1; NaN where `points` is NaN.

    Examples
    --------
    >>> import numpy as np
    >>> from reshadow.surface import Mesh
    >>> from reshadow.shadows.caster import ShadowCaster
    >>> p = np.zeros((1, 1, 3)); n = np.array([[[0.0, 0.0, -1.0]]])
    >>> b, v = dome_occlusion(p, n, ShadowCaster(Mesh.empty()), None, samples=4)
    >>> float(b[0, 0]), float(v[0, 0])
    (0.0, 1.0)
    """
    from .radiometry import hemisphere_directions

    if int(density) != density or density < 1:
        raise ValueError(f"`density` must be an integer >= 1, got {density}")
    pts = np.asarray(points, np.float64)
    if density > 1 and pts.ndim == 3:
        return _sparse(pts, normals, caster, own, samples=samples, offset=offset,
                       needed=needed, step=int(density))  # fmt: skip
    shape = pts.shape[:-1]
    flat = pts.reshape(-1, 3)
    nrm = np.asarray(normals, np.float64).reshape(-1, 3)
    if nrm.shape != flat.shape:
        raise ValueError(
            f"`normals` must have shape {pts.shape}, got {np.asarray(normals).shape}"
        )
    if int(samples) != samples or samples < 1:
        raise ValueError(f"`samples` must be an integer >= 1, got {samples}")
    k = int(samples)
    off = None
    if offset is not None:
        off = np.broadcast_to(np.asarray(offset, np.float64), shape).reshape(-1)
    # All three coordinates finite, row by row (compiled: numpy's reduction
    # over a last axis of three takes a loop a row)
    good = finite_rows(flat)
    rays = good & finite_rows(nrm)
    blocked = np.zeros(len(flat))
    visible = np.ones(len(flat))
    caster = None if caster is None or caster.is_empty else caster
    own = None if own is None or own.is_empty else own
    # A point whose tangent plane has the caster's whole box below it sends
    # it no ray: every direction is above the plane
    toward = (
        rays & ~_below_plane(flat, nrm, caster) if caster is not None else rays & False
    )
    want = rays if needed is None else rays & np.asarray(needed, bool).reshape(-1)
    if own is None:
        want = want & False  # nothing of its own hides its sky: V_own = 1
    idx = np.flatnonzero(toward | want)
    step = max(1, CHUNK_RAYS // k)
    for c0 in range(0, len(idx), step):
        sel = idx[c0 : c0 + step]
        # A pattern of its own per batch (the seed): batches do not repeat
        # each other's rotations
        dirs = hemisphere_directions(nrm[sel], k, seed=c0 // step)
        blocked[sel], visible[sel] = _cast(
            flat[sel], nrm[sel], dirs, caster, own,
            None if off is None else off[sel], toward[sel], want[sel],
        )  # fmt: skip
    blocked[~good] = np.nan
    visible[~good] = np.nan
    return (blocked.reshape(shape).astype(np.float32),
            visible.reshape(shape).astype(np.float32))  # fmt: skip


def _sparse(pts, normals, caster, own, *, samples, offset, needed, step):
    """:func:`dome_occlusion` of a grid of points from every `step`-th
    pixel (:func:`sparse_dome_occlusion`)."""
    nrm = np.asarray(normals, np.float64)

    def at(rows, cols):
        return pixel_values(pts, rows, cols), pixel_values(nrm, rows, cols)

    # camera-space z: one surface's is smooth, a depth edge's jumps
    return sparse_dome_occlusion(
        pts[..., 2], at, caster, own, samples=samples, offset=offset,
        needed=needed, step=step,
    )  # fmt: skip


def sparse_dome_occlusion(depth, frame_at, caster, own, *, samples: int,
                          offset=None, needed=None, step: int):  # fmt: skip
    """:func:`dome_occlusion` from every `step`-th pixel, refined where the
    samples disagree (:func:`reshadow.shadows.sparse.refine`).

    Parameters
    ----------
    depth : ndarray of shape (M, N)
        The receivers' depth (smooth over a surface, jumping at its edges);
        not finite: no receiver.
    frame_at : callable
        ``frame_at(rows, cols)`` -> the points and normals (K, 3) of the
        pixels (rows, cols), as :func:`dome_occlusion` takes them: only
        those the sparse sky reads are made.
    caster, own, samples, offset, needed
        As :func:`dome_occlusion`.
    step : int
        The lattice's step, > 1.

    Returns
    -------
    blocked, visible : ndarray of float32, shape (M, N)
        As :func:`dome_occlusion`.
    """
    from .._constants import RECEIVER_DEPTH_REL
    from .sparse import refine

    h, w = depth.shape
    off = None if offset is None else np.broadcast_to(
        np.asarray(offset, np.float64), (h, w))  # fmt: skip
    want = None if needed is None else np.asarray(needed, bool)

    def at(rows, cols):
        pts, nrm = frame_at(rows, cols)
        return np.stack(dome_occlusion(
            pts, nrm, caster, own, samples=samples,
            offset=None if off is None else off[rows, cols],
            needed=None if want is None else want[rows, cols],
        ))  # fmt: skip

    also = None
    if want is not None:
        wanted = want & np.isfinite(depth)

        def also(ys, xs, s):
            # A sample that was not needed reads V_own = 1 without casting:
            # a needed pixel that would take its mix from such a sample
            # does not (the four samples of its cell, as the upsampling
            # picks them); one among needed samples takes their mix like
            # any other
            return wanted & ~_cells_all(want, ys, xs, s)

    out = refine(depth, step, at, layers=2, spread=SKY_SPREAD,
                 depth_rel=RECEIVER_DEPTH_REL, also=also)  # fmt: skip
    return out[0], out[1]


def _cells_all(mask, ys, xs, step) -> np.ndarray:
    """(M, N) bool: each pixel's four surrounding samples (rows `ys`,
    columns `xs`, every `step`-th) all hold `mask`."""

    def corners(n, samples):
        i = np.arange(n)
        if len(samples) < 2:
            z = np.zeros(n, np.int64)
            return z, z
        k0 = np.minimum(i // step, len(samples) - 2)
        return k0, k0 + 1

    at = mask[np.ix_(ys, xs)]
    r0, r1 = corners(mask.shape[0], ys)
    c0, c1 = corners(mask.shape[1], xs)
    if len(ys) < 2 or len(xs) < 2:
        return (at[np.ix_(r0, c0)] & at[np.ix_(r0, c1)] & at[np.ix_(r1, c0)]
                & at[np.ix_(r1, c1)])  # fmt: skip
    # Each cell's four samples once on the coarse grid, then each cell
    # repeated over its pixels (r1 = r0 + 1, c1 = c0 + 1 here; r0 and c0
    # run up by one a cell, so two contiguous repeats make the gather
    # cell[np.ix_(r0, c0)])
    cell = at[:-1, :-1] & at[:-1, 1:] & at[1:, :-1] & at[1:, 1:]
    rows = np.bincount(r0, minlength=cell.shape[0])
    cols = np.bincount(c0, minlength=cell.shape[1])
    return np.repeat(np.repeat(cell, rows, axis=0), cols, axis=1)


def _below_plane(p, nrm, caster) -> np.ndarray:
    """True where the caster's bounding box lies wholly below each point's
    tangent plane (p, nrm: (n, 3)); False where the normal is unknown. A
    caster that turned out to have no surface (a deferred one: its box is
    known once built) is below every plane."""
    box = caster.bounds
    if box is None:
        return np.ones(len(p), bool)
    lo, hi = box
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    # The box's farthest reach along n: n . centre + |n| . half
    with np.errstate(invalid="ignore"):
        reach = nrm @ centre + np.abs(nrm) @ half - np.einsum("ij,ij->i", nrm, p)
        return reach < -(RAY_OFFSET_REL * abs_max_rows(p) + RAY_OFFSET_ABS)


def _cast(p, nrm, dirs, caster, own, off, toward, want):
    """(blocked, V_own) of points p (n, 3) from directions dirs (k, n, 3):
    the caster's rays where `toward`, the own rays where `want` or where a
    caster's ray hit."""
    k, n = dirs.shape[:2]
    theirs = np.zeros((k, n), bool)
    mine = np.zeros((k, n), bool)
    if caster is not None and toward.any():
        theirs[:, toward] = _hits(caster, p[toward], nrm[toward], dirs[:, toward],
                                  None if off is None else off[toward])  # fmt: skip
    cast_own = want | theirs.any(0)
    if own is not None and cast_own.any():
        mine[:, cast_own] = _hits(own, p[cast_own], nrm[cast_own], dirs[:, cast_own],
                                  None if off is None else off[cast_own])  # fmt: skip
    seen = ~mine
    v = seen.mean(0)
    lost = (theirs & seen).mean(0)
    with np.errstate(invalid="ignore", divide="ignore"):
        b = np.where(v > 0, lost / v, 0.0)
    return np.clip(b, 0.0, 1.0), v


def _hits(c, p, nrm, dirs, off) -> np.ndarray:
    """Hits (k, n) of the unbounded rays from p (n, 3) along dirs (k, n, 3)."""
    k, n = dirs.shape[:2]
    # Origins pushed off the receiver along its normal (every direction is
    # on the normal's side), by the shadow rays' offset in the caster's
    # local frame (why: reshadow.shadows.caster)
    local = p - c.origin
    eps = RAY_OFFSET_REL * abs_max_rows(local) + RAY_OFFSET_ABS
    if off is not None:
        eps = np.fmax(eps, off)
    o = (local + eps[:, None] * nrm).astype(np.float32)
    hits = np.empty((k, n), bool)
    # Each ray's answer is its own: they are cast in an order that keeps
    # the walks of consecutive rays in the same cells (every direction of
    # a point together, the points tile by tile), not one direction of
    # every point after another
    order = coherent_order(p)
    step = max(1, SKY_BATCH_RAYS // k)
    for c0 in range(0, n, step):
        sel = order[c0 : c0 + step]
        d = np.ascontiguousarray(dirs[:, sel].swapaxes(0, 1), np.float32)
        hit = c.scene_occluded(np.repeat(o[sel], k, axis=0), d.reshape(-1, 3), np.inf)
        hits[:, sel] = hit.reshape(len(sel), k).T
    count("shadow_queries", k * n)
    return hits


def coherent_order(p) -> np.ndarray:
    """An order of points p (n, 3) that keeps neighbours in the view
    together: tile by tile of a :data:`ORDER_TILES` x :data:`ORDER_TILES`
    grid over their view directions (x / z, y / z), in their own order
    within a tile."""
    n = len(p)
    if n < 2:
        return np.arange(n)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        uv = p[:, :2] / np.abs(p[:, 2:3])
    # Finite and bounded: the scaled spans below stay finite (a point on
    # the eye's plane has no view direction to speak of)
    uv = np.clip(np.where(np.isfinite(uv), uv, 0.0), -1e6, 1e6)
    lo, hi = uv.min(0), uv.max(0)
    g = ORDER_TILES
    scale = g / np.where(hi > lo, hi - lo, 1.0)
    q = np.minimum(((uv - lo) * scale).astype(np.int32), g - 1)
    # uint16 keys: numpy's stable sort of them is a radix sort, O(n)
    return np.argsort((q[:, 1] * g + q[:, 0]).astype(np.uint16), kind="stable")
