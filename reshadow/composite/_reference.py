"""Depth compositing: input preparation and the numpy reference engine.

The plain, slow form of every filter (engine ``'numpy'`` of
:func:`reshadow.composite.zcomposite`), which the compiled and the
sparse engines reproduce.
"""

from __future__ import annotations

import numpy as np

from .._constants import (
    OPAQUE_ALPHA,
    SLOPE_AGREEMENT,
    TIE_ATOL,
    TIE_RTOL,
)
from .._validation import float_type
from .operators import _as_rgba

__all__ = ["ZFILTERS"]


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
