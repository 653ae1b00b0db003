"""Depth compositing (Duff 1985; the thesis, ch. 3): the public functions.

Images are premultiplied RGBA arrays of shape (M, N, 4) and depth arrays of
shape (M, N), +inf (or NaN) where a layer has no depth.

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

from .._constants import (
    MIN_DEPTH_OFFSET,
)
from .._instrument import count
from .._log import debug
from .._validation import float_type, validate_method
from ..errors import NegativeDepthError
from ._reference import (
    _DEPTH_RULES,
    _MODE,
    _SAMPLINGS,
    ZFILTERS,
    _beta_np,
    _clean_z_np,
    _mix_np,
    _prepare,
    _tolerances,
    _zout_np,
)
from ._sparse import _candidates, _exact_at, _sparse
from .operators import _check_out

__all__ = [
    "ENGINES",
    "AUTO_SPARSE_PIXELS",
    "zcomposite",
    "zcomposite_many",
    "zcoverage",
    "zover_fixes",
]


# ---------------------------------------------------------------------------
# numba kernels (fused: one pass reads each input once and writes the output)


def _compiled():
    """The numba kernels, compiled (or loaded from cache) on first use."""
    from . import _kernels

    return _kernels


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
    if "reshadow.composite._kernels" in sys.modules:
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

    kernels = _compiled()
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
