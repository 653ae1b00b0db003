"""Fused numba kernels of :mod:`reshadow.composite` (imported on first use).

One pass per image. For the neighbour-counting filters each thread takes a
block of rows and keeps, for the rows above, at and below the current one, a
buffer of the per-pixel depth test, so each test runs once. The numpy reference path
in :mod:`reshadow.composite` computes the same numbers.
"""

from __future__ import annotations

import numpy as np

from .._constants import OPAQUE_ALPHA, SLOPE_AGREEMENT
from ..jit import numba

get_num_threads, njit, prange = numba.get_num_threads, numba.njit, numba.prange

__all__ = ["zcomp", "zcomp_auto", "nblocks"]


def nblocks(height: int) -> int:
    """Row blocks to split an image into: a few per thread, for balance."""
    return max(1, min(height, 4 * get_num_threads()))


@njit(inline="always", fastmath=False, cache=True)
def _zval(z, zeroisinf):
    # NaN (and 0 when asked) is no depth: +inf
    v = np.float64(z)
    if v != v or (zeroisinf and v == 0.0):
        return np.inf
    return v


@njit(inline="always", fastmath=False, cache=True)
def _front(za, zb, rtol, atol):
    # A nearer, or tied (the first image wins); no-depth is +inf on both sides
    if za < zb or za == zb:
        return True
    if za < np.inf:  # za > zb here, so both are finite
        return za - zb <= max(atol, rtol * za)
    return False


@njit(inline="always", fastmath=False, cache=True)
def _tied(x, y, rtol, atol):
    # a neighbour's depths tie, or it is not opaque with depth in both (NaN)
    if x != x or y != y:
        return True
    return abs(x - y) <= max(atol, rtol * max(x, y))


@njit(inline="always", fastmath=False, cache=True)
def _slope(zm, z0, zp):
    # NaN marks a neighbour that is not opaque or has no depth
    vm = zm == zm
    vp = zp == zp
    if vm and vp:
        dm = z0 - zm
        dp = zp - z0
        adm = abs(dm)
        adp = abs(dp)
        if (
            dm * dp > 0
            and adp <= SLOPE_AGREEMENT * adm
            and adm <= SLOPE_AGREEMENT * adp
        ):
            return 0.5 * (dm + dp)
        # a crease or a depth edge on one side: the gentler side
        return dp if adp < adm else dm
    if vp:
        return zp - z0
    if vm:
        return z0 - zm
    return 0.0


@njit(inline="always", fastmath=False, cache=True)
def _area_below(c0, a, b):
    # area of {c0 + a x + b y < 0} in [-1/2, 1/2]^2: the CDF of a sum of two
    # uniform variables (a corner triangle, then a trapezoid band)
    a = abs(a)
    b = abs(b)
    hi = max(a, b)
    lo = min(a, b)
    u = 0.5 * (hi + lo) - abs(c0)
    if u <= 0.0:
        h = 0.0
    elif u <= lo:
        h = u * u / (2.0 * hi * lo)
    else:
        h = (u - 0.5 * lo) / hi
    if hi == 0.0 and c0 == 0.0:
        h = 0.5
    h = min(h, 0.5)
    return 1.0 - h if c0 < 0 else h


@njit(inline="always", fastmath=False, cache=True)
def _fill_front(za, zb, r, buf, has, rtol, atol, zeroisinf):
    # point depth test of row r (clamped: edge replication), halo replicated;
    # `has` marks samples where either layer has depth
    h, w = za.shape
    rr = min(max(r, 0), h - 1)
    for c in range(w):
        a = _zval(za[rr, c], zeroisinf)
        b = _zval(zb[rr, c], zeroisinf)
        d = a < np.inf or b < np.inf
        has[c + 1] = 1.0 if d else 0.0
        buf[c + 1] = 1.0 if (d and _front(a, b, rtol, atol)) else 0.0
    buf[0] = buf[1]
    buf[w + 1] = buf[w]
    has[0] = has[1]
    has[w + 1] = has[w]


