"""Porter–Duff operators and depth compositing (Duff 1985; the thesis, ch. 3).

Images are premultiplied RGBA arrays of shape (M, N, 4) and depth arrays of
shape (M, N), +inf (or NaN) where a layer has no depth.

Porter–Duff
-----------
Every operator of the thesis' figure 2.1 (from Porter and Duff 1984) is
``out = F_A * A + F_B * B`` on all four premultiplied channels, where ``F_A``
depends only on B's alpha and ``F_B`` only on A's. :data:`PORTER_DUFF` holds
each as two pairs ``(p, q)`` meaning ``F_A = p + q * alpha_B`` and
``F_B = p + q * alpha_A``.

Depth compositing
-----------------
Duff's composite mixes the two ways of stacking the layers,
``out = beta * (A over B) + (1 - beta) * (B over A)``, where ``beta`` is the
fraction of the pixel in which A is the nearer. The filters differ only in
how they estimate ``beta``:

``'none'``
    Point test: beta is 1 where A is nearer (or tied), else 0. This is
    ``oiiotool --zover`` / ``ImageBufAlgo.zover``.
``'corner'``
    Duff's four triangles for corner-sampled images (thesis fig. 3.1): the
    pixel's own sample and the ones to its right, below and diagonally below
    (edge-replicated at the border; rows grow downwards here, so Duff's
    "lower-left" corner is the upper-left one) each rule a quarter of the
    pixel.
``'center'``
    The thesis' nine equal regions for centre-sampled images (section 3.1,
    fig. 3.2): the pixel and its eight neighbours each rule a ninth. (The
    figure's caption says eight areas; the text, and this code, nine.)
``'auto'`` (the default)
    The exact area of the half-plane where A is nearer, from the linearised
    depth difference ``f = z_A - z_B`` inside the pixel, wherever both layers
    are opaque; the point test elsewhere (see below).

In both thesis filters a sample where neither layer has depth is left out of
the count (the thesis stores no depth as the largest value, so such samples
tie and would count for A, making the result depend on the order).

Why not the thesis' filters by default: both count whole neighbours, so they
blur the coverage over three pixels across an interpenetration line (each
pixel there gets a ninth-quantised beta no matter where the line lies), and at
a silhouette they count a neighbour where the other layer has no depth as
"A in front" although alpha already carries the coverage there, which mixes
the layers in the wrong order. On antialiased layers they are barely better
than the point test at interpenetrations and worse at silhouettes
(``examples/composite_edges.py`` measures it).

The ``'auto'`` estimate. The contract stores the *minimum* depth of each
pixel's sub-samples (thesis section 3.2), which on a tilted surface lies at the
footprint's nearest corner, half a pixel per axis from the centre. Each
layer's slopes come from central differences of its depth (robust to the
constant offset of the minimum); the centre depth is then
``z_c = z_min + 0.5 * (|dz/dx| + |dz/dy|)`` (``(n - 1) / (2n)`` instead of
0.5 when the caller gives the ``n x n`` stratified grid, `supersample`).
Without this correction the two layers' different offsets shift the
estimated crossing by up to a pixel and the estimate is only ~40% better than
the point test; with it, crossings of flat surfaces come out nearly exact.
With ``f0 = z_cA - z_cB`` and the slope ``(fx, fy)`` of ``f``, beta is the
area of ``{f0 + fx x + fy y < 0}`` within the unit square, in closed form
(the CDF of a sum of two uniform variables).
Neighbours that are not opaque or have no depth in a layer are left out of
its slopes (one-sided differences, or zero), and where the two one-sided
differences disagree (a crease or another object's edge) the gentler one is
used. Partly covered pixels keep the point test: there alpha already carries
the coverage, and the minimum depth belongs to the covered part only.

Ties (thesis section 3.3): two depths equal within ``max(TIE_ATOL, TIE_RTOL *
max(zA, zB))`` are a tie, and the first image (A) wins, as in Duff and OIIO.
For ``'auto'``, a pixel ties when its depths and those of its opaque
neighbours tie (then the slopes of ``f`` are rounding noise): an image
composited with itself, or with a copy of itself at slightly different
precision, is A over A. A crossing that passes exactly through a pixel's
sample still blends (its neighbours do not tie), as the thesis wants. Apart
from ties the result does not depend on the order of A and B, for every filter
(the thesis claims this for its filters; it holds only apart from ties).

Known limits of ``'auto'``: where a crease of one layer (a box edge) or the
limb of a curved surface lies in the crossing pixel, the linear model is
wrong and the estimate is no better than the point test there; partly
covered pixels get the point test.

Engines. ``'numba'`` runs fused kernels (one pass, all threads): the fastest
once compiled, but importing numba and loading its cached kernels costs about
a second per process. ``'sparse'`` needs only numpy and gives the same numbers
bit for bit, for 'auto' and 'none': almost every pixel is a plain point-test
composite, and the kernel's float64 arithmetic can differ from it only where
the crossing estimate may blend, at near-ties, NaN or zero-as-none depths and
where a winner is partly covered (``A + (1 - alpha) B`` then rounds
differently). Those pixels are found by tiles (8 x 8): from each tile's depth
range and its neighbours' the kernel's own skip test (``|zA - zB| > tol +
margin * s``, with ``s`` the sum of eight neighbour differences, each at most
a layer's range over the tile and its neighbours, plus a slack of
``_CULL_SLACK`` for float32 rounding) rules whole tiles out; in the others the
test runs per pixel, and the kernel's arithmetic, vectorised, at the few that
pass. ``'numpy'`` is the plain reference of every filter (slow). ``'auto'``
takes numba when its kernels are loaded in the process already, and 'sparse'
otherwise, until the pixels composited without numba in the process reach
:data:`AUTO_SPARSE_PIXELS` (numba's start-up then pays for itself: a ski
rental, never more than twice the better choice); the neighbour-counting
filters ('corner', 'center') have no sparse form and take numba.
:func:`zover_fixes` is the same selection for a caller that assembles the
point test's result itself (the nearer layer's pixel, copied) and patches the
few pixels.

Differences from OIIO's ``zover``: NaN depth is "no depth" on either side
(``zover`` compares NaN as false, so a NaN depth loses when it comes first and
wins when it comes second); output depth is the nearest depth of the layers
that cover the pixel (alpha > 0), or the nearer of the two when neither does
(``zover`` then returns the second image's); no-depth output is +inf, or 0
when `zeroisinf` (as ``zover`` leaves it); a layer of weight 0 (behind an
opaque pixel) is not read, so a NaN or inf colour there does not leak and a
-0.0 of the front stays -0.0 (``zover`` computes ``front + 0 * back``).
"""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Sequence
from typing import Literal

