"""Rays against a mesh that one camera sees: a screen grid, no BVH.

Every caster mesh here is reconstructed from one camera's depth image, so
each of its triangles projects into that camera's screen in front of it.
The triangles are binned, in O(triangles), into a uniform grid of
``CELL`` x ``CELL``-pixel cells by their projected boxes, less a slack
(``HEIGHTFIELD_SLACK_PX``, within the pad by which the traversal widens
every cell), so that a triangle a hair past a cell's side is listed in
one cell, not two (CSR lists); each
cell keeps the range of an affine depth (``w`` under perspective, the
distance along the view axis when orthographic) over its triangles'
vertices, and a min-max pyramid (2 x 2 cells per node, level after level)
bounds larger regions.

A ray is clipped to the mesh's box and depth range, then walked down the
pyramid (a max-mipmap / Hi-Z traversal: Tevs, Ihrke & Seidel 2008; McGuire
& Mara 2014): a node is skipped when the ray's depth, over the part of the
ray inside the node's screen box, misses the node's range, or when the ray
misses the node's slab: the range of its vertices along the principal
normal of its triangles (``reshadow/_native/slabs.c``, built for the first
query of rays without an end). The depth range bounds a node along the
view axis only, loose on a floor seen at a grazing angle; the slab is as
thin as the surface is flat, so a ray rising off a floor or a wall (a
dome's sky rays) leaves the walk at the first node it rises out of. A node
also keeps its depth gap (``hf_gaps``): the widest depth interval between
its triangles that none of them reaches, the space between a solid's
front and its completed back, which a ray inside the solid (from a
receiver the caster hides) passes at every node on its way out. Under
perspective the screen position along a ray is a ratio of affine functions
of the ray parameter, so "inside the box" is four linear conditions on t,
solved exactly, and the depth is affine in t: no interpolation in screen
space. At a leaf cell every listed triangle is tested exactly, in float64,
with the watertight test of Woop, Benthin & Wald (2013): a ray through an
edge or vertex that neighbouring triangles share hits one of them, so,
unlike Embree's robust mode, no second ray is needed
(:mod:`reshadow.shadows.ray._embree_direct`).

Vertices and rays are rounded to float32 first, as Embree stores them, so
that both backends answer for the same geometry: answers differ only where
a ray touches an edge or a vertex within Embree's float32 rounding.

The loops are C (``reshadow/_native/heightfield.c`` in the
``_reshadow_native`` extension module), which loads in milliseconds where a
JIT's kernels cost every process a compiler's start-up.
"""

from __future__ import annotations

import threading

import _reshadow_native as _native
import numpy as np

from ..._constants import (
    HEIGHTFIELD_PAD_PX,
    HEIGHTFIELD_PAD_REL,
    HEIGHTFIELD_SLACK_PX,
)
from ..._instrument import count
from ..._parallel import threads

__all__ = ["build", "HeightfieldScene", "CELL", "screen_matrix", "pyramid"]

#: Leaf cell size in pixels. A reconstructed pixel is four triangles about
#: a pixel across: a cell of 2 x 2 pixels lists ~16 of them, few enough
#: that the exact tests at a leaf stay cheap, and the grid has a quarter of
#: the pixels' nodes (timings in the README).
CELL = 2

#: Largest grid, in cells, as a multiple of the camera's frame: triangles
#: projected far outside the frame (extrapolated silhouettes) widen the
#: grid; past this its memory would outgrow the mesh's, and the caller
#: takes a BVH backend instead.
MAX_GRID_FRAMES = 16