@njit(inline="always", fastmath=False, cache=True)
def _store(A, B, out, zout, r, c, beta, a0, b0, zeroisinf):
    aa = np.float64(A[r, c, 3])
    ab = np.float64(B[r, c, 3])
    # beta (A over B) + (1 - beta) (B over A), collected per input
    ka = 1.0 - (1.0 - beta) * min(max(ab, 0.0), 1.0)
    kb = 1.0 - beta * min(max(aa, 0.0), 1.0)
    # a layer with weight 0 is hidden and not read: a NaN or inf colour behind
    # an opaque pixel stays out (0 * inf is NaN), and -0.0 stays -0.0
    for ch in range(4):
        if kb == 0.0:
            out[r, c, ch] = ka * np.float64(A[r, c, ch])
        elif ka == 0.0:
            out[r, c, ch] = kb * np.float64(B[r, c, ch])
        else:
            out[r, c, ch] = ka * np.float64(A[r, c, ch]) + kb * np.float64(B[r, c, ch])
    # nearest depth among the layers that cover the pixel
    if aa > 0 and ab > 0:
        zo = min(a0, b0)
    elif aa > 0:
        zo = a0
    elif ab > 0:
        zo = b0
    else:
        zo = min(a0, b0)
    if zeroisinf and zo == np.inf:
        zo = 0.0
    zout[r, c] = zo


@njit(inline="always", fastmath=False, cache=True)
def _opaque_at(z, rgba, r, c, zeroisinf):
    # depth of pixel (r, c) where the layer is opaque with depth, else NaN
    h, w = z.shape
    if r < 0 or r >= h or c < 0 or c >= w:
        return np.nan
    v = _zval(z[r, c], zeroisinf)
    if v < np.inf and rgba[r, c, 3] >= OPAQUE_ALPHA:
        return v
    return np.nan


@njit(parallel=True, fastmath=False, cache=True)
def zcomp_auto(
    A, za, B, zb, out, zout, beta_out, write_beta,
    rtol, atol, k, shift, zeroisinf, neg, nblk,
):  # fmt: skip
    """The sub-pixel crossing estimate (mode 3 of :func:`zcomp`), specialised.

    Most pixels lie far from any crossing; a bound on the slopes from the raw
    neighbour depths finds them without the validity tests, which run only
    near a crossing.
    """
    h, w = za.shape
    margin = k + abs(shift) + 0.5
    for r in prange(h):
        rm = max(r - 1, 0)
        rp = min(r + 1, h - 1)
        nega = 0
        negb = 0
        for c in range(w):
            cm = max(c - 1, 0)
            cp = min(c + 1, w - 1)
            ra = np.float64(za[r, c])
            rb = np.float64(zb[r, c])
            nega += ra < 0
            negb += rb < 0
            a0 = _zval(ra, zeroisinf)
            b0 = _zval(rb, zeroisinf)
            beta = 1.0 if _front(a0, b0, rtol, atol) else 0.0
            # s bounds the sizes of the slopes the estimate can use (raw
            # neighbour depths: NaN or inf if one is missing, larger if one
            # is not opaque): |f0 - d| <= (k + |shift|) s, |fx| + |fy| <= s,
            # so beyond this margin the crossing misses the pixel and the
            # estimate is exactly the point test: skip it
            s = abs(za[r, cp] - ra) + abs(ra - za[r, cm])
            s += abs(za[rp, c] - ra) + abs(ra - za[rm, c])
            s += abs(zb[r, cp] - rb) + abs(rb - zb[r, cm])
            s += abs(zb[rp, c] - rb) + abs(rb - zb[rm, c])
            tol = max(atol, rtol * max(a0, b0))
            near = not (abs(a0 - b0) > tol + margin * s)
            if near and a0 < np.inf and b0 < np.inf:
                near = A[r, c, 3] >= OPAQUE_ALPHA and B[r, c, 3] >= OPAQUE_ALPHA
            else:
                near = False
            if near:
                # both layers opaque with depth: the crossing estimate
                al = _opaque_at(za, A, r, c - 1, zeroisinf)
                ar = _opaque_at(za, A, r, c + 1, zeroisinf)
                au = _opaque_at(za, A, r - 1, c, zeroisinf)
                ad = _opaque_at(za, A, r + 1, c, zeroisinf)
                bl = _opaque_at(zb, B, r, c - 1, zeroisinf)
                br = _opaque_at(zb, B, r, c + 1, zeroisinf)
                bu = _opaque_at(zb, B, r - 1, c, zeroisinf)
                bd = _opaque_at(zb, B, r + 1, c, zeroisinf)
                gax = _slope(al, a0, ar)
                gay = _slope(au, a0, ad)
                gbx = _slope(bl, b0, br)
                gby = _slope(bu, b0, bd)
                fx = gax - gbx
                fy = gay - gby
                # centre depths from the footprint minima
                f0 = (a0 + k * (abs(gax) + abs(gay))) - (b0 + k * (abs(gbx) + abs(gby)))
                f0 += shift * (fx + fy)
                # the pixel ties where its depths and its neighbours' tie (the
                # slopes of f are then rounding noise): A wins
                whole = abs(a0 - b0) <= tol
                whole = (
                    whole and _tied(al, bl, rtol, atol) and _tied(ar, br, rtol, atol)
                )
                whole = (
                    whole and _tied(au, bu, rtol, atol) and _tied(ad, bd, rtol, atol)
                )
                if whole:
                    beta = 1.0
                else:
                    e = _area_below(f0, fx, fy)
                    if e == e:  # overflowing slopes keep the point test
                        beta = e
            if write_beta:
                beta_out[r, c] = beta
            _store(A, B, out, zout, r, c, beta, a0, b0, zeroisinf)
        neg[r, 0] = nega
        neg[r, 1] = negb