import numpy as np

from ._constants import (
    MIN_DEPTH_OFFSET,
    OPAQUE_ALPHA,
    SLOPE_AGREEMENT,
    TIE_ATOL,
    TIE_RTOL,
)
from ._instrument import count
from ._log import debug
from ._validation import float_type, validate_method
from .errors import NegativeDepthError

__all__ = [
    "PORTER_DUFF",
    "PORTER_DUFF_OPS",
    "PORTER_DUFF_ALIASES",
    "porter_duff",
    "clear",
    "copy_a",
    "copy_b",
    "over",
    "under",
    "in_",
    "mask",
    "out_",
    "stencil",
    "atop",
    "under_atop",
    "xor",
    "ZFILTERS",
    "ENGINES",
    "AUTO_SPARSE_PIXELS",
    "zcomposite",
    "zcomposite_many",
    "zcoverage",
    "zover_fixes",
]


# ---------------------------------------------------------------------------
# Porter–Duff

#: The twelve operators of the thesis' figure 2.1: name -> ((p_A, q_A),
#: (p_B, q_B)) with ``F_A = p_A + q_A * alpha_B`` and
#: ``F_B = p_B + q_B * alpha_A``. Names follow Nuke's Merge node where it has
#: one ('under' = B over A, 'mask' = B in A, 'stencil' = B out A).
PORTER_DUFF: dict[str, tuple[tuple[int, int], tuple[int, int]]] = {
    "clear": ((0, 0), (0, 0)),  # 0
    "a": ((1, 0), (0, 0)),  # A
    "b": ((0, 0), (1, 0)),  # B
    "over": ((1, 0), (1, -1)),  # A over B
    "under": ((1, -1), (1, 0)),  # B over A
    "in": ((0, 1), (0, 0)),  # A in B
    "mask": ((0, 0), (0, 1)),  # B in A
    "out": ((1, -1), (0, 0)),  # A out B
    "stencil": ((0, 0), (1, -1)),  # B out A
    "atop": ((0, 1), (1, -1)),  # A atop B
    "under_atop": ((1, -1), (0, 1)),  # B atop A
    "xor": ((1, -1), (1, -1)),  # A xor B
}

#: Operator names, in the order of the thesis' figure 2.1.
PORTER_DUFF_OPS: tuple[str, ...] = tuple(PORTER_DUFF)

#: Other accepted spellings (the figure's own wording, and Nuke's 'copy').
PORTER_DUFF_ALIASES: dict[str, str] = {
    "copy": "a",
    "a_over_b": "over",
    "b_over_a": "under",
    "a_in_b": "in",
    "b_in_a": "mask",
    "a_out_b": "out",
    "b_out_a": "stencil",
    "a_atop_b": "atop",
    "b_atop_a": "under_atop",
    "a_xor_b": "xor",
}


def _as_rgba(rgba, name: str) -> np.ndarray:
    """Premultiplied RGBA (M, N, 4) as float; integers scale to [0, 1]."""
    arr = np.asarray(rgba)
    if arr.ndim != 3 or arr.shape[2] != 4 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(
            f"`{name}` must be a non-empty array of shape (M, N, 4), "
            f"got shape {arr.shape}"
        )
    if np.issubdtype(arr.dtype, np.integer):
        # integer pixels are fixed point, as OIIO reads them: max value = 1.0
        return arr.astype(np.float32) / np.float32(np.iinfo(arr.dtype).max)
    if not np.issubdtype(arr.dtype, np.floating):
        raise TypeError(f"`{name}` must be numeric, got dtype {arr.dtype}")
    return arr.astype(float_type(arr.dtype), copy=False)


def _check_out(out, shape, dtype, name="out") -> np.ndarray | None:
    if out is None:
        return None
    if not isinstance(out, np.ndarray) or out.shape != shape or out.dtype != dtype:
        got = (
            f"{out.shape} {out.dtype}"
            if isinstance(out, np.ndarray)
            else type(out).__name__
        )
        raise ValueError(
            f"`{name}` must be an ndarray of shape {shape} and dtype "
            f"{np.dtype(dtype)}, got {got}"
        )
    if not out.flags.c_contiguous or not out.flags.writeable:
        raise ValueError(f"`{name}` must be a writeable C-contiguous array")
    return out