class HeightfieldScene:
    """A mesh binned in its camera's screen grid, for exact ray queries.

    Parameters
    ----------
    vertices : ndarray of shape (V, 3)
        In the local frame (camera space minus `origin`).
    faces : ndarray of shape (F, 3)
    camera : Camera
        The camera every vertex is in front of (the mesh's reconstruction
        camera, downsampled ones included).
    origin : ndarray of shape (3,), optional
        The local frame's origin in camera space (default 0).

    Raises
    ------
    ValueError
        If a vertex is not in front of `camera` or not finite, or the
        projected mesh spans more than ``MAX_GRID_FRAMES`` frames
        (:func:`build` returns None instead).
    """

    def __init__(self, vertices, faces, *, camera, origin=None):
        faces = np.ascontiguousarray(np.asarray(faces).reshape(-1, 3), np.int32)
        # float32, as Embree stores them (module docstring); the kernels read
        # them exactly into float64
        v = np.ascontiguousarray(np.asarray(vertices).reshape(-1, 3), np.float32)
        self.n_triangles = int(len(faces))
        if self.n_triangles == 0:
            return
        origin = np.zeros(3) if origin is None else np.asarray(origin, np.float64)
        m = screen_matrix(camera, origin)
        self._P = m
        # Each vertex's pixel position and depth, (px, py, f), in one row
        pf = np.empty((len(v), 3))
        # px, py, f (min, max), the vertices' box (min xyz, max xyz)
        st = np.empty(12)
        if not _native.hf_project(v, m, pf, st):
            raise ValueError("a vertex is not in front of the camera (or not finite)")
        pad = HEIGHTFIELD_PAD_PX
        gx = float(np.floor(st[0] - 2 * pad))
        gy = float(np.floor(st[2] - 2 * pad))
        gw = int(np.ceil((st[1] + 2 * pad - gx) / CELL)) + 1
        gh = int(np.ceil((st[3] + 2 * pad - gy) / CELL)) + 1
        frame = -(-camera.width // CELL) * -(-camera.height // CELL)
        if gw * gh > MAX_GRID_FRAMES * frame:
            raise ValueError("the projected mesh spans too many frames")
        fpad = HEIGHTFIELD_PAD_REL * float(max(abs(st[4]), abs(st[5])) + st[5] - st[4])
        # One pass over the triangles: each one's cells and depth range,
        # counted per chunk of contiguous ids (one per thread: no atomics)
        # with the chunk's per-cell depth ranges; the CSR fill makes the
        # same cells again (cheaper than keeping them: hf_count)
        chunks = max(1, min(threads(), 16))
        counts = np.zeros((chunks, gw * gh), np.int32)
        cmin = np.empty((chunks, gw * gh), np.float32)
        cmax = np.empty((chunks, gw * gh), np.float32)
        bins = (faces, pf, gx, gy, CELL, gw, gh, HEIGHTFIELD_SLACK_PX, fpad)
        _native.hf_count(*bins, counts, cmin, cmax)
        start = np.zeros(gw * gh + 1, np.int64)
        np.cumsum(counts.sum(0, dtype=np.int64), out=start[1:])
        items = np.empty(int(start[-1]), np.int32)
        # Each entry's depth range beside its id: a leaf's test then reads
        # its entries in order, not each triangle's range at random
        irng = np.empty((len(items), 2), np.float32)
        off, dims = pyramid(gw, gh)
        total = int(off[-1]) + 1
        fmin, fmax = np.empty(total), np.empty(total)
        _native.hf_fill(*bins, counts, cmin, cmax, start, items, irng, fmin, fmax)
        del bins, pf, counts, cmin, cmax
        _native.hf_pyramid(fmin, fmax, off, dims)
        # Each node's depth gap: a solid's front and completed back leave
        # most of its depth range empty, and a ray inside the solid (from
        # a receiver the caster hides) would pass every node on its way out
        gap = np.empty((total, 2))
        _native.hf_gaps(start, irng, off, dims, fmin, fmax, gap)
        if not (gap[:, 0] < gap[:, 1]).any():
            gap = _NO_GAPS  # one surface: no node has one, none is read
        lo, hi = st[6:9].copy(), st[9:12].copy()
        bpad = HEIGHTFIELD_PAD_REL * float(
            max(np.abs(lo).max(), np.abs(hi).max()) + (hi - lo).max()
        )
        self._lo, self._hi = lo - bpad, hi + bpad
        self._bpad = bpad
        self._sl = _NO_SLABS
        self._sl_lock = threading.Lock()  # the slabs are made once
        self._v, self._faces = v, faces
        self._grid = (gx, gy, CELL, pad)
        self._off = off
        self._dims = dims
        self._fmin, self._fmax, self._gap = fmin, fmax, gap
        self._start, self._items, self._irng = start, items, irng
        count("bvh_builds")
        count("bvh_triangles", self.n_triangles)

    @property
    def n_entries(self) -> int:
        """Cell-list entries: each triangle once per leaf cell it is listed
        in (about one each: the binning's slack)."""
        return 0 if self.n_triangles == 0 else int(len(self._items))

    def _with_slabs(self) -> None:
        """Each node's slab along its surface's normal (padded as the box),
        built at the first query of rays without an end: a segment to a
        light is short, and the depth ranges cut it about as well; a ray
        to the sky crosses the screen, and the slabs save it most of its
        walk, for one more pass over the cell lists."""
        if self._sl is not _NO_SLABS:
            return
        with self._sl_lock:
            if self._sl is _NO_SLABS:
                sl = np.empty((len(self._fmin), 5))
                _native.hf_slabs(self._v, self._faces, self._start, self._items,
                                 self._off, self._dims, self._bpad, sl)  # fmt: skip
                self._sl = sl

    def _args(self):
        gx, gy, cell, pad = self._grid
        return (
            self._v, self._faces, self._P, self._lo, self._hi, gx, gy, cell, pad,
            self._off, self._dims, self._fmin, self._fmax, self._start, self._items,
            self._irng, self._sl, self._gap,
        )  # fmt: skip

    def occluded(self, origins, directions, tmax=None) -> np.ndarray:
        """True where the segment origin + t * direction, 0 < t < tmax, hits.

        Parameters
        ----------
        origins, directions : ndarray of shape (n, 3)
            In the local frame (rounded to float32, as Embree takes them).
        tmax : float or ndarray of shape (n,), optional
            Segment lengths in units of `directions`; None or inf: rays.

        Returns
        -------
        ndarray of bool, shape (n,)
        """
        o = _rays(origins)
        d = _rays(directions)
        n = len(o)
        out = np.zeros(n, bool)
        if self.n_triangles == 0 or n == 0:
            return out
        if tmax is None:
            tmax = np.inf
        t = np.ascontiguousarray(np.broadcast_to(np.asarray(tmax, np.float32), (n,)))
        if np.isinf(t).any():
            self._with_slabs()
        count("rays", n)
        _native.hf_occluded(*self._args(), o, d, t, out)
        return out

    def intersect(self, origins, directions) -> tuple[np.ndarray, np.ndarray]:
        """Distance along each ray to the first hit (inf if none) and its face.

        Returns
        -------
        t : ndarray of float32, shape (n,)
        prim : ndarray of int64, shape (n,)
            -1 where the ray hits nothing.
        """
        o = _rays(origins)
        d = _rays(directions)
        n = len(o)
        t = np.full(n, np.inf)
        prim = np.full(n, -1, np.int64)
        if self.n_triangles == 0 or n == 0:
            return t.astype(np.float32), prim
        self._with_slabs()
        count("rays", n)
        _native.hf_intersect(*self._args(), o, d, t, prim)
        return t.astype(np.float32), prim


#: The slabs of a scene whose queries have not needed them (no rows: the
#: kernels skip the test)
_NO_SLABS = np.zeros((0, 5))
_NO_SLABS.flags.writeable = False

#: The depth gaps of a scene none of whose nodes has one (no rows)
_NO_GAPS = np.zeros((0, 2))
_NO_GAPS.flags.writeable = False


def screen_matrix(camera, origin) -> np.ndarray:
    """P (4, 4): a local-frame point p (camera space minus `origin`) maps to
    (hx, hy, hw, f) = [p, 1] @ P: pixel coordinates hx / hw, hy / hw, hw > 0
    in front, f the affine depth (hw under perspective)."""
    c = np.asarray(camera.camera_to_ndc, np.float64)
    # Rows x, y (pixels, homogeneous), w and the depth f of a local point
    # p: [p, 1] @ P; the origin folded into the constant row
    m = np.empty((4, 4))
    m[:3, 0] = c[:3, 0] * camera.width
    m[:3, 1] = c[:3, 1] * camera.height
    m[:3, 2] = c[:3, 3]
    m[3, :3] = origin @ m[:3, :3] + np.array(
        [c[3, 0] * camera.width, c[3, 1] * camera.height, c[3, 3]]
    )
    if camera.is_perspective:
        # w: affine, > 0 in front, the depth along the pixel rays
        m[:, 3] = m[:, 2]
    else:
        # Orthographic: w is constant; the depth along the view axis
        # (the rays' common direction) is what separates the surfaces
        g = np.cross(c[:3, 0], c[:3, 1])
        g /= np.linalg.norm(g)
        m[:3, 3] = g
        m[3, 3] = origin @ g
    return m


def pyramid(gw: int, gh: int) -> tuple[np.ndarray, np.ndarray]:
    """(off, dims) of a min-max pyramid over gw x gh leaves, up to one node."""
    dims = [(gw, gh)]
    while dims[-1] != (1, 1):
        w0, h0 = dims[-1]
        dims.append(((w0 + 1) // 2, (h0 + 1) // 2))
    off = np.zeros(len(dims), np.int64)
    off[1:] = np.cumsum([w * h for w, h in dims])[:-1]
    return off, np.array(dims, np.int64)


def _rays(a) -> np.ndarray:
    """(n, 3) float32, contiguous (no copy of such an array): the kernels
    read each ray exactly into float64."""
    return np.ascontiguousarray(np.asarray(a, np.float32).reshape(-1, 3))


def build(vertices, faces, *, camera, origin=None) -> HeightfieldScene | None:
    """The heightfield scene of a mesh seen by `camera`, or None if it does not fit.

    None when a vertex is not in front of `camera` (or not finite) or the
    projected mesh spans more than ``MAX_GRID_FRAMES`` frames: such a mesh
    needs a BVH backend.
    """
    try:
        return HeightfieldScene(vertices, faces, camera=camera, origin=origin)
    except ValueError:
        return None
