"""Depth edges by OpenCV's Canny on relative depth, and their classes.

The thesis (section 4.2.2) proposes finding object boundaries by running an
edge detector on the depth image "considered as intensity information, that
is each depth value is mapped to a displayable greyscale value". Done
literally this throws away what matters: an 8-bit grey image of a scene that
spans 1 to 100 units has steps of 0.4 units, and a fixed intensity threshold
means a 10 cm step is an edge at 1 m and noise at 100 m. Here instead:

* Depth is never quantized: the detector works on ``log(depth)``, whose
  differences are relative depth jumps (a 1 cm step 1 m away and a 10 cm step
  10 m away are the same jump, and scaling a scene about the eye changes
  nothing).
* Only *jumps* are edges, not slopes. A surface seen at a grazing angle has a
  large depth gradient but no discontinuity; a jump is a pixel-to-pixel
  difference that stands out over the differences beside it (the "excess",
  see :func:`jump_excess`). Smooth curvature and creases never stand out:
  across a crease the slope changes, but the difference at the crease lies
  between the slopes on either side. So the thesis' prism ridge (fig. 4.2's
  discussion) is not a boundary, as it must not be.
* The excess is handed to ``cv2.Canny`` in its gradient form
  (``cv2.Canny(dx, dy, threshold1, threshold2, L2gradient=True)``, int16
  gradients), so OpenCV does the non-maximum suppression and the hysteresis
  that links a boundary across places where the jump weakens.
* No-depth pixels (+inf, NaN) take part in no difference: a pair with a
  no-depth end has no difference, so nothing is invented across the border
  of the sky; such pixels' neighbours are classed ``NAN_BOUNDARY``.

Edge classes follow the Point Cloud Library's organized edge detection:
``OCCLUDING`` is the near side of a jump, ``OCCLUDED`` the far side,
``HIGH_CURVATURE`` a crease (normals turn, depth is continuous) and
``NAN_BOUNDARY`` a pixel next to no depth. Creases are found by
:func:`segmentation.creases.classify_edges`.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Literal

import numpy as np

from reshadow.instrument import count
from reshadow.validation import check_depth, validate_method

__all__ = [
    "EdgeClass",
    "depth_edges",
    "jump_excess",
    "largest_jump",
    "DEFAULT_LOW",
    "DEFAULT_HIGH",
    "GRADIENT_SCALE",
]


#: Largest spatial sigma (pixels) of the edge-preserving smoothing: the
#: bilateral filter costs (4 sigma + 1)^2 operations a pixel, about 17,000
#: at 32 (seconds on a 1080p image), and a smoothing of noise wider than
#: that would erase the objects it is meant to find. Rendered depth needs
#: none; stereo and 8-bit depth a few pixels.
SIGMA_MAX = 32.0

#: Hysteresis thresholds of the Canny depth edges, as relative depth jumps
#: across one pixel (0.02 = the far side is 2 % deeper than the near side),
#: in excess of the slope on either side. Chosen by measurement
#: (``python examples/segmentation_experiments.py --sweep``, six scenes at
#: 160x120, 320x240 and 640x480): every pair from 1 %/2 % to 4 %/8 % gives
#: the same mean object IoU (0.926 at 320x240) and boundary F-score at 320
#: and 640 pixels wide; 0.5 %/1 % over-segments at the two smaller sizes and
#: 8 %/16 % misses occlusions (mean IoU 0.855). 2 %/4 % sits in the middle
#: of that plateau, far above the steps of 16-bit quantized depth (about
#: 2e-4 relative) and float16 depth (5e-4), and of 8-bit depth over a 1:2
#: range (0.4 %).
DEFAULT_LOW = 0.02
DEFAULT_HIGH = 0.04

#: int16 units per unit of log depth in the gradients given to cv2.Canny.
#: Why 2048: a relative jump of 1 % is ~20 units, so thresholds resolve to
#: 0.05 %; the int16 ceiling (32767) is a log jump of 16 (a depth ratio of
#: 9e6), far above any threshold, so clipping only flattens jumps that are
#: edges anyway. The L2 magnitude OpenCV computes, dx^2 + dy^2 in int32,
#: cannot overflow: 2 * 32767^2 < 2^31.
GRADIENT_SCALE = 2048.0

#: Pairs from which the jump fields run compiled (numba): below, importing
#: numba and loading the kernels in a fresh process (~0.3 s) costs more than
#: the numpy passes; 2^16 is a 256 x 256 image.
COMPILED_MIN = 1 << 16

#: Luminance step (linear [0, 1] units, across one pixel) of a colour edge:
#: Canny hysteresis thresholds for the optional colour-seeded edges.
COLOR_LOW, COLOR_HIGH = 0.05, 0.10
#: A colour edge splits regions only where the depth also jumps by at least
#: this fraction of `low` (a "weak" jump): colour alone (texture, shading)
#: never splits an object.
COLOR_WEAK_FRACTION = 0.25


class EdgeClass(IntEnum):
    """Edge classes of :func:`~segmentation.classify_edges` (the Point Cloud
    Library's)."""

    NONE = 0
    #: Near side of a depth jump: this surface hides the one behind.
    OCCLUDING = 1
    #: Far side of a depth jump: hidden in part by the near side.
    OCCLUDED = 2
    #: A crease: normals change, depth is continuous. Never a boundary.
    HIGH_CURVATURE = 3
    #: Next to a pixel with no depth.
    NAN_BOUNDARY = 4


# --------------------------------------------------------------------------
# relative depth and its jumps


def _log_depth(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """log(depth) (NaN where no depth) and the valid mask.

    Zero depth (a point on the eye) has no relative scale: it counts as no
    depth here.
    """
    valid = np.isfinite(z) & (z > 0)
    # float32 before the log, as a float32 log of any input casts it: one
    # buffer, the log in place
    ld = np.where(valid, np.asarray(z, np.float32), np.float32(np.nan))
    with np.errstate(divide="ignore", invalid="ignore"):
        np.log(ld, out=ld)
    return ld, valid


def _smooth(ld: np.ndarray, valid: np.ndarray, sigma: float, jump: float) -> np.ndarray:
    """Edge-preserving (bilateral) smoothing of valid log depths.

    Spatial sigma `sigma` pixels, range sigma `jump` (log units): noise
    smaller than the jump threshold is averaged away, jumps well above it
    keep their full height. A Gaussian blur would spread a jump over several
    pixels, where the slope-excess test no longer sees it as a jump.
    """
    import cv2

    if not (np.isfinite(sigma) and 0 < sigma <= SIGMA_MAX):
        raise ValueError(
            f"`sigma` must be a number of pixels in (0, {SIGMA_MAX:g}], got {sigma}"
        )
    # Holes get the Gaussian-weighted mean of the valid depths around them
    # (the global median far from any): they must not drag valid pixels
    w = valid.astype(np.float32)
    src = np.where(valid, ld, 0).astype(np.float32)
    num = cv2.GaussianBlur(src, (0, 0), sigma)
    den = cv2.GaussianBlur(w, (0, 0), sigma)
    far = float(np.median(ld[valid])) if valid.any() else 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        fill = np.where(den > 1e-6, num / den, far)
    src = np.where(valid, ld, fill).astype(np.float32)
    d = 2 * int(np.ceil(2 * sigma)) + 1
    out = cv2.bilateralFilter(src, d, float(jump), float(sigma))
    out[~valid] = np.nan
    return out


def _shifted(a: np.ndarray, axis: int, step: int) -> tuple[np.ndarray, np.ndarray]:
    """`a` shifted by `step` along `axis` both ways: (value before, after).

    NaN past the border.
    """
    before = np.full_like(a, np.nan)
    after = np.full_like(a, np.nan)
    n = a.shape[axis]
    if n > step:
        s0 = [slice(None)] * 2
        s1 = [slice(None)] * 2
        s0[axis], s1[axis] = slice(step, None), slice(None, n - step)
        before[tuple(s0)] = a[tuple(s1)]
        after[tuple(s1)] = a[tuple(s0)]
    return before, after


def _excess(a: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """``a - max(before, after)``; a missing (NaN) side stands in as the other.

    The value is judged against what is known beside it, nothing is
    invented. 0 where `a` is NaN; against 0 where both sides are NaN.
    """
    before = np.where(np.isnan(before), after, before)
    after = np.where(np.isnan(after), before, after)
    side = np.fmax(before, after)
    side = np.where(np.isnan(side), 0, side)
    ex = a - side
    return np.where(np.isnan(ex), 0, ex).astype(np.float32)


def _pair_excess(d: np.ndarray, axis: int) -> np.ndarray:
    """Excess of each pair difference over the slopes before and after it.

    `d` holds the differences along `axis` (NaN for a pair with a no-depth
    end): ``|d_k| - max(|d_{k-1}|, |d_{k+1}|)`` (see :func:`_excess`), where
    a neighbour of the opposite sign counts as no slope (0): it is not the
    continuation of a ramp but the other flank of a ridge, or of a thin
    object whose far side jumps back. Smooth surfaces, slopes and creases
    give <= 0; a jump gives the jump less the steeper same-direction slope
    beside it, and a one-pixel pole in front of a wall gives both its jumps.
    """
    if d.size >= COMPILED_MIN and d.dtype == np.float32:
        from ._canny_kernels import pair_excess

        return pair_excess(d, axis)
    before, after = _shifted(d, axis, 1)
    with np.errstate(invalid="ignore"):
        before = np.where(before * d < 0, 0, np.abs(before))
        after = np.where(after * d < 0, 0, np.abs(after))
    return _excess(np.abs(d), before, after)


def jump_excess(
    depth,
    *,
    sigma: float | None = None,
    high: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Relative depth jumps between 4-neighbours, in excess of the slopes.

    Parameters
    ----------
    depth : array_like of shape (M, N)
        Depth; +inf, NaN (and 0) mean no depth.
    sigma : float, optional
        Spatial sigma (pixels) of an edge-preserving bilateral smoothing of
        log depth before differencing, for noisy depth (stereo); its range
        sigma is ``log(1 + high)``. If None or 0, none: rendered depth is
        noise-free.
    high : float, optional
        Range of the smoothing (see `sigma`); if None, :data:`DEFAULT_HIGH`.

    Returns
    -------
    dx : ndarray of float32, shape (M, N - 1)
        ``log z[:, j + 1] - log z[:, j]``, NaN where either end has no depth.
    ex : ndarray of float32, shape (M, N - 1)
        Excess of ``|dx|`` over the horizontal differences on either side
        (0 where the pair is missing); > 0 only at a jump.
    dy, ey : ndarray of float32, shape (M - 1, N)
        The same down the columns.
    """
    z = check_depth(depth)
    ld, valid = _log_depth(z)
    if sigma:
        _, high = _check_thresholds(None, high)
        ld = _smooth(ld, valid, float(sigma), np.log1p(high))
    dx = ld[:, 1:] - ld[:, :-1]
    dy = ld[1:, :] - ld[:-1, :]
    return dx, _pair_excess(dx, 1), dy, _pair_excess(dy, 0)


def largest_jump(depth) -> float:
    """The largest excess of :func:`jump_excess` over both axes (at least 0).

    Without sigma: rendered depth's. The same value as the maximum of
    ``jump_excess(depth)``'s ``ex`` and ``ey`` (and 0), from one compiled
    pass over the log depth that makes no difference or excess array (the
    whole-image test of :func:`reshadow.shadows.geometry.has_depth_jumps`
    runs on every layer a reshadow reads).
    """
    return largest_jump_of_valid(check_depth(depth))


def largest_jump_of_valid(z: np.ndarray) -> float:
    """:func:`largest_jump` of a depth array already validated (a
    :class:`~reshadow.image.DepthImage`'s): not copied again."""
    from ._canny_kernels import largest_jump as kernel

    if z.size >= COMPILED_MIN and z.dtype == np.float32:
        # The plain log, in float32 as _log_depth makes it: the kernel
        # counts its non-finite values (no depth, and the log of 0) as no
        # depth, so no mask or masked copy is made. (A float64 depth takes
        # _log_depth: its cast to float32 can overflow or vanish where the
        # depth itself is valid.)
        with np.errstate(divide="ignore", invalid="ignore"):
            return kernel(np.log(z), plain=True)
    ld, _ = _log_depth(z)
    if ld.size >= COMPILED_MIN:
        return kernel(ld)
    dx = ld[:, 1:] - ld[:, :-1]
    dy = ld[1:, :] - ld[:-1, :]
    ex, ey = _pair_excess(dx, 1), _pair_excess(dy, 0)
    return float(max(ex.max(initial=0.0), ey.max(initial=0.0), 0.0))


def _pixel_field(d: np.ndarray, ex: np.ndarray, axis: int) -> np.ndarray:
    """Per-pixel signed jump: the larger excess of the two pairs it ends.

    A pixel between pairs k-1 and k along `axis` takes the signed excess of
    whichever is larger, so both pixels of a jump carry it (as a central
    difference would) and Canny's non-maximum suppression keeps one of them.
    """
    if ex.size >= COMPILED_MIN and d.dtype == np.float32 and ex.dtype == np.float32:
        from ._canny_kernels import pixel_field

        return pixel_field(d, ex, axis)
    signed = np.where(ex > 0, np.copysign(ex, np.nan_to_num(d)), 0).astype(np.float32)
    shape = list(ex.shape)
    shape[axis] += 1
    lo = np.zeros(shape, np.float32)  # pair ending at the pixel (k - 1)
    hi = np.zeros(shape, np.float32)  # pair starting at the pixel (k)
    s_first = [slice(None)] * 2
    s_last = [slice(None)] * 2
    s_first[axis] = slice(1, None)
    s_last[axis] = slice(None, -1)
    lo[tuple(s_first)] = signed
    hi[tuple(s_last)] = signed
    return np.where(np.abs(hi) >= np.abs(lo), hi, lo)


def _to_int16(g: np.ndarray) -> np.ndarray:
    # Scaled so thresholds are relative jumps; clipped into int16 (why: see
    # GRADIENT_SCALE)
    return np.clip(np.rint(g * GRADIENT_SCALE), -32767, 32767).astype(np.int16)


def _threshold(rel: float) -> float:
    """A relative jump as a threshold on the scaled log-depth excess."""
    return float(np.log1p(rel) * GRADIENT_SCALE)


def _check_thresholds(low, high) -> tuple[float, float]:
    low = DEFAULT_LOW if low is None else float(low)
    # A given `low` alone keeps the default high/low ratio of 2
    high = max(DEFAULT_HIGH, 2 * low) if high is None else float(high)
    if not (np.isfinite(low) and low > 0):
        raise ValueError(f"`low` must be a positive relative jump, got {low}")
    if not (np.isfinite(high) and high >= low):
        raise ValueError(f"`high` must be >= `low` ({low}), got {high}")
    return low, high


def _color_edges(rgb, shape) -> np.ndarray:
    """Canny edges of the colour image's luminance (gradient form, int16)."""
    import cv2

    arr = np.asarray(rgb, np.float32)
    if arr.ndim != 3 or arr.shape[:2] != tuple(shape) or arr.shape[2] not in (3, 4):
        raise ValueError(
            f"`rgb` must be an array of shape {(*shape, 3)} or {(*shape, 4)}, "
            f"got shape {arr.shape}"
        )
    lum = arr[..., 0] * 0.2126 + arr[..., 1] * 0.7152 + arr[..., 2] * 0.0722
    lum = np.nan_to_num(lum, nan=0.0, posinf=1.0, neginf=0.0)
    # Central differences as int16, in the same units as the depth edges
    gx = np.zeros(shape, np.float32)
    gy = np.zeros(shape, np.float32)
    # (not halved: a step of 0.1 gives 0.1, as a depth step gives its jump)
    gx[:, 1:-1] = lum[:, 2:] - lum[:, :-2]
    gy[1:-1, :] = lum[2:, :] - lum[:-2, :]
    e = cv2.Canny(
        _to_int16(gx),
        _to_int16(gy),
        COLOR_LOW * GRADIENT_SCALE,
        COLOR_HIGH * GRADIENT_SCALE,
        L2gradient=True,
    )
    return e > 0


class _Jumps:
    """Everything the edge and region stages share about one depth image."""

    def __init__(self, depth, *, low, high, sigma, method, rgb=None):
        import cv2

        method = validate_method(method, ("canny", "ratio"))
        self.low, self.high = _check_thresholds(low, high)
        self.z = check_depth(depth)
        self.shape = self.z.shape
        self.ld, self.valid = _log_depth(self.z)
        if sigma:
            if not (np.isfinite(sigma) and sigma > 0):
                raise ValueError(f"`sigma` must be a positive number, got {sigma}")
            self.ld_s = _smooth(self.ld, self.valid, float(sigma), np.log1p(self.high))
        else:
            self.ld_s = self.ld
        ld = self.ld_s
        self.method = method
        count("segmentation_pixels", self.z.size)
        grads = None
        if method == "canny" and ld.size >= COMPILED_MIN and min(ld.shape) >= 2:
            from ._canny_kernels import jump_fields

            # The excesses and Canny's gradients in two compiled passes: the
            # values of the passes below, without their difference arrays
            self.ex, self.ey, *grads = jump_fields(ld, GRADIENT_SCALE)
        else:
            dx = ld[:, 1:] - ld[:, :-1]
            dy = ld[1:, :] - ld[:-1, :]
            self.ex = _pair_excess(dx, 1)
            self.ey = _pair_excess(dy, 0)
        if method == "ratio":
            # Plain depth-ratio culling: every pair over `high` is a jump, and
            # the pair's whole difference is its strength (no slope excess)
            t = np.log1p(self.high)
            ax = np.nan_to_num(np.abs(dx))
            ay = np.nan_to_num(np.abs(dy))
            jx, jy = ax > t, ay > t
            self.ex = np.where(jx, ax, 0).astype(np.float32)
            self.ey = np.where(jy, ay, 0).astype(np.float32)
            edges = np.zeros(self.shape, bool)
            edges[:, :-1] |= jx
            edges[:, 1:] |= jx
            edges[:-1, :] |= jy
            edges[1:, :] |= jy
        else:
            # Canny on the per-pixel jump field: NMS + hysteresis by OpenCV
            if grads is None:
                grads = (_to_int16(_pixel_field(dx, self.ex, 1)),
                         _to_int16(_pixel_field(dy, self.ey, 0)))  # fmt: skip
            edges = (
                cv2.Canny(
                    *grads,
                    _threshold(self.low),
                    _threshold(self.high),
                    L2gradient=True,
                )
                > 0
            )
        # Pairs at least this strong are cut even where Canny's non-maximum
        # suppression dropped them (see _near_far)
        self._strong = np.log1p(self.high)
        if rgb is not None:
            # Colour edges count only where the depth also jumps a little
            weak = self._max_excess() >= np.log1p(self.low * COLOR_WEAK_FRACTION)
            edges |= _color_edges(rgb, self.shape) & weak
        self.edges = edges & self.valid
        self._near_far()

    def _max_excess(self) -> np.ndarray:
        """Largest excess over the four pairs of each pixel."""
        m = np.zeros(self.shape, np.float32)
        m[:, :-1] = np.maximum(m[:, :-1], self.ex)
        m[:, 1:] = np.maximum(m[:, 1:], self.ex)
        m[:-1, :] = np.maximum(m[:-1, :], self.ey)
        m[1:, :] = np.maximum(m[1:, :], self.ey)
        return m

    def best_pair_at(self, r: np.ndarray, c: np.ndarray):
        """For pixels (r, c): index of the largest-excess pair and its excess.

        The index is 0 right, 1 left, 2 down, 3 up (a missing pair counts 0).
        """
        h, w = self.shape
        cand = np.zeros((4, len(r)), np.float32)
        ok = c < w - 1
        cand[0, ok] = self.ex[r[ok], c[ok]]
        ok = c > 0
        cand[1, ok] = self.ex[r[ok], c[ok] - 1]
        ok = r < h - 1
        cand[2, ok] = self.ey[r[ok], c[ok]]
        ok = r > 0
        cand[3, ok] = self.ey[r[ok] - 1, c[ok]]
        k = np.argmax(cand, axis=0)
        return k, cand[k, np.arange(len(r))]

    def _near_far(self) -> None:
        """Split edge pixels and their jump partners into near and far sides.

        Each Canny pixel is paired with the 4-neighbour across its largest
        jump. Every pair whose jump reaches `high` is added as well, whether
        Canny kept it or not: non-maximum suppression keeps one of two jumps
        one or two pixels apart (the two sides of a thin pole), and a region
        boundary must not have such holes.
        """
        if self.ld.size >= COMPILED_MIN and min(self.shape) >= 2:
            from ._canny_kernels import near_far

            self.occluding, self.occluded = near_far(
                self.ld, self.ex, self.ey, self.edges, self.valid, self._strong
            )
            return
        r, c = np.nonzero(self.edges)
        kk, best = self.best_pair_at(r, c)
        r, c, kk = r[best > 0], c[best > 0], kk[best > 0]
        dr = np.array([0, 0, 1, -1])[kk]
        dc = np.array([1, -1, 0, 0])[kk]
        r2, c2 = r + dr, c + dc
        t = self._strong
        # In float64, as the compiled pass compares (and numpy 2 does)
        sr, sc = np.nonzero(np.asarray(self.ex, np.float64) >= t)
        vr, vc = np.nonzero(np.asarray(self.ey, np.float64) >= t)
        r = np.concatenate([r, sr, vr])
        c = np.concatenate([c, sc, vc])
        r2 = np.concatenate([r2, sr, vr + 1])
        c2 = np.concatenate([c2, sc + 1, vc])
        near_first = self.ld[r, c] <= self.ld[r2, c2]
        occluding = np.zeros(self.shape, bool)
        occluded = np.zeros(self.shape, bool)
        occluding[r[near_first], c[near_first]] = True
        occluding[r2[~near_first], c2[~near_first]] = True
        occluded[r[~near_first], c[~near_first]] = True
        occluded[r2[near_first], c2[near_first]] = True
        # A pixel in front of one thing and behind another is occluding
        occluded &= ~occluding
        self.occluding = occluding & self.valid
        self.occluded = occluded & self.valid
        # Partner-free edge pixels (a colour edge with no jump pair) are kept
        # as splitting pixels too
        lone = self.edges & ~(self.occluding | self.occluded)
        self.occluding |= lone & self.valid

    @property
    def jump_pixels(self) -> np.ndarray:
        """Pixels on either side of a detected jump (they split regions)."""
        return self.occluding | self.occluded


def depth_edges(
    depth,
    *,
    camera=None,
    low: float | None = None,
    high: float | None = None,
    sigma: float | None = None,
    method: Literal["canny", "ratio"] = "canny",
) -> np.ndarray:
    """Depth-jump edges: Canny on relative depth (thesis section 4.2.2, improved).

    Parameters
    ----------
    depth : array_like of shape (M, N)
        Depth, planar or ray (log depth makes either relative); +inf, NaN and
        0 mean no depth.
    camera : Camera, optional
        Not needed for jumps (accepted so that every function of the package
        takes the same arguments).
    low, high : float, optional
        Canny hysteresis thresholds, as relative depth jumps across one
        pixel in excess of the neighbouring slopes (0.02 = 2 %). If None,
        :data:`DEFAULT_LOW` and :data:`DEFAULT_HIGH`.
    sigma : float, optional
        Spatial sigma (pixels) of an edge-preserving smoothing of log depth
        for noisy depth; None or 0: none (see :func:`jump_excess`).
    method : {'canny', 'ratio'}
        'canny': OpenCV's Canny on the jump excess (one pixel per jump,
        hysteresis links weak stretches). 'ratio': every pixel whose depth
        ratio to a 4-neighbour exceeds ``1 + high`` (both sides of a jump;
        slopes count too: the plain culling baseline).

    Returns
    -------
    edges : ndarray of bool, shape (M, N)
        True on both sides of every detected jump (the near and the far
        pixel); False where there is no depth.

    Raises
    ------
    ValueError
        If `depth` is not a non-empty 2-D array, holds negative values, or
        the thresholds are not positive with ``high >= low``.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.full((6, 8), 10.0, np.float32); z[:, :4] = 1.0
    >>> np.nonzero(depth_edges(z)[0])[0].tolist()
    [3, 4]
    """
    return _Jumps(depth, low=low, high=high, sigma=sigma, method=method).jump_pixels