def porter_duff(op: str, a, b, *, out: np.ndarray | None = None) -> np.ndarray:
    """Composite two premultiplied RGBA images with a Porter–Duff operator.

    Parameters
    ----------
    op : str
        One of :data:`PORTER_DUFF_OPS` ('clear', 'a', 'b', 'over', 'under',
        'in', 'mask', 'out', 'stencil', 'atop', 'under_atop', 'xor') or an
        alias from :data:`PORTER_DUFF_ALIASES` ('b_over_a', 'b_in_a', ...).
    a, b : array_like of shape (M, N, 4)
        Premultiplied RGBA. Integer arrays are fixed point (max = 1).
    out : ndarray of shape (M, N, 4), optional
        Where to write the result (may be `a` or `b`); its dtype must be the
        result's.

    Returns
    -------
    out : ndarray of shape (M, N, 4)
        ``F_A * a + F_B * b`` (float32, or float64 for float64 input). Alpha
        in the factors is clipped to [0, 1], as OIIO's ``over`` does.

    Raises
    ------
    ValueError
        For an unknown `op`, mismatched shapes or a wrong `out`.

    Examples
    --------
    >>> import numpy as np
    >>> red = np.array([[[0.5, 0, 0, 0.5]]]); grey = np.array([[[0.2, 0.2, 0.2, 1]]])
    >>> porter_duff("over", red, grey)[0, 0].tolist()
    [0.6, 0.1, 0.1, 1.0]
    """
    name = PORTER_DUFF_ALIASES.get(op, op)
    validate_method(name, PORTER_DUFF_OPS + tuple(PORTER_DUFF_ALIASES), "op")
    a = _as_rgba(a, "a")
    b = _as_rgba(b, "b")
    if a.shape != b.shape:
        raise ValueError(
            f"`a` and `b` must have the same shape, got {a.shape} and {b.shape}"
        )
    dtype = np.result_type(a.dtype, b.dtype)
    out = _check_out(out, a.shape, dtype)
    (pa, qa), (pb, qb) = PORTER_DUFF[name]
    # Factors from the other image's clipped alpha (fig. 2.1), one per pixel
    fa = pa + qa * np.clip(b[..., 3:4], 0, 1).astype(dtype)
    fb = pb + qb * np.clip(a[..., 3:4], 0, 1).astype(dtype)
    if out is None:
        out = np.empty(a.shape, dtype)
    # fa and fb are computed before out is written, so out may alias a or b
    np.multiply(fa, a, out=out)
    out += fb * b
    return out


def _named(op: str, doc: str):
    def f(a, b, *, out=None):
        return porter_duff(op, a, b, out=out)

    f.__name__ = f.__qualname__ = {
        "in": "in_",
        "out": "out_",
        "a": "copy_a",
        "b": "copy_b",
    }.get(op, op)
    f.__doc__ = (
        f"{doc} (Porter–Duff '{op}').\n\n"
        "Parameters\n----------\n"
        "a, b : array_like of shape (M, N, 4)\n    Premultiplied RGBA.\n"
        "out : ndarray of shape (M, N, 4), optional\n    Where to write the result.\n\n"
        "Returns\n-------\nout : ndarray of shape (M, N, 4)\n"
        "    See :func:`porter_duff`.\n"
    )
    return f


clear = _named("clear", "Transparent black")
copy_a = _named("a", "A alone")
copy_b = _named("b", "B alone")
over = _named("over", "A over B")
under = _named("under", "B over A")
in_ = _named("in", "The part of A inside B")
mask = _named("mask", "The part of B inside A (B in A)")
out_ = _named("out", "The part of A outside B")
stencil = _named("stencil", "The part of B outside A (B out A)")
atop = _named("atop", "A atop B")
under_atop = _named("under_atop", "B atop A")
xor = _named("xor", "A xor B")

# ---------------------------------------------------------------------------
# Depth compositing: input preparation

#: Depth-composite filters (see the module docstring).
ZFILTERS = ("auto", "none", "corner", "center")
_MODE = {"none": 0, "corner": 1, "center": 2, "auto": 3}
_DEPTH_RULES = ("min", "point")
_SAMPLINGS = ("center", "corner")


def _as_depth(z, shape, name: str) -> np.ndarray:
    arr = np.asarray(z)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if arr.ndim != 2 or arr.size == 0:
        raise ValueError(
            f"`{name}` must be a non-empty 2-D array of shape (M, N), "
            f"got shape {arr.shape}"
        )
    if arr.shape != shape:
        raise ValueError(
            f"`{name}` has shape {arr.shape}, expected {shape} to match the rgba"
        )
    if not (
        np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)
    ):
        raise TypeError(f"`{name}` must be numeric, got dtype {arr.dtype}")
    return arr


def _tolerances(epsilon) -> tuple[float, float]:
    """(rtol, atol) of the tie test from the `epsilon` argument."""
    if epsilon is None:
        return TIE_RTOL, TIE_ATOL
    if np.ndim(epsilon) == 0:
        eps = float(epsilon)
        rtol = 0.0
        atol = eps
    else:
        if len(epsilon) != 2:
            raise ValueError(
                f"`epsilon` must be a float or an (rtol, atol) pair, got {epsilon!r}"
            )
        rtol, atol = (float(e) for e in epsilon)
    if not (np.isfinite(rtol) and np.isfinite(atol) and rtol >= 0 and atol >= 0):
        raise ValueError(f"`epsilon` must be finite and >= 0, got {epsilon!r}")
    return rtol, atol