@njit(parallel=True, fastmath=False, cache=True)
def zcomp(
    mode, A, za, B, zb, out, zout, beta_out, write_beta,
    rtol, atol, k, shift, zeroisinf, neg, nblk,
):  # fmt: skip
    """Depth composite of A and B into `out`, `zout` (see reshadow.composite).

    mode: 0 point test, 1 Duff's corner triangles, 2 the thesis' nine
    regions (the sub-pixel crossing estimate is :func:`zcomp_auto`). `neg`
    (H, 2) receives the per-row counts of negative depths of A and B.
    """
    h, w = za.shape
    for blk in prange(nblk):
        r0 = blk * h // nblk
        r1 = (blk + 1) * h // nblk
        # rolling row buffers: previous, current, next row
        # (front flags and has-depth flags)
        pa = np.empty(w + 2)
        ca = np.empty(w + 2)
        na = np.empty(w + 2)
        pd = np.empty(w + 2)
        cd = np.empty(w + 2)
        nd = np.empty(w + 2)
        if mode == 1:
            _fill_front(za, zb, r0, ca, cd, rtol, atol, zeroisinf)
        elif mode == 2:
            _fill_front(za, zb, r0 - 1, pa, pd, rtol, atol, zeroisinf)
            _fill_front(za, zb, r0, ca, cd, rtol, atol, zeroisinf)
        for r in range(r0, r1):
            if mode == 1 or mode == 2:
                _fill_front(za, zb, r + 1, na, nd, rtol, atol, zeroisinf)
            nega = 0
            negb = 0
            for c in range(w):
                ra = np.float64(za[r, c])
                rb = np.float64(zb[r, c])
                if ra < 0:
                    nega += 1
                if rb < 0:
                    negb += 1
                a0 = _zval(ra, zeroisinf)
                b0 = _zval(rb, zeroisinf)
                beta = 1.0 if _front(a0, b0, rtol, atol) else 0.0
                if mode == 1:
                    # the samples where some layer has depth share the pixel
                    n = ca[c + 1] + ca[c + 2] + na[c + 1] + na[c + 2]
                    m = cd[c + 1] + cd[c + 2] + nd[c + 1] + nd[c + 2]
                    if m > 0:
                        beta = n / m
                elif mode == 2:
                    n = pa[c] + pa[c + 1] + pa[c + 2] + ca[c] + ca[c + 1]
                    n += ca[c + 2] + na[c] + na[c + 1] + na[c + 2]
                    m = pd[c] + pd[c + 1] + pd[c + 2] + cd[c] + cd[c + 1]
                    m += cd[c + 2] + nd[c] + nd[c + 1] + nd[c + 2]
                    if m > 0:
                        beta = n / m
                if write_beta:
                    beta_out[r, c] = beta
                _store(A, B, out, zout, r, c, beta, a0, b0, zeroisinf)
            neg[r, 0] = nega
            neg[r, 1] = negb
            # roll the buffers down one row
            pa, ca, na = ca, na, pa
            pd, cd, nd = cd, nd, pd
