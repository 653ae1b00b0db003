"""The sparse engine: numpy, no numba; the 'auto' kernel's exact arithmetic
only at the few pixels where it can differ from a plain point-test
composite, found by 8 x 8 tiles (see :mod:`reshadow.composite.api`).
"""

from __future__ import annotations

import numpy as np

from .._constants import (
    OPAQUE_ALPHA,
    SLOPE_AGREEMENT,
)
from .._instrument import count
from ..errors import NegativeDepthError
from ._reference import _weighted_sum

# ---------------------------------------------------------------------------
# sparse engine: numpy, no numba; the 'auto' kernel's exact arithmetic only
# at the few pixels where it can differ from a plain point-test composite

#: Tile edge, in pixels, of the sparse engine's culling: smaller tiles cull
#: more tightly, larger ones reduce faster (8 is the measured optimum at 1080p).
_TILE = 8
#: Relative slack of the culling bound over the kernel's own test: covers the
#: float32 rounding of the tile reductions (a few ulp, ~1e-7), so that culled
#: tiles never hold a pixel the float64 kernel would refine.
_CULL_SLACK = 1e-6


def _tile_reduce(x, op, t=_TILE):
    """``op`` (a binary ufunc) over t x t tiles of a 2-D array (edge tiles may
    be smaller). One row of each tile at a time, so that every call runs along
    whole image rows: several times faster than ``op.reduce`` over a tile axis.
    """
    h, w = x.shape
    nh, rh = divmod(h, t)
    if nh:
        rows = op(x[0 : nh * t : t], x[1 : nh * t : t]) if t > 1 else x[::t].copy()
        for k in range(2, t):
            op(rows, x[k : nh * t : t], out=rows)
        if rh:
            rest = op.reduce(x[nh * t :], axis=0, keepdims=True)
            rows = np.concatenate([rows, rest])
    else:
        rows = op.reduce(x, axis=0, keepdims=True)
    nw, rw = divmod(w, t)
    if nw:
        out = op(rows[:, 0 : nw * t : t], rows[:, 1 : nw * t : t]) if t > 1 else rows
        for k in range(2, t):
            op(out, rows[:, k : nw * t : t], out=out)
        if rw:
            rest = op.reduce(rows[:, nw * t :], axis=1, keepdims=True)
            out = np.concatenate([out, rest], axis=1)
    else:
        out = op.reduce(rows, axis=1, keepdims=True)
    return out