def _prepare(a_rgba, a_z, b_rgba, b_z):
    A = _as_rgba(a_rgba, "a_rgba")
    B = _as_rgba(b_rgba, "b_rgba")
    if A.shape != B.shape:
        raise ValueError(
            "`a_rgba` and `b_rgba` must have the same shape, "
            f"got {A.shape} and {B.shape}"
        )
    shape = A.shape[:2]
    za = _as_depth(a_z, shape, "a_z")
    zb = _as_depth(b_z, shape, "b_z")
    cdtype = np.result_type(A.dtype, B.dtype)
    zdtype = np.result_type(float_type(za.dtype), float_type(zb.dtype))
    return A, za, B, zb, cdtype, zdtype


# ---------------------------------------------------------------------------
# numpy reference path (clear, vectorised; the numba kernels mirror it)


def _clean_z_np(z, zeroisinf):
    z = np.array(z, dtype=np.float64)
    z[np.isnan(z)] = np.inf
    if zeroisinf:
        z[z == 0] = np.inf
    return z


def _tie_np(za, zb, rtol, atol):
    """Depths equal within the tolerance (no depth ties with no depth)."""
    with np.errstate(invalid="ignore"):
        both = np.isfinite(za) & np.isfinite(zb)
        tol = np.maximum(atol, rtol * np.maximum(za, zb))
        return (za == zb) | (both & (np.abs(za - zb) <= tol))


def _front_np(za, zb, rtol, atol):
    """A nearer than B, or tied with it (then the first image wins)."""
    return (za < zb) | _tie_np(za, zb, rtol, atol)


def _slopes_np(z, valid):
    """Per-axis depth slopes (d/dcol, d/drow) from valid neighbours only."""
    h, w = z.shape
    pz = np.pad(np.where(valid, z, 0.0), 1)
    pv = np.pad(valid, 1)
    r = SLOPE_AGREEMENT
    out = []
    for dr, dc in ((0, 1), (1, 0)):
        zp = pz[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]
        vp = pv[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]
        zm = pz[1 - dr : 1 - dr + h, 1 - dc : 1 - dc + w]
        vm = pv[1 - dr : 1 - dr + h, 1 - dc : 1 - dc + w]
        z0 = np.where(valid, z, 0.0)
        dp = zp - z0
        dm = z0 - zm
        # smooth: same sign, ratio within [1/r, r] -> central difference
        agree = (
            (dp * dm > 0)
            & (np.abs(dp) <= r * np.abs(dm))
            & (np.abs(dm) <= r * np.abs(dp))
        )
        gentle = np.where(np.abs(dp) < np.abs(dm), dp, dm)
        both = np.where(agree, 0.5 * (dp + dm), gentle)
        g = np.where(vp & vm, both, np.where(vp, dp, np.where(vm, dm, 0.0)))
        out.append(g)
    return out


def _area_below_np(c, a, b):
    """Area of {c + a x + b y < 0} within the square [-1/2, 1/2]^2."""
    a = np.abs(a)
    b = np.abs(b)
    hi = np.maximum(a, b)
    lo = np.minimum(a, b)
    neg = c < 0
    u = 0.5 * (hi + lo) - np.abs(c)  # distance of the line into the square
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        corner = u * u / (2.0 * hi * lo)  # triangle cut off a corner
        band = (u - 0.5 * lo) / hi  # trapezoid across the square
        h = np.where(u <= 0, 0.0, np.where(u <= lo, corner, band))
    h = np.where((hi == 0) & (c == 0), 0.5, h)
    h = np.minimum(h, 0.5)
    return np.where(neg, 1.0 - h, h)


def _beta_np(A, za, B, zb, mode, rtol, atol, k, shift):
    h, w = za.shape
    if mode == 0:
        return _front_np(za, zb, rtol, atol).astype(np.float64)
    point = _front_np(za, zb, rtol, atol).astype(np.float64)
    if mode in (1, 2):
        # corner: own sample, right, below, diagonal; center: the 3x3
        # neighbourhood; edge-replicated. Samples where neither layer has
        # depth are left out (else they would count for A, as ties)
        lo, hi = (0, 1) if mode == 1 else (1, 1)
        pa = np.pad(za, ((lo, hi), (lo, hi)), mode="edge")
        pb = np.pad(zb, ((lo, hi), (lo, hi)), mode="edge")
        n = np.zeros((h, w))
        m = np.zeros((h, w))
        for i in range(lo + hi + 1):
            for j in range(lo + hi + 1):
                sa, sb = pa[i : i + h, j : j + w], pb[i : i + h, j : j + w]
                has = np.isfinite(sa) | np.isfinite(sb)
                n += has & _front_np(sa, sb, rtol, atol)
                m += has
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(m > 0, n / m, point)
    # auto: point test, refined where both layers are opaque
    va = np.isfinite(za) & (A[..., 3] >= OPAQUE_ALPHA)
    vb = np.isfinite(zb) & (B[..., 3] >= OPAQUE_ALPHA)
    gax, gay = _slopes_np(za, va)
    gbx, gby = _slopes_np(zb, vb)
    use = va & vb
    with np.errstate(invalid="ignore", over="ignore"):
        zca = np.where(use, za, 0.0) + k * (np.abs(gax) + np.abs(gay))
        zcb = np.where(use, zb, 0.0) + k * (np.abs(gbx) + np.abs(gby))
        fx = gax - gbx
        fy = gay - gby
        f0 = zca - zcb + shift * (fx + fy)
        # the pixel ties where its depths and its neighbours' tie (the slopes
        # of f are then rounding noise): A wins
        tie = np.pad(use & _tie_np(za, zb, rtol, atol), 1)
        nb = np.pad(use, 1)
        whole = tie[1:-1, 1:-1].copy()
        for i, j in ((0, 1), (2, 1), (1, 0), (1, 2)):
            whole &= tie[i : i + h, j : j + w] | ~nb[i : i + h, j : j + w]
        beta = np.where(whole, 1.0, _area_below_np(f0, fx, fy))
    use &= np.isfinite(beta)
    return np.where(use, beta, point)


