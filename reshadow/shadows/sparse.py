"""Sparse receivers: values cast from a lattice of pixels, refined where
the lattice's samples disagree.

Both sparse passes use it: the lights' blocked fractions from every n-th
receiver pixel (``receiver_density``, :mod:`reshadow.shadows.backends.raycast`)
and a dome's sky (``sky_density``, :mod:`reshadow.shadows.dome`). A pixel
takes the bilinear mix of the samples of its lattice cell where they lie on
its surface and agree
(:func:`~reshadow.shadows.backends._native_kernels.upsample_fraction`). The
pixels of a cell whose samples do not try the lattice of the next finer
step that divides this one (8, 4, 2, then each pixel), whose new samples
are cast only in the cells that failed: a smooth change across a surface
(the sky a nearby wall hides, a wide penumbra) is resolved with samples a
few pixels apart, and only the pixels next to an edge (a depth edge, a hard
shadow's edge, a contact line) cast rays of their own.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..arrays import nonzero_pixels

__all__ = ["lattice", "finer_step", "refine", "GUARD_TOL"]

#: A mix within this of 0 (or 1) reads as every sample lit (or blocked)
#: against a pixel's guard (:func:`refine`): the mix of four equal values
#: is that value only to within the rounding of its bilinear weights.
GUARD_TOL = 1e-5


def lattice(n: int, step: int) -> np.ndarray:
    """Every `step`-th index of range(n), and the last."""
    idx = np.arange(0, n, step)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def finer_step(step: int) -> int:
    """The next lattice step below `step` whose lattice holds `step`'s:
    `step` over its smallest prime factor (8 -> 4, 6 -> 3, 5 -> 1)."""
    for p in range(2, int(step**0.5) + 1):
        if step % p == 0:
            return step // p
    return 1


class _LatticeIndex:
    """Positions of the pixel indices of :func:`lattice` (n, step) in it."""

    def __init__(self, n: int, step: int):
        self.n, self.step = n, step
        self.size = lattice(n, step).size if n else 0

    def on(self, idx) -> np.ndarray:
        """Whether each index is on the lattice."""
        return (idx % self.step == 0) | (idx == self.n - 1)

    def of(self, idx) -> np.ndarray:
        """The lattice positions of indices on it (the last index is the
        lattice's last entry, whether or not a multiple of the step)."""
        return np.where(idx == self.n - 1, self.size - 1, idx // self.step)


def _cell_corners(idx, n_samples, step):
    """Lattice indices (k0, k1) of the cells holding pixel indices `idx`,
    as the upsampling kernel picks them."""
    if n_samples < 2:
        z = np.zeros(len(idx), np.int64)
        return z, z
    k0 = np.minimum(idx // step, n_samples - 2)
    return k0, k0 + 1


def _outer(a, rows, cols) -> np.ndarray:
    """``a[..., rows[:, None], cols]``: the grid of `a`'s (last two axes)
    rows by columns, by two takes (numpy's outer fancy index walks a
    multi-index iterator, several times slower)."""
    return np.take(np.take(a, rows, axis=-2), cols, axis=-1)


def _put(val, known, flat, values) -> None:
    """Store the samples `values` (layers, n) at the flat lattice positions
    `flat` (n,) of `val` (layers, FY, FX) and mark them `known` (FY, FX)."""
    rows = val.reshape(len(val), -1)  # views: val and known are C-ordered
    values = np.reshape(values, (len(val), -1))
    for k in range(len(val)):
        np.put(rows[k], flat, values[k])
    np.put(known.reshape(-1), flat, True)


def _against_guard(out, guard, mixed) -> np.ndarray:
    """(M, N) bool: the `mixed` pixels whose mix in some layer is 0 where
    their guard is 1, or 1 where it is 0 (:func:`refine`)."""
    bad = np.zeros(mixed.shape, bool)
    r, c = nonzero_pixels(mixed)
    if r.size == 0:
        return bad
    for v, g in zip(out, guard, strict=True):
        gv = g[r, c]
        mv = v[r, c]
        hit = ((gv == 1) & (mv <= GUARD_TOL)) | ((gv == 0) & (mv >= 1 - GUARD_TOL))
        bad[r[hit], c[hit]] = True
    return bad


def refine(
    depth,
    step: int,
    sample: Callable,
    *,
    layers: int,
    spread: float,
    depth_rel: float,
    also: Callable | None = None,
    guard=None,
) -> np.ndarray:
    """Values of every receiver pixel from a lattice of samples, refined.

    Parameters
    ----------
    depth : ndarray of shape (M, N)
        The receivers' camera-space depth (not finite: no receiver): a
        surface's is smooth, a depth edge's jumps.
    step : int
        The coarsest lattice's step (>= 1).
    sample : callable
        ``sample(rows, cols)`` -> (layers, n) values at those pixels, as
        the dense pass gives them.
    layers : int
        Values per pixel.
    spread, depth_rel : float
        The samples of a cell agree when their values differ by at most
        `spread` in every layer and each lies within `depth_rel` per pixel
        of separation of the pixel's own depth.
    also : callable, optional
        ``also(ys, xs, step)`` -> (M, N) bool: pixels that must not take the
        mix of that lattice (rows `ys`, columns `xs`) whatever their
        samples say.
    guard : ndarray of shape (layers, M, N), optional
        A cheap value of each pixel in {0, 1} (NaN: none for that layer),
        such as one ray of its own: a pixel does not take a mix of 0 where
        its guard is 1, nor a mix of 1 where it is 0 (within
        :data:`GUARD_TOL`). A shadow, or a gap of light, narrower than the
        lattice's step between its samples, which every sample around it
        misses, is cast where the guard sees it.

    Returns
    -------
    ndarray of float32, shape (layers, M, N)
        A sample pixel, and a pixel no lattice resolves, has exactly its
        own `sample` value; NaN where `depth` is not finite.
    """
    from .backends._native_kernels import upsample_fraction

    z = np.asarray(depth)
    # Contiguous once, in the precision the kernel compares in, not at
    # every lattice
    z = np.ascontiguousarray(z if z.dtype == np.float32 else z.astype(np.float64))
    h, w = z.shape
    out = np.empty((layers, h, w), np.float32)
    # Every value cast so far, on the finest lattice of the steps to come
    # (each lattice holds the coarser ones'): a finer lattice reads its
    # known samples back, in a quarter of the image's size or less
    fine = int(step)
    while fine > 1 and finer_step(fine) > 1:
        fine = finer_step(fine)
    fy, fx = _LatticeIndex(h, fine), _LatticeIndex(w, fine)
    val = np.full((layers, fy.size, fx.size), np.nan, np.float32)
    known = np.zeros((fy.size, fx.size), bool)
    todo = None  # the pixels still unresolved; None: all
    s = int(step)
    while s > 1:
        ys, xs = lattice(h, s), lattice(w, s)
        if todo is not None:
            # The corners of the cells of the unresolved pixels only
            want = np.zeros((ys.size, xs.size), bool)
            r, c = nonzero_pixels(todo)
            r0, r1 = _cell_corners(r, ys.size, s)
            c0, c1 = _cell_corners(c, xs.size, s)
            for a in (r0, r1):
                for b in (c0, c1):
                    want[a, b] = True
        gy, gx = fy.of(ys), fx.of(xs)
        if todo is None:
            # The first lattice: every sample, row by row (np.nonzero's
            # order), its indices repeated and tiled, not searched for
            rows, cols = np.repeat(ys, xs.size), np.tile(xs, ys.size)
            _put(val, known, (gy[:, None] * fx.size + gx).ravel(), sample(rows, cols))
        else:
            new = want & ~_outer(known, gy, gx)
            new &= np.isfinite(_outer(z, ys, xs))  # a corner without depth: NaN
            i, j = np.nonzero(new)
            if i.size:
                rows, cols = ys[i], xs[j]
                flat = fy.of(rows) * fx.size + fx.of(cols)
                _put(val, known, flat, sample(rows, cols))
        coarse = _outer(val, gy, gx)
        if todo is None:
            todo = np.empty((h, w), bool)
            upsample_fraction(z, ys, xs, s, coarse, depth_rel, spread, out, todo)
            if also is not None:
                todo |= also(ys, xs, s)
            if guard is not None:
                todo |= _against_guard(out, guard, ~todo & np.isfinite(z))
        else:
            # The unresolved pixels only: those that take this lattice's
            # mix leave `todo`
            kept = None if also is None else also(ys, xs, s) & todo
            before = None if guard is None else todo.copy()
            upsample_fraction(z, ys, xs, s, coarse, depth_rel, spread, out, todo,
                              todo)  # fmt: skip
            if kept is not None:
                todo |= kept
            if guard is not None:
                todo |= _against_guard(out, guard, before & ~todo)
        if not todo.any():
            return out
        s = finer_step(s)
    if todo is None:
        todo = np.isfinite(z)
    # The pixels no lattice resolved: their own values, read back where
    # they were cast as a sample already
    rows, cols = nonzero_pixels(todo)
    got = fy.on(rows) & fx.on(cols)
    at = fy.of(rows[got]) * fx.size + fx.of(cols[got])
    got[got] = np.take(known.reshape(-1), at)
    flat = out.reshape(layers, -1)  # a view: out is C-ordered
    if got.any():
        at = fy.of(rows[got]) * fx.size + fx.of(cols[got])
        known_vals = np.take(val.reshape(layers, -1), at, axis=1)
        for k in range(layers):
            np.put(flat[k], rows[got] * w + cols[got], known_vals[k])
    if not got.all():
        cast = np.reshape(sample(rows[~got], cols[~got]), (layers, -1))
        for k in range(layers):
            np.put(flat[k], rows[~got] * w + cols[~got], cast[k])
    if step == 1:
        out[:, ~np.isfinite(z)] = np.nan
    return out