def _block_max(x, t, axis):
    """Maximum over consecutive blocks of `t` along `axis` of a 2-D array (the
    last block may be shorter; NaN propagates). One maximum per offset within
    the block, over strided views: several times faster than ``reduceat``."""
    n = x.shape[axis]
    nb = -(-n // t)
    if nb * t != n:
        pad = [(0, 0), (0, 0)]
        pad[axis] = (0, nb * t - n)
        x = np.pad(x, pad, constant_values=-np.inf)

    def part(k):
        index = [slice(None), slice(None)]
        index[axis] = slice(k, None, t)
        return x[tuple(index)]

    out = part(0).copy()
    for k in range(1, t):
        np.maximum(out, part(k), out=out)
    return out


def _slope_bound(z, span, t=_TILE):
    """Per t x t tile of the plane `z`: ``max(span, H) + max(span, V)``, a bound
    on the larger horizontal plus the larger vertical neighbour difference
    of any of its pixels. `span` is the tile's range (a difference within the
    tile); H and V are the largest steps across its left or right, top or
    bottom edge (0 at the image's border, as the kernel clamps there). NaN
    propagates."""
    h, w = z.shape
    ny, nx = span.shape
    steps = []
    for axis, n, m in ((1, w, nx), (0, h, ny)):
        edge = np.zeros((ny, nx + 1) if axis == 1 else (ny + 1, nx), span.dtype)
        at = np.arange(t, n, t)  # the first row (column) of each tile but the first
        if at.size:
            with np.errstate(invalid="ignore", over="ignore"):
                d = np.abs(np.take(z, at, axis=axis) - np.take(z, at - 1, axis=axis))
            # the largest step along each edge: over the tile's rows (columns)
            d = _block_max(d, t, 1 - axis)
            if axis == 1:
                edge[:, 1:m] = d
            else:
                edge[1:m] = d
        # a tile's two edges across this axis
        lo, hi = (edge[:, :-1], edge[:, 1:]) if axis == 1 else (edge[:-1], edge[1:])
        steps.append(np.maximum(np.maximum(lo, hi), span))
    return steps[0] + steps[1]


def _min(x):
    """``np.min(x)``; at once for a plane broadcast from one value."""
    if x.size and not any(x.strides):
        return x.flat[0]
    return np.min(x)


def _candidates(aa, za, ab, zb, mode, rtol, atol, margin, zeroisinf,
                zover_depth=False):  # fmt: skip
    """Pixels (flat indices) where a point-test composite may differ from the kernel.

    A superset of: the pixels the 'auto' kernel refines (its `near` test), the
    near-ties and NaN or (with `zeroisinf`) zero depths, where the tie and
    no-depth rules matter, and the pixels where either layer is partly
    covered, where ``A + (1 - alpha) B`` in the image's precision is not the
    kernel's float64 mix rounded once. With `zover_depth`, also the pixels
    where neither layer covers (alpha <= 0) and the depths differ, where OIIO's
    ``zover`` writes the farther depth. Also returns the negative-depth counts.
    """
    h, w = za.shape
    # 1. Tiles: bounds from a few reductions (NaN propagates through maximum,
    # fmin skips it). Reductions run several times faster on a contiguous
    # plane than on a view into interleaved pixels: one scratch plane serves
    # all four (a fresh one per plane would cost its page faults each time)
    scratch = np.empty((h, w), np.result_type(aa, za, ab, zb))

    def plane(x):
        if x.flags.c_contiguous:
            return x
        np.copyto(scratch, x)
        return scratch

    z = plane(za)
    a_max, a_min = _tile_reduce(z, np.maximum), _tile_reduce(z, np.fmin)
    z = plane(zb)
    b_max, b_min = _tile_reduce(z, np.maximum), _tile_reduce(z, np.fmin)
    with np.errstate(invalid="ignore", over="ignore"):
        if mode == 3:
            # |zA - zB| is at least the gap between the layers' depth ranges:
            # no pass over the image (the bound below is as loose anyway)
            d_min = np.maximum(np.maximum(a_min - b_max, b_min - a_max), 0)
            d_min[(a_min == np.inf) | (b_min == np.inf)] = np.inf
        else:
            d = np.subtract(za, zb, out=scratch)
            np.abs(d, out=d)
            d_min = _tile_reduce(d, np.fmin)  # both finite only: inf - inf is NaN
            del d
        # tiles where a layer's alpha is not all 0 or all 1 (NaN propagates);
        # a layer opaque everywhere (the common case) needs no tiles: one
        # minimum over the plane says so (NaN fails the test)
        part = np.zeros(a_max.shape, bool)
        lows = []
        for alpha in (aa, ab):
            if _min(alpha) >= 1:
                lows.append(None)
                continue
            x = plane(alpha)
            lo = _tile_reduce(x, np.minimum)
            part |= ~((_tile_reduce(x, np.maximum) <= 0) | (lo >= 1))
            lows.append(lo)
        lo_a, lo_b = lows
        del z
        neg = (
            int(np.count_nonzero(za < 0)) if np.fmin.reduce(a_min, None) < 0 else 0,
            int(np.count_nonzero(zb < 0)) if np.fmin.reduce(b_min, None) < 0 else 0,
        )
        if zover_depth and lo_a is not None and lo_b is not None:
            # neither layer covers somewhere, and not both without depth
            bare = (lo_a <= 0) & (lo_b <= 0)
            part |= bare & ~((a_min == np.inf) & (b_min == np.inf))
        tol = np.maximum(atol, rtol * np.maximum(a_max, b_max))
        if mode == 3:
            # the kernel's skip test: |zA - zB| > tol + margin * s, with s the sum
            # of the 8 raw neighbour differences, 2 horizontal and 2 vertical per
            # layer: each at most the layer's range over the tile, or across
            # the tile's edge its largest step there (a step between two tiles
            # that are flat each is in neither range)
            bound = tol + (2.0 * margin) * (
                _slope_bound(za, a_max - a_min) + _slope_bound(zb, b_max - b_min)
            )
        else:
            bound = tol  # the point test: only ties matter
        # a tile without a pixel where both layers have depth has no crossing
        # and no tie; a NaN bound (a neighbour tile without depth) keeps it
        close = np.isfinite(d_min)
        close &= ~(d_min * (1 - _CULL_SLACK) > bound * (1 + _CULL_SLACK))
        close |= np.isnan(a_max) | np.isnan(b_max)
        if zeroisinf:
            close |= (a_min == 0) | (b_min == 0)
    ty, tx = np.nonzero(close | part)
    if ty.size == 0:
        return np.empty(0, np.intp), neg
    # 2. Pixels of those tiles, with a one-pixel halo (clamped at the border,
    # as the kernel clamps): the kernel's own tests, in float64
    t = _TILE
    k = np.arange(-1, t + 1)
    rows = np.clip(ty[:, None] * t + k, 0, h - 1)[:, :, None]
    cols = np.clip(tx[:, None] * t + k, 0, w - 1)[:, None, :]
    zab = za[rows, cols].astype(np.float64)
    zbb = zb[rows, cols].astype(np.float64)
    ra = zab[:, 1:-1, 1:-1]
    rb = zbb[:, 1:-1, 1:-1]
    a0 = _zval_v(ra, zeroisinf)
    b0 = _zval_v(rb, zeroisinf)
    inner = rows[:, 1:-1], cols[:, :, 1:-1]
    # an opaque layer (alpha >= 1 everywhere) passes every alpha test below
    va = None if lo_a is None else aa[inner]
    vb = None if lo_b is None else ab[inner]
    with np.errstate(invalid="ignore", over="ignore"):
        tol = _pymax(atol, rtol * _pymax(a0, b0))
        gap = np.abs(a0 - b0)
        keep = gap <= tol  # ties
        if mode == 3:
            s = np.abs(zab[:, 1:-1, 2:] - ra) + np.abs(ra - zab[:, 1:-1, :-2])
            s += np.abs(zab[:, 2:, 1:-1] - ra) + np.abs(ra - zab[:, :-2, 1:-1])
            s += np.abs(zbb[:, 1:-1, 2:] - rb) + np.abs(rb - zbb[:, 1:-1, :-2])
            s += np.abs(zbb[:, 2:, 1:-1] - rb) + np.abs(rb - zbb[:, :-2, 1:-1])
            near = ~(gap > tol + margin * s) & (a0 < np.inf) & (b0 < np.inf)
            for v in (va, vb):
                if v is not None:
                    near &= v >= OPAQUE_ALPHA
            keep |= near
        keep |= np.isnan(ra) | np.isnan(rb)
        if zeroisinf:
            keep |= (ra == 0) | (rb == 0)
        for v in (va, vb):
            if v is not None:
                keep |= ~(np.abs(v - 0.5) >= 0.5)
        if zover_depth and va is not None and vb is not None:
            keep |= (va <= 0) & (vb <= 0) & (ra != rb)
    # pixels of edge tiles beyond the image are clamped copies: not kept
    keep &= (ty[:, None, None] * t + k[1:-1, None] < h) & (
        tx[:, None, None] * t + k[None, 1:-1] < w
    )
    n, i, j = np.nonzero(keep)
    return (ty[n] * t + i) * w + tx[n] * t + j, neg


def _pymax(a, b):
    # Python's (and numba's) max(a, b): b only if b > a, so NaN in b loses
    return np.where(b > a, b, a)


def _pymin(a, b):
    # Python's (and numba's) min(a, b): b only if b < a
    return np.where(b < a, b, a)


def _zval_v(v, zeroisinf):
    v = np.asarray(v, np.float64).copy()
    bad = v != v
    if zeroisinf:
        bad |= v == 0
    v[bad] = np.inf
    return v


def _front_v(a, b, rtol, atol):
    # _composite_numba._front, elementwise
    with np.errstate(invalid="ignore", over="ignore"):
        close = (a < np.inf) & (a - b <= _pymax(atol, rtol * a))
    return (a < b) | (a == b) | close


def _slope_v(zm, z0, zp):
    # _composite_numba._slope, elementwise (NaN: an invalid neighbour)
    vm = zm == zm
    vp = zp == zp
    with np.errstate(invalid="ignore", over="ignore"):
        dm = z0 - zm
        dp = zp - z0
        adm = np.abs(dm)
        adp = np.abs(dp)
        agree = (dm * dp > 0) & (adp <= SLOPE_AGREEMENT * adm)
        agree &= adm <= SLOPE_AGREEMENT * adp
        both = np.where(agree, 0.5 * (dm + dp), np.where(adp < adm, dp, dm))
    return np.where(vm & vp, both, np.where(vp, dp, np.where(vm, dm, 0.0)))


def _area_below_v(c0, a, b):
    # _composite_numba._area_below, elementwise
    a = np.abs(a)
    b = np.abs(b)
    hi = _pymax(a, b)
    lo = _pymin(a, b)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        u = 0.5 * (hi + lo) - np.abs(c0)
        corner = u * u / (2.0 * hi * lo)
        band = (u - 0.5 * lo) / hi
        h = np.where(u <= 0.0, 0.0, np.where(u <= lo, corner, band))
    h = np.where((hi == 0.0) & (c0 == 0.0), 0.5, h)
    h = np.where(0.5 < h, 0.5, h)  # numba's min(h, 0.5): NaN stays
    return np.where(c0 < 0, 1.0 - h, h)


def _tied_v(x, y, rtol, atol):
    # _composite_numba._tied, elementwise
    with np.errstate(invalid="ignore"):
        tied = np.abs(x - y) <= _pymax(atol, rtol * _pymax(x, y))
    return (x != x) | (y != y) | tied


def _exact_at(alpha_a, za, alpha_b, zb, idx, col_a, col_b, mode, rtol, atol, k,
              shift, zeroisinf):  # fmt: skip
    """The fused kernels' beta, colour and depth at flat pixel indices `idx`.

    `alpha_a`, `za`, `alpha_b`, `zb` are whole (M, N) planes (the estimate
    reads neighbours); `col_a`, `col_b` the (n, 4) colours at `idx`. The same
    float64 operations, in the same order, as
    :func:`reshadow.composite._kernels.zcomp_auto` (mode 3) or the point test of
    :func:`reshadow.composite._kernels.zcomp` (mode 0), vectorised over the
    pixels: the results are bit-identical.
    """
    h, w = za.shape
    r, c = np.divmod(idx, w)
    ra = za[r, c].astype(np.float64)
    rb = zb[r, c].astype(np.float64)
    a0 = _zval_v(ra, zeroisinf)
    b0 = _zval_v(rb, zeroisinf)
    beta = _front_v(a0, b0, rtol, atol).astype(np.float64)
    aa = alpha_a[r, c]
    ab = alpha_b[r, c]
    if mode == 3:
        rm, rp = np.maximum(r - 1, 0), np.minimum(r + 1, h - 1)
        cm, cp = np.maximum(c - 1, 0), np.minimum(c + 1, w - 1)
        with np.errstate(invalid="ignore", over="ignore"):
            s = np.abs(za[r, cp] - ra) + np.abs(ra - za[r, cm])
            s += np.abs(za[rp, c] - ra) + np.abs(ra - za[rm, c])
            s += np.abs(zb[r, cp] - rb) + np.abs(rb - zb[r, cm])
            s += np.abs(zb[rp, c] - rb) + np.abs(rb - zb[rm, c])
            tol = _pymax(atol, rtol * _pymax(a0, b0))
            near = ~(np.abs(a0 - b0) > tol + (k + abs(shift) + 0.5) * s)
        near &= (a0 < np.inf) & (b0 < np.inf)
        near &= (aa >= OPAQUE_ALPHA) & (ab >= OPAQUE_ALPHA)
        sel = np.flatnonzero(near)
        if sel.size:
            beta[sel] = _estimate_at(
                alpha_a, za, alpha_b, zb, r[sel], c[sel], a0[sel], b0[sel], tol[sel],
                beta[sel], rtol, atol, k, shift, zeroisinf,
            )  # fmt: skip
    # beta (A over B) + (1 - beta) (B over A), as _composite_numba._store
    aa = aa.astype(np.float64)
    ab = ab.astype(np.float64)
    ka = 1.0 - (1.0 - beta) * _pymin(_pymax(ab, 0.0), 1.0)
    kb = 1.0 - beta * _pymin(_pymax(aa, 0.0), 1.0)
    rgba = _weighted_sum(ka[:, None], col_a, kb[:, None], col_b)
    ca = aa > 0
    cb = ab > 0
    zo = _pymin(np.where(ca | ~cb, a0, np.inf), np.where(cb | ~ca, b0, np.inf))
    if zeroisinf:
        zo[zo == np.inf] = 0.0
    return beta, rgba, zo


def _opaque_v(z, alpha, r, c, zeroisinf):
    # _composite_numba._opaque_at, elementwise: NaN outside or not opaque
    h, w = z.shape
    inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
    rr = np.clip(r, 0, h - 1)
    cc = np.clip(c, 0, w - 1)
    v = _zval_v(z[rr, cc], zeroisinf)
    ok = inside & (v < np.inf) & (alpha[rr, cc] >= OPAQUE_ALPHA)
    return np.where(ok, v, np.nan)


def _estimate_at(aa, za, ab, zb, r, c, a0, b0, tol, point, rtol, atol, k, shift, zi):
    """The crossing estimate of zcomp_auto at pixels (r, c) that pass `near`."""
    al = _opaque_v(za, aa, r, c - 1, zi)
    ar = _opaque_v(za, aa, r, c + 1, zi)
    au = _opaque_v(za, aa, r - 1, c, zi)
    ad = _opaque_v(za, aa, r + 1, c, zi)
    bl = _opaque_v(zb, ab, r, c - 1, zi)
    br = _opaque_v(zb, ab, r, c + 1, zi)
    bu = _opaque_v(zb, ab, r - 1, c, zi)
    bd = _opaque_v(zb, ab, r + 1, c, zi)
    gax = _slope_v(al, a0, ar)
    gay = _slope_v(au, a0, ad)
    gbx = _slope_v(bl, b0, br)
    gby = _slope_v(bu, b0, bd)
    with np.errstate(invalid="ignore", over="ignore"):
        fx = gax - gbx
        fy = gay - gby
        f0 = (a0 + k * (np.abs(gax) + np.abs(gay))) - (
            b0 + k * (np.abs(gbx) + np.abs(gby))
        )
        f0 += shift * (fx + fy)
        whole = np.abs(a0 - b0) <= tol
    for x, y in ((al, bl), (ar, br), (au, bu), (ad, bd)):
        whole &= _tied_v(x, y, rtol, atol)
    e = _area_below_v(f0, fx, fy)
    return np.where(whole, 1.0, np.where(e == e, e, point))


def _sparse(A, za, B, zb, mode, rtol, atol, k, shift, zeroisinf, out_rgba, out_z,
            want_beta, cdtype, zdtype):  # fmt: skip
    """engine='sparse': a point-test composite, then the exact kernel where needed."""
    aa = A[..., 3]
    ab = B[..., 3]
    margin = k + abs(shift) + 0.5
    idx, neg = _candidates(aa, za, ab, zb, mode, rtol, atol, margin, zeroisinf)
    for name, n in (("a_z", neg[0]), ("b_z", neg[1])):
        if n:
            raise NegativeDepthError(name, n, argument=True)
    # exact values first: `out` may alias an input
    h, w = za.shape
    r, c = np.divmod(idx, w)
    beta_i, rgba_i, z_i = _exact_at(
        aa, za, ab, zb, idx, A[r, c], B[r, c], mode, rtol, atol, k, shift, zeroisinf
    )
    count("composite_exact_pixels", idx.size)
    if out_rgba is None:
        out_rgba = np.empty(A.shape, cdtype)
    if out_z is None:
        out_z = np.empty((h, w), zdtype)
    f32 = np.dtype(np.float32)
    if (not want_beta and cdtype == f32 and zdtype == f32
            and all(x.dtype == f32 and x.flags.c_contiguous
                    for x in (A, za, B, zb, out_rgba, out_z))):  # fmt: skip
        # The same float32 arithmetic in one compiled pass per pixel
        from ._native_kernels import blend

        blend(A, za, B, zb, zeroisinf, out_rgba, out_z)
        beta = None
    else:
        beta = _point_blend(A, za, B, zb, zeroisinf, out_rgba, out_z, want_beta,
                            cdtype, zdtype)  # fmt: skip
    # scatter the exact pixels back
    out_rgba[r, c] = rgba_i
    out_z[r, c] = z_i
    if want_beta:
        beta[r, c] = beta_i
    return out_rgba, out_z, beta


def _point_blend(A, za, B, zb, zeroisinf, out_rgba, out_z, want_beta, cdtype,
                 zdtype):  # fmt: skip
    """The point-test composite of every pixel into `out_rgba`, `out_z` (the
    exact pixels are written over it); beta (float64, 1 where A is in
    front) when `want_beta`, else None."""
    h, w = za.shape
    aa, ab = A[..., 3], B[..., 3]
    with np.errstate(invalid="ignore"):
        front = za <= zb  # exact away from ties, NaN and zeroisinf zeros
    beta = front.astype(np.float64) if want_beta else None
    # colour: A + (1 - alpha_A) B where A wins, (1 - alpha_B) A + B elsewhere;
    # exact wherever the winner's alpha is 0 or 1 (one rounding, as the kernel)
    one = cdtype.type(1)
    fa = np.where(front, one, one - np.clip(ab, 0, 1).astype(cdtype))
    fb = np.where(front, one - np.clip(aa, 0, 1).astype(cdtype), one)
    ca = aa > 0
    cb = ab > 0
    # depth: the nearest of the layers that cover the pixel (alpha > 0), else
    # the nearer of the two; NaN and zeroisinf zeros are refined above
    zo = _pymin(
        np.where(ca | ~cb, za, np.inf).astype(zdtype, copy=False),
        np.where(cb | ~ca, zb, np.inf).astype(zdtype, copy=False),
    )
    if zeroisinf:
        zo[zo == np.inf] = 0
    out_z[...] = zo
    # in bands of rows: the product stays in cache, and no image-sized
    # temporary is allocated (each costs its page faults)
    band = max(1, (1 << 18) // (4 * w))
    tmp = np.empty((band, w, 4), cdtype)
    for r0 in range(0, h, band):
        r1 = min(r0 + band, h)
        t = tmp[: r1 - r0]
        with np.errstate(invalid="ignore"):  # 0 * inf: replaced just below
            np.multiply(B[r0:r1], fb[r0:r1, :, None], out=t)
            np.multiply(A[r0:r1], fa[r0:r1, :, None], out=out_rgba[r0:r1])
            out_rgba[r0:r1] += t
        # a hidden layer (weight 0) is not read, as in the kernel
        np.copyto(out_rgba[r0:r1], A[r0:r1], where=fb[r0:r1, :, None] == 0)
        np.copyto(out_rgba[r0:r1], B[r0:r1], where=fa[r0:r1, :, None] == 0)
    del tmp
    return beta