def _mix_np(A, B, beta, dtype):
    aa = np.clip(A[..., 3:4], 0, 1).astype(np.float64)
    ab = np.clip(B[..., 3:4], 0, 1).astype(np.float64)
    b = beta[..., None]
    # beta (A over B) + (1 - beta) (B over A), collected per input
    ka = 1.0 - (1.0 - b) * ab
    kb = 1.0 - b * aa
    return _weighted_sum(ka, A, kb, B).astype(dtype)


def _weighted_sum(ka, A, kb, B):
    """``ka A + kb B`` in float64, a term of weight 0 left out (the hidden
    layer is not read: 0 * inf would be NaN, and -0.0 + 0 turns into +0.0)."""
    A = np.asarray(A, np.float64)
    B = np.asarray(B, np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        out = ka * A + kb * B
        np.copyto(out, ka * A, where=kb == 0)
        np.copyto(out, kb * B, where=ka == 0)
    return out


def _zout_np(A, za, B, zb, zeroisinf, dtype):
    ca = A[..., 3] > 0
    cb = B[..., 3] > 0
    zmin = np.minimum(za, zb)
    z = np.where(ca & cb, zmin, np.where(ca, za, np.where(cb, zb, zmin)))
    if zeroisinf:
        z[np.isinf(z)] = 0
    return z.astype(dtype)


# ---------------------------------------------------------------------------
# numba kernels (fused: one pass reads each input once and writes the output)


def _kernels():
    """The numba kernels, compiled (or loaded from cache) on first use."""
    from . import _composite_numba

    return _composite_numba


#: Engines of :func:`zcomposite`.
ENGINES = ("auto", "numba", "sparse", "numpy")

#: Pixels the 'auto' engine composites without numba in one process before it
#: pays numba's start-up: importing numba and loading the cached kernels
#: (~1.2 s) costs about as much as the sparse engine's extra time over the
#: fused kernels (~45 ns a pixel) on this many pixels, about 12 frames of
#: 1080p (``examples/bench_composite.py`` measures both per pixel). Renting
#: until the rent paid equals the price of buying spends at most twice the
#: better of the two choices, whatever the number of calls.
AUTO_SPARSE_PIXELS = 25_000_000

_state = {"uncompiled_pixels": 0}


def _auto_engine(mode: int, npix: int) -> str:
    """The engine 'auto' picks for one call of `npix` pixels (see zcomposite)."""
    if "reshadow._composite_numba" in sys.modules:
        return "numba"  # compiled and loaded already: the fastest
    if not _have_numba():
        return "sparse"
    if mode in (1, 2):
        return "numba"  # no sparse form: the numpy reference is far slower
    if _state["uncompiled_pixels"] + npix > AUTO_SPARSE_PIXELS:
        return "numba"
    return "sparse"


def _have_numba() -> bool:
    # find_spec does not import: importing numba alone costs ~0.5 s
    return importlib.util.find_spec("numba") is not None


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
    :func:`reshadow._composite_numba.zcomp_auto` (mode 3) or the point test of
    :func:`reshadow._composite_numba.zcomp` (mode 0), vectorised over the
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
    h, w = za.shape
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
    if out_z is None:
        out_z = zo
    else:
        out_z[...] = zo
    if out_rgba is None:
        out_rgba = np.empty(A.shape, cdtype)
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
    # scatter the exact pixels back
    out_rgba[r, c] = rgba_i
    out_z[r, c] = z_i
    if want_beta:
        beta[r, c] = beta_i
    return out_rgba, out_z, beta


# ---------------------------------------------------------------------------
# public depth composite


def _settings(filter, epsilon, sampling, depth_rule, supersample):
    """(mode, rtol, atol, k, shift) of the kernels from the public options."""
    filter = validate_method(filter, ZFILTERS, "filter")
    sampling = validate_method(
        "center" if sampling is None else sampling, _SAMPLINGS, "sampling"
    )
    depth_rule = validate_method(depth_rule, _DEPTH_RULES, "depth_rule")
    rtol, atol = _tolerances(epsilon)
    # centre of the pixel's footprint relative to its depth: the minimum sits
    # half a pixel per axis towards the nearest corner; a point sample at the
    # pixel's corner (Duff) sits half a pixel before the centre on each axis
    if supersample is None:
        k = MIN_DEPTH_OFFSET
    elif (
        isinstance(supersample, (int, np.integer))
        and not isinstance(supersample, bool)
        and supersample >= 1
    ):
        # an n x n stratified grid's outermost samples: (n - 1) / (2n)
        k = (supersample - 1) / (2.0 * supersample)
    else:
        raise ValueError(f"`supersample` must be an integer >= 1, got {supersample!r}")
    k = k if depth_rule == "min" else 0.0
    shift = 0.5 if (depth_rule == "point" and sampling == "corner") else 0.0
    return _MODE[filter], rtol, atol, k, shift


def zover_fixes(
    alpha_a,
    a_z,
    alpha_b,
    b_z,
    colours,
    *,
    filter: Literal["auto", "none"] = "auto",
    epsilon: float | tuple[float, float] | None = None,
    sampling: Literal["center", "corner"] | None = None,
    depth_rule: Literal["min", "point"] = "min",
    supersample: int | None = None,
    rows: tuple[int, int] | None = None,
):
    """The pixels where OIIO's ``zover`` differs from :func:`zcomposite`, fixed.

    The point test (the first image wins where its depth is smaller or
    equal; the winner's pixel, plus the other's where the winner covers
    nothing) equals ``zcomposite`` bit for bit except near crossings ('auto'
    blends there), at near-ties, NaN depths, partly covered pixels (a float32
    mix rounds twice) and where neither layer covers the pixel (``zover``
    keeps the farther depth). This finds those pixels from the alpha and
    depth planes alone and computes their values, so that a caller holding
    the images in OpenImageIO can copy the winners and patch a few pixels
    (``oiio_plugins.imagebufalgo`` does, strip by strip). ``ImageBufAlgo.zover``
    is that point test too, except that it reads the hidden layer behind an
    opaque pixel (``front + 0 * back``: a NaN or inf there comes out NaN, a
    -0.0 of the front as +0.0), which ``zcomposite`` leaves out.

    Parameters
    ----------
    alpha_a, alpha_b : array_like of shape (M, N)
        The layers' alpha.
    a_z, b_z : array_like of shape (M, N)
        Their depths (+inf or NaN: no depth).
    colours : callable
        ``colours(idx) -> (rgba_a, rgba_b)``: the two layers' premultiplied
        RGBA, shape (n, 4) each, at the flat pixel indices `idx` (row-major).
    filter : {'auto', 'none'}
    epsilon, sampling, depth_rule, supersample
        As for :func:`zcomposite`.
    rows : (int, int), optional
        Only the pixels of rows ``rows[0]:rows[1]`` (the others are their
        neighbours: a strip of a larger image with its halo); default all.

    Returns
    -------
    idx : ndarray of intp, shape (n,)
        Sorted flat indices of the pixels to replace.
    rgba : ndarray of float32, shape (n, 4)
    z : ndarray of float32, shape (n,)

    Raises
    ------
    ValueError
        For an unknown option or mismatched shapes.
    NegativeDepthError
        For negative depth (a ValueError naming the input and the count of
        its pixels with negative depth, halo rows included).
    """
    mode, rtol, atol, k, shift = _settings(
        filter, epsilon, sampling, depth_rule, supersample
    )
    if mode not in (0, 3):
        raise ValueError(f"`filter` must be 'auto' or 'none', got {filter!r}")
    arrays = []
    for name, x in (("alpha_a", alpha_a), ("a_z", a_z), ("alpha_b", alpha_b),
                    ("b_z", b_z)):  # fmt: skip
        x = np.asarray(x)
        if x.ndim != 2 or x.size == 0 or x.shape != np.shape(a_z):
            raise ValueError(
                f"`{name}` must be a non-empty 2-D array of shape "
                f"{np.shape(a_z)}, got shape {x.shape}"
            )
        arrays.append(x.astype(float_type(x.dtype), copy=False))
    aa, za, ab, zb = arrays
    idx, neg = _candidates(
        aa, za, ab, zb, mode, rtol, atol, k + abs(shift) + 0.5, False,
        zover_depth=True,
    )  # fmt: skip
    for name, n in (("a_z", neg[0]), ("b_z", neg[1])):
        if n:
            raise NegativeDepthError(name, n, argument=True)
    if rows is not None:
        w = za.shape[1]
        idx = idx[(idx >= rows[0] * w) & (idx < rows[1] * w)]
    count("composite_pixels", za.size)
    count("composite_exact_pixels", idx.size)
    if idx.size == 0:
        return idx, np.empty((0, 4), np.float32), np.empty(0, np.float32)
    idx = np.sort(idx)
    col_a, col_b = colours(idx)
    _, rgba, z = _exact_at(
        aa, za, ab, zb, idx, col_a, col_b, mode, rtol, atol, k, shift, False
    )
    return idx, rgba.astype(np.float32), z.astype(np.float32)


def _run(
    a_rgba,
    a_z,
    b_rgba,
    b_z,
    *,
    filter,
    epsilon,
    zeroisinf,
    sampling,
    depth_rule,
    supersample,
    out,
    engine,
    want_beta,
):
    engine = validate_method(engine, ENGINES, "engine")
    mode, rtol, atol, k, shift = _settings(
        filter, epsilon, sampling, depth_rule, supersample
    )
    A, za, B, zb, cdtype, zdtype = _prepare(a_rgba, a_z, b_rgba, b_z)
    shape = A.shape[:2]

    out_rgba, out_z = (None, None) if out is None else out
    out_rgba = _check_out(out_rgba, A.shape, cdtype, "out[0]")
    out_z = _check_out(out_z, shape, zdtype, "out[1]")
    if engine == "auto":
        engine = _auto_engine(mode, shape[0] * shape[1])
    if engine == "sparse" and mode in (1, 2):
        engine = "numpy"  # the neighbour-counting filters have no sparse form
    count("composite_pixels", shape[0] * shape[1])
    debug(
        __name__,
        "zcomposite: filter %s, engine %s, %dx%d",
        filter,
        engine,
        *shape[::-1],
    )

    if engine == "numpy":
        _state["uncompiled_pixels"] += shape[0] * shape[1]
        for name, z in (("a_z", za), ("b_z", zb)):
            with np.errstate(invalid="ignore"):
                neg = int(np.count_nonzero(np.asarray(z, np.float64) < 0))
            if neg:
                raise NegativeDepthError(name, neg, argument=True)
        za64 = _clean_z_np(za, zeroisinf)
        zb64 = _clean_z_np(zb, zeroisinf)
        beta = _beta_np(A, za64, B, zb64, mode, rtol, atol, k, shift)
        rgba = _mix_np(A, B, beta, cdtype)
        z = _zout_np(A, za64, B, zb64, zeroisinf, zdtype)
        if out_rgba is not None:
            out_rgba[...] = rgba
            rgba = out_rgba
        if out_z is not None:
            out_z[...] = z
            z = out_z
        return rgba, z, beta

    if engine == "sparse":
        _state["uncompiled_pixels"] += shape[0] * shape[1]
        A = np.asarray(A, dtype=cdtype)
        B = np.asarray(B, dtype=cdtype)
        za = np.asarray(za, dtype=zdtype)
        zb = np.asarray(zb, dtype=zdtype)
        for arr_out in (out_rgba, out_z):
            # the point-test pass writes `out` before the exact pass reads
            # the inputs' neighbours: an aliased input must be copied first
            if arr_out is not None and any(
                np.shares_memory(arr_out, x) for x in (A, B, za, zb)
            ):
                A, B, za, zb = A.copy(), B.copy(), za.copy(), zb.copy()
        return _sparse(
            A, za, B, zb, mode, rtol, atol, k, shift, zeroisinf,
            out_rgba, out_z, want_beta, np.dtype(cdtype), np.dtype(zdtype),
        )  # fmt: skip

    kernels = _kernels()
    A = np.ascontiguousarray(A, dtype=cdtype)
    B = np.ascontiguousarray(B, dtype=cdtype)
    za = np.ascontiguousarray(za, dtype=zdtype)
    zb = np.ascontiguousarray(zb, dtype=zdtype)
    if mode != 0:
        # filters read neighbours: an output that aliases an input would be
        # overwritten before its neighbours are read
        for arr_out in (out_rgba, out_z):
            if arr_out is None:
                continue
            if np.shares_memory(arr_out, A) or np.shares_memory(arr_out, B):
                A, B = A.copy(), B.copy()
            if np.shares_memory(arr_out, za) or np.shares_memory(arr_out, zb):
                za, zb = za.copy(), zb.copy()
    if out_rgba is None:
        out_rgba = np.empty(A.shape, cdtype)
    if out_z is None:
        out_z = np.empty(shape, zdtype)
    beta = np.empty(shape if want_beta else (1, 1), np.float64)
    neg = np.zeros((shape[0], 2), np.int64)
    nblk = kernels.nblocks(shape[0])
    args = (A, za, B, zb, out_rgba, out_z, beta, want_beta, rtol, atol, k, shift)
    if mode == 3:
        kernels.zcomp_auto(*args, bool(zeroisinf), neg, nblk)
    else:
        kernels.zcomp(mode, *args, bool(zeroisinf), neg, nblk)
    for name, n in (("a_z", int(neg[:, 0].sum())), ("b_z", int(neg[:, 1].sum()))):
        if n:
            raise NegativeDepthError(name, n, argument=True)
    return out_rgba, out_z, (beta if want_beta else None)


def zcomposite(
    a_rgba,
    a_z,
    b_rgba,
    b_z,
    *,
    filter: Literal["auto", "none", "corner", "center"] = "auto",
    epsilon: float | tuple[float, float] | None = None,
    zeroisinf: bool = False,
    sampling: Literal["center", "corner"] | None = None,
    depth_rule: Literal["min", "point"] = "min",
    supersample: int | None = None,
    out: tuple[np.ndarray | None, np.ndarray | None] | None = None,
    engine: Literal["auto", "numba", "sparse", "numpy"] = "auto",
) -> tuple[np.ndarray, np.ndarray]:
    """Composite two depth images: the nearer layer in front, pixel by pixel.

    ``out = beta (A over B) + (1 - beta) (B over A)``, with ``beta`` the
    fraction of each pixel where A is nearer, estimated by `filter` (see the
    module docstring).

    Parameters
    ----------
    a_rgba, b_rgba : array_like of shape (M, N, 4)
        Premultiplied RGBA (integers are fixed point, max = 1).
    a_z, b_z : array_like of shape (M, N)
        Depth; +inf or NaN where the layer has no depth (0 too when
        `zeroisinf`). Antialiased pixels hold the minimum depth of their
        sub-samples (the contract).
    filter : {'auto', 'none', 'corner', 'center'}
        'none' is the point test of ``oiiotool --zover``; 'corner' and
        'center' the thesis' filters (figs. 3.1, 3.2); 'auto' the sub-pixel
        crossing estimate.
    epsilon : float or (rtol, atol), optional
        Tie tolerance: depths within ``max(atol, rtol * max(zA, zB))`` tie and
        A wins. A float is an absolute tolerance (the thesis' epsilon) with no
        relative part. If None, ``(TIE_RTOL, TIE_ATOL)``.
    zeroisinf : bool
        Treat depth 0 as no depth, and write no depth as 0.
    sampling : {'center', 'corner'}, optional
        Where each pixel's sample lies (``reshadow:sampling``); if None,
        'center'. Only 'auto' with ``depth_rule='point'`` uses it.
    depth_rule : {'min', 'point'}
        What the depths are: the minimum over the pixel's footprint (the
        contract) or the value at the sample point. Only 'auto' uses it.
    supersample : int, optional
        With ``depth_rule='min'``: the ``n`` of the ``n x n`` stratified
        sub-sample grid the minimum was taken over (as
        :func:`reshadow.testing.render.render`'s `supersample`), which puts the
        minimum ``(n - 1) / (2n)`` pixel from the centre per axis. If None,
        half a pixel (fine or jittered sampling; ``MIN_DEPTH_OFFSET``).
    out : (ndarray or None, ndarray or None), optional
        Buffers for the colour (M, N, 4) and depth (M, N), of the result
        dtypes, C-contiguous (saves allocating a new image per call).
    engine : {'auto', 'numba', 'sparse', 'numpy'}
        'numba': the fused kernels; 'sparse': numpy only, the same numbers bit
        for bit ('auto' and 'none'; other filters run 'numpy'); 'numpy': the
        plain reference. 'auto': numba if its kernels are loaded already (or
        the filter is 'corner' or 'center'), else 'sparse' until the process
        has composited :data:`AUTO_SPARSE_PIXELS` pixels without numba (see
        the module docstring).

    Returns
    -------
    rgba : ndarray of shape (M, N, 4)
        float32 (float64 if an input colour is float64), premultiplied.
    z : ndarray of shape (M, N)
        Nearest depth of the layers covering each pixel (alpha > 0), or the
        nearer of the two where neither does; +inf (0 with `zeroisinf`) for
        no depth. float32, or float64 if an input depth is.

    Raises
    ------
    ValueError
        For mismatched shapes, unknown options or a wrong `out`.
    NegativeDepthError
        For negative depth (a ValueError naming the input and the pixel
        count; :mod:`reshadow.errors`).

    Examples
    --------
    >>> import numpy as np
    >>> red = np.zeros((1, 2, 4), np.float32); red[..., 0] = red[..., 3] = 1
    >>> blue = np.zeros((1, 2, 4), np.float32); blue[..., 2] = blue[..., 3] = 1
    >>> rgba, z = zcomposite(red, [[1.0, 3.0]], blue, [[2.0, 2.0]], filter="none")
    >>> rgba[0, :, :3].tolist(), z.tolist()
    ([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], [[1.0, 2.0]])
    """
    rgba, z, _ = _run(
        a_rgba, a_z, b_rgba, b_z, filter=filter, epsilon=epsilon,
        zeroisinf=zeroisinf, sampling=sampling, depth_rule=depth_rule,
        supersample=supersample, out=out,
        engine=engine, want_beta=False,
    )  # fmt: skip
    return rgba, z


def zcoverage(
    a_rgba,
    a_z,
    b_rgba,
    b_z,
    *,
    filter: Literal["auto", "none", "corner", "center"] = "auto",
    epsilon: float | tuple[float, float] | None = None,
    zeroisinf: bool = False,
    sampling: Literal["center", "corner"] | None = None,
    depth_rule: Literal["min", "point"] = "min",
    supersample: int | None = None,
    engine: Literal["auto", "numba", "sparse", "numpy"] = "auto",
) -> np.ndarray:
    """Fraction of each pixel where A is in front, as :func:`zcomposite` uses it.

    Parameters are those of :func:`zcomposite`.

    Returns
    -------
    beta : ndarray of float64, shape (M, N)
        In [0, 1]; 1 where A wins a tie.
    """
    _, _, beta = _run(
        a_rgba, a_z, b_rgba, b_z, filter=filter, epsilon=epsilon,
        zeroisinf=zeroisinf, sampling=sampling, depth_rule=depth_rule,
        supersample=supersample, out=None,
        engine=engine, want_beta=True,
    )  # fmt: skip
    return beta


def zcomposite_many(
    layers: Sequence,
    *,
    filter: Literal["auto", "none", "corner", "center"] = "auto",
    epsilon: float | tuple[float, float] | None = None,
    zeroisinf: bool = False,
    sampling: Literal["center", "corner"] | None = None,
    depth_rule: Literal["min", "point"] = "min",
    supersample: int | None = None,
    out: tuple[np.ndarray | None, np.ndarray | None] | None = None,
    engine: Literal["auto", "numba", "sparse", "numpy"] = "auto",
) -> tuple[np.ndarray, np.ndarray]:
    """Depth-composite more than two layers (like Nuke's ZMerge).

    The layers fold from the first: ``((L0 + L1) + L2) + ...``, the running
    result always taking the part of A, so ties go to the earliest layer.

    Parameters
    ----------
    layers : sequence of (rgba, z) pairs or of objects with ``.rgba`` and ``.z``
        At least one layer, all of the same size.
    filter, epsilon, zeroisinf, sampling, depth_rule, supersample, out, engine
        As for :func:`zcomposite`.

    Returns
    -------
    rgba : ndarray of shape (M, N, 4)
    z : ndarray of shape (M, N)

    Raises
    ------
    ValueError
        If `layers` is empty, or as :func:`zcomposite`.
    """
    pairs = [
        (lay.rgba, lay.z) if hasattr(lay, "rgba") else tuple(lay) for lay in layers
    ]
    if not pairs:
        raise ValueError("`layers` must hold at least one (rgba, z) layer, got none")
    kw = dict(
        filter=filter, epsilon=epsilon, zeroisinf=zeroisinf, sampling=sampling,
        depth_rule=depth_rule, supersample=supersample, engine=engine,
    )  # fmt: skip
    if len(pairs) == 1:
        # one layer composited with nothing: itself, cleaned as a composite would
        empty_rgba = np.zeros(np.shape(pairs[0][0]), np.float32)
        empty_z = np.full(np.shape(pairs[0][1])[:2], np.inf, np.float32)
        return zcomposite(*pairs[0], empty_rgba, empty_z, out=out, **kw)
    rgba, z = pairs[0]
    for i, (nrgba, nz) in enumerate(pairs[1:]):
        last = i == len(pairs) - 2
        # ping-pong: the running result is an input, so it cannot be the output
        rgba, z = zcomposite(rgba, z, nrgba, nz, out=out if last else None, **kw)
    return rgba, z
