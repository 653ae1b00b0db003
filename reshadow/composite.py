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

Differences from OIIO's ``zover``: NaN depth is "no depth" on either side
(``zover`` compares NaN as false, so a NaN depth loses when it comes first and
wins when it comes second); output depth is the nearest depth of the layers
that cover the pixel (alpha > 0), or the nearer of the two when neither does
(``zover`` then returns the second image's); no-depth output is +inf, or 0
when `zeroisinf` (as ``zover`` leaves it).
"""

from __future__ import annotations

import logging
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
from ._validation import float_type, validate_method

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
    "zcomposite",
    "zcomposite_many",
    "zcoverage",
]

log = logging.getLogger(__name__)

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
    return (ka * A + kb * B).astype(dtype)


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


def _have_numba() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


# ---------------------------------------------------------------------------
# public depth composite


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
    filter = validate_method(filter, ZFILTERS, "filter")
    sampling = validate_method(
        "center" if sampling is None else sampling, _SAMPLINGS, "sampling"
    )
    depth_rule = validate_method(depth_rule, _DEPTH_RULES, "depth_rule")
    engine = validate_method(engine, ("auto", "numba", "numpy"), "engine")
    rtol, atol = _tolerances(epsilon)
    A, za, B, zb, cdtype, zdtype = _prepare(a_rgba, a_z, b_rgba, b_z)
    shape = A.shape[:2]
    mode = _MODE[filter]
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

    out_rgba, out_z = (None, None) if out is None else out
    out_rgba = _check_out(out_rgba, A.shape, cdtype, "out[0]")
    out_z = _check_out(out_z, shape, zdtype, "out[1]")
    if engine == "auto":
        engine = "numba" if _have_numba() else "numpy"
    count("composite_pixels", shape[0] * shape[1])
    log.debug("zcomposite: filter %s, engine %s, %dx%d", filter, engine, *shape[::-1])

    if engine == "numpy":
        for name, z in (("a_z", za), ("b_z", zb)):
            with np.errstate(invalid="ignore"):
                neg = int(np.count_nonzero(np.asarray(z, np.float64) < 0))
            if neg:
                raise ValueError(f"`{name}` has {neg} pixel(s) with negative depth")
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
            raise ValueError(f"`{name}` has {n} pixel(s) with negative depth")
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
    engine: Literal["auto", "numba", "numpy"] = "auto",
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
        :func:`reshadow.render.render`'s `supersample`), which puts the
        minimum ``(n - 1) / (2n)`` pixel from the centre per axis. If None,
        half a pixel (fine or jittered sampling; ``MIN_DEPTH_OFFSET``).
    out : (ndarray or None, ndarray or None), optional
        Buffers for the colour (M, N, 4) and depth (M, N), of the result
        dtypes, C-contiguous (saves allocating a new image per call).
    engine : {'auto', 'numba', 'numpy'}
        'numpy' is the plain reference implementation; 'auto' uses the fused
        numba kernel when numba is installed.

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
        For mismatched shapes, unknown options, a wrong `out`, or negative
        depth (the message names the input and the pixel count).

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
    engine: Literal["auto", "numba", "numpy"] = "auto",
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
    engine: Literal["auto", "numba", "numpy"] = "auto",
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
