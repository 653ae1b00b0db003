"""Applying shadow maps to images (thesis 5.3, 5.4).

The thesis darkens a pixel of colour c under shadow-map value S (1 lit,
0 black) to ``c' = (S (1 - D) + D) c``. It calls D "the intensity reduction
to be performed when S is 0", but at S = 0 the formula gives ``c' = D c``:
D is the fraction of the intensity *kept*. Its default halves the colour
(D = 0.5), which both readings agree on. This module exposes the unambiguous
``strength = 1 - D``, the fraction of the colour a full shadow removes, and
evaluates the thesis' formula exactly: ``c' = (1 - strength (1 - S)) c``.

Several lights: each light's map removes only that light's share of the
colour (:func:`reshadow.shadows.lights.light_shares`),
``c' = (1 - strength * sum_l share_l (1 - S_l)) c``. A share may differ from
pixel to pixel and channel to channel: with each light's own colour at each
pixel (a renderer's light-group layers, ``share_l = group_l / c``) and
``strength = 1`` a shadow removes exactly the blocked part of the light it
blocks, ``c' = c - sum_l group_l (1 - S_l)``.

Double shadowing (thesis 5.4), two remedies:

* ``'channel'``: the contract's ``shadow`` channel (0 lit .. 1 shadowed)
  says how much shadow a pixel already has. The new amount is
  ``max(old, cast)`` and the pixel is darkened only by the increase,
  ``c' = (1 - strength * max(0, cast - old)) c``. Why max and not the
  independent-occluder union ``old + (1 - old) cast``: a point blocked from a
  light by two objects is no darker than one blocked by one, and the common
  case is the same light (the thesis' case: "a pixel already in shadow is
  not darkened again"). The union would darken such pixels a second time.
  The channel is updated to the new amount.
* ``'selfmap'``: the receiver's own reconstruction shadows it from each light
  (the thesis' second method); where it already is shadowed from a light,
  the new shadow from that light is removed: ``cast_l = max(0, cast_l -
  self_l)`` (binary maps: black in both -> white, as the thesis says).

Colour channels only; alpha is unchanged, which keeps premultiplied colour
premultiplied. A shadow never brightens a pixel.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from .._validation import check_rgba, validate_method
from ..arrays import nonzero_pixels
from ..camera import COMPILED_RAYS_MIN as COMPILED_PIXELS_MIN
from .knobs import DOUBLES as DOUBLE_MODES

__all__ = ["apply_shadow", "apply_shadow_at", "old_shadow", "DOUBLE_MODES"]


def apply_shadow(
    rgba,
    shadow_map,
    *,
    strength: float = 0.5,
    share=None,
    shadow=None,
    self_map=None,
    double: Literal["channel", "selfmap", "none"] = "channel",
    remedied=None,
) -> tuple[np.ndarray, np.ndarray]:
    """Darken an image where a shadow map is dark (thesis section 5.3).

    Parameters
    ----------
    rgba : array_like of shape (M, N, 4)
        Premultiplied colour and alpha.
    shadow_map : array_like of shape (M, N) or (L, M, N)
        1 lit, 0 shadowed, one map per light; NaN (no depth) counts as lit.
    strength : float, optional
        Fraction of the colour a full shadow (S = 0) removes: the thesis'
        ``1 - D``; default 0.5 (the thesis' halving).
    share : array_like of shape (L,), (L, M, N) or (L, M, N, 3), optional
        Each light's share of the light: the same at every pixel, or each
        pixel's (and each colour channel's); None: equal shares.
    shadow : array_like of shape (M, N), optional
        The image's ``shadow`` channel (0 lit .. 1 shadowed); None: 0.
    self_map : array_like of shape (M, N) or (L, M, N), optional
        The receiver's own shadow map per light, for ``double='selfmap'``.
    double : {'channel', 'selfmap', 'none'}, optional
        Remedy against darkening twice (module docstring).
    remedied : array_like of bool, shape (L,), optional
        The lights whose shadows the ``'channel'`` remedy reduces; None:
        all. A dome's blocked fraction counts only the sky the receiver saw
        (:mod:`reshadow.shadows.dome`): it is no second shadow, and the
        ``shadow`` channel, which knows nothing of the sky, must not take
        it away.

    Returns
    -------
    rgba : ndarray of float32, shape (M, N, 4)
        The darkened image (alpha unchanged).
    shadow : ndarray of float32, shape (M, N)
        The updated ``shadow`` channel: ``max(old, new shadow)``.

    Raises
    ------
    ValueError
        On shapes that do not match, `strength` outside [0, 1], or a
        `double` mode without the input it needs.

    Examples
    --------
    >>> import numpy as np
    >>> c = np.ones((1, 2, 4), np.float32)
    >>> s = np.array([[0.0, 1.0]], np.float32)
    >>> apply_shadow(c, s)[0][0, :, 0].tolist()  # halved in full shadow
    [0.5, 1.0]
    """
    double = validate_method(double, DOUBLE_MODES, "double")
    img = check_rgba(rgba).astype(np.float32)
    h, w = img.shape[:2]
    _check_strength(strength)
    maps = _as_maps(shadow_map, (h, w), "shadow_map", keep_float=True)
    n = maps.shape[0]
    if share is None:
        wts = np.full(n, 1.0 / n)
    elif np.ndim(share) > 1:
        wts = np.asarray(share, np.float64)
        if wts.shape not in ((n, h, w), (n, h, w, 3)):
            raise ValueError(
                f"per-pixel `share` must have shape {(n, h, w)} or "
                f"{(n, h, w, 3)}, got {wts.shape}"
            )
    else:
        wts = np.asarray(share, np.float64).reshape(-1)
        if wts.shape != (n,):
            raise ValueError(f"`share` must have {n} values, got {wts.size}")
    sel = _remedied(remedied, n)
    if sel.all():
        remedied = None
    if (double != "selfmap" and wts.ndim == 1 and remedied is None
            and h * w >= COMPILED_PIXELS_MIN):  # fmt: skip
        return _apply_compiled(img, maps, wts, shadow, strength, double)
    if (
        wts.ndim == 4
        and h * w >= COMPILED_PIXELS_MIN
        and _channels_compiled(maps, shadow, double)
    ):
        free = None if remedied is None or double != "channel" else ~sel
        out, new = img.copy(), old_shadow(shadow, (h, w), np.float32)
        _apply_channels(img, maps, wts, new, strength, double, free, out, new)
        return out, new
    maps = maps.astype(np.float64, copy=False)
    # Blackness per light: 1 - S, no depth = lit
    black = np.where(np.isfinite(maps), 1.0 - np.clip(maps, 0.0, 1.0), 0.0)
    if double == "selfmap":
        if self_map is None:
            raise ValueError("`double='selfmap'` needs `self_map`")
        sm = _as_maps(self_map, (h, w), "self_map")
        if sm.shape[0] != n:
            raise ValueError(f"`self_map` must hold {n} maps, got {sm.shape[0]}")
        self_black = np.where(np.isfinite(sm), 1.0 - np.clip(sm, 0.0, 1.0), 0.0)
        present = _weigh(wts, np.maximum(black, self_black), img)[0]
        black = np.maximum(0.0, black - self_black)
    free = free_pc = None
    if remedied is not None and double == "channel":
        # The remedy on the other lights' part only: the free part is added
        # back in full below. Each part sums its own lights alone: the same
        # sums as over all lights with the others' weights 0 (x + 0 is x)
        free, free_pc = _weigh(wts[~sel], black[~sel], img)
        cast, per_channel = _weigh(wts[sel], black[sel], img)
    else:
        cast, per_channel = _weigh(wts, black, img)
    old = old_shadow(shadow, (h, w))
    if double == "channel":
        darken = np.maximum(0.0, cast - old)
        new = np.maximum(old, cast)
    elif double == "selfmap":
        darken = cast
        new = np.maximum(old, present)
    else:
        darken = cast
        new = np.maximum(old, cast)
    # The free part (a dome's hidden sky) never enters the channel: the
    # channel says how much of the lights' light a pixel already misses, and a
    # later pass's remedy would take the sky's darkening off a real shadow
    if per_channel is not None:
        # Each channel loses its own blocked share, scaled as the pixel's
        # total is by the double-shadow remedy
        with np.errstate(invalid="ignore", divide="ignore"):
            kept = np.where(cast > 0, darken / cast, 0.0)
        lost = per_channel * kept[..., None]
        if free is not None:
            lost = lost + free_pc
        factor = 1.0 - float(strength) * np.clip(lost, 0.0, 1.0)
    else:
        if free is not None:
            darken = np.clip(darken + free, 0.0, 1.0)
        factor = (1.0 - float(strength) * darken)[..., None]
    out = img.copy()
    out[..., :3] *= factor.astype(np.float32)
    return out, new.astype(np.float32)


def apply_shadow_at(rgba, shadow_map, at, *, share=None, shadow=None,
                    self_map=None, **kwargs):  # fmt: skip
    """:func:`apply_shadow` computed on the pixels `at` only.

    Every other pixel must be lit by every map (and by every `self_map`):
    :func:`apply_shadow` leaves its colour as it is and its ``shadow``
    channel at the old value, which is what it gets here without its
    arithmetic. Most of a receiver is lit: its shares (one per light, pixel
    and channel) are then needed at few pixels.

    Parameters
    ----------
    rgba, shadow_map, shadow, self_map
        As :func:`apply_shadow`, of the whole image.
    at : ndarray of bool, shape (M, N)
        The pixels where some map (or self map) is below 1.
    share : array_like of shape (L,), (L, K) or (L, K, 3), optional
        As :func:`apply_shadow`'s, per pixel for the K pixels of `at` only
        (in ``np.nonzero(at)`` order).
    **kwargs
        :func:`apply_shadow`'s `strength`, `double` and `remedied`.

    Returns
    -------
    rgba, shadow : ndarray of float32
        As :func:`apply_shadow`.
    """
    # C-ordered whatever the input's layout: the compiled pass writes
    # through flat views
    img = check_rgba(rgba).astype(np.float32, order="C")
    h, w = img.shape[:2]
    at = np.asarray(at, bool)
    if at.shape != (h, w):
        raise ValueError(f"`at` must have shape {(h, w)}, got {at.shape}")
    new = old_shadow(shadow, (h, w), np.float32)
    rows, cols = nonzero_pixels(at)
    if not rows.size:
        return img, new
    maps = _as_maps(shadow_map, (h, w), "shadow_map", keep_float=True)
    double = kwargs.get("double", "channel")
    if (np.ndim(share) == 3 and self_map is None and rows.size >= COMPILED_PIXELS_MIN
            and _channels_compiled(maps, shadow, double)):  # fmt: skip
        # In place, without gathering the pixels first
        return _channels_at(img, maps, share, new, rows * w + cols, **kwargs)
    if np.ndim(share) > 1:
        # The pixels as one image row: (L, K, ...) -> (L, 1, K, ...)
        share = np.expand_dims(np.asarray(share), 1)
    sm = None if self_map is None else _as_maps(self_map, (h, w), "self_map")
    sub, sub_new = apply_shadow(
        img[rows, cols][None], maps[:, rows, cols][:, None], share=share,
        shadow=None if shadow is None else np.asarray(shadow)[rows, cols][None],
        self_map=None if sm is None else sm[:, rows, cols][:, None], **kwargs,
    )  # fmt: skip
    img[rows, cols] = sub[0]
    new[rows, cols] = sub_new[0]
    return img, new


def _channels_at(img, maps, share, new, idx, *, strength=0.5, double="channel",
                 remedied=None):  # fmt: skip
    """apply_shadow_at's pixels through :func:`_apply_channels`, in place
    on `img` (a copy) and `new` (the old shadow channel), with apply_shadow's
    checks of `share`, `strength` and `remedied`."""
    double = validate_method(double, DOUBLE_MODES, "double")
    n = len(maps)
    wts = np.asarray(share, np.float64)
    if wts.shape != (n, idx.size, 3):
        raise ValueError(
            f"per-pixel `share` must have shape {(n, idx.size, 3)}, got {wts.shape}"
        )
    _check_strength(strength)
    sel = _remedied(remedied, n)
    free = None if sel.all() or double != "channel" else ~sel
    _apply_channels(img, maps, wts, new, strength, double, free, img, new, idx)
    return img, new


def _check_strength(strength) -> None:
    if not 0.0 <= float(strength) <= 1.0:
        raise ValueError(f"`strength` must be in [0, 1], got {strength}")


def _remedied(remedied, n) -> np.ndarray:
    """(n,) bool: the lights the 'channel' remedy reduces (all for None)."""
    sel = np.ones(n, bool) if remedied is None else np.asarray(remedied, bool)
    if sel.shape != (n,):
        raise ValueError(f"`remedied` must have {n} values, got {sel.size}")
    return sel


def old_shadow(shadow, shape, dtype=np.float64) -> np.ndarray:
    """The ``shadow`` channel as :func:`apply_shadow` reads it: in 0 .. 1
    (NaN and -inf 0, +inf 1), as `dtype`; zeros where there is none.

    float32 gives the float64 result's values rounded (the clip's bounds
    are exact in both, and a float64 beyond float32's range rounds to an
    infinity that maps to the same bound; a negative float64 below
    float32's smallest denormal reads -0 instead of 0), in one fresh array.
    """
    if shadow is None:
        return np.zeros(shape, dtype)
    with np.errstate(over="ignore"):  # float64 past float32's range: inf
        # a copy (the fixes below are in place), C-ordered whatever the
        # input's layout: the compiled pass writes through flat views
        old = np.array(shadow, dtype, order="C")
    if old.shape != tuple(shape):
        raise ValueError(f"`shadow` must have shape {tuple(shape)}, got {old.shape}")
    # NaN reads 0; the clip takes +inf to 1 and -inf to 0 (nan_to_num's
    # infinities too, and its two more passes over the image)
    np.copyto(old, 0.0, where=np.isnan(old))
    return np.clip(old, 0, 1, out=old)


def _weigh(wts, black, img):
    """The blocked share of each pixel, (M, N), and of each channel, (M, N, 3)
    for per-channel shares (else None)."""
    if wts.ndim == 1:
        return np.clip(np.tensordot(wts, black, axes=1), 0.0, 1.0), None
    if wts.ndim == 3:
        return np.clip((wts * black).sum(0), 0.0, 1.0), None
    # One light at a time into one (M, N, 3) sum, in the lights' order: the
    # values of (wts * black[..., None]).sum(0) without its (L, M, N, 3)
    # temporary
    per_channel = np.zeros(wts.shape[1:])
    for w, b in zip(wts, black, strict=True):
        per_channel += w * b[..., None]
    np.clip(per_channel, 0.0, 1.0, out=per_channel)
    # The pixel's blocked share: of its total colour (the channels' mean
    # where it is black)
    colour = np.maximum(img[..., :3].astype(np.float64), 0.0)
    total = _sum3(colour)
    with np.errstate(invalid="ignore", divide="ignore"):
        cast = np.where(
            total > 0, _sum3(per_channel * colour) / total, _sum3(per_channel) / 3
        )
    return cast, per_channel


def _sum3(a):
    """a[..., 0] + a[..., 1] + a[..., 2]: numpy's sum over a last axis of 3,
    which adds in this order, without its slow reduction over a short axis
    (and so its mean, that sum over 3)."""
    return a[..., 0] + a[..., 1] + a[..., 2]


def _apply_compiled(img, maps, wts, shadow, strength, double):
    """apply_shadow's numpy arithmetic in one compiled pass per pixel."""
    from ._shade_kernels import darken

    h, w = img.shape[:2]
    if shadow is None:
        old = np.zeros(0)
    else:
        old = np.asarray(shadow)
        if old.shape != (h, w):
            raise ValueError(f"`shadow` must have shape {(h, w)}, got {old.shape}")
        old = np.ascontiguousarray(old).reshape(-1)
    out = np.empty((h * w, 4), np.float32)
    new = np.empty(h * w, np.float32)
    darken(np.ascontiguousarray(img).reshape(-1, 4),
           np.ascontiguousarray(maps).reshape(len(maps), -1), wts, old,
           float(strength), double == "channel", out, new)  # fmt: skip
    return out.reshape(h, w, 4), new.reshape(h, w)


def _channels_compiled(maps, shadow, double) -> bool:
    """Whether :func:`_apply_channels` gives apply_shadow's numpy values:
    float32 maps, a float32 shadow channel (or none; its float32 reading is
    then exact) and a remedy other than 'selfmap'."""
    return (
        double != "selfmap"
        and maps.dtype == np.float32
        and (shadow is None or np.asarray(shadow).dtype == np.float32)
    )


def _apply_channels(img, maps, wts, old, strength, double, free, out, new, idx=None):
    """apply_shadow's per-channel arithmetic (shares (L, ..., 3) of the
    pixels `idx` of the flattened image, every pixel when None) in one
    compiled pass per pixel, the same float64 operations in the same order
    (``_reshadow_native.shade_channels``), into `out` (h, w, 4) and `new`
    (h, w), which may be `img` and `old` (the shadow channel as
    :func:`old_shadow` reads it in float32). `free`: the lights the
    'channel' remedy leaves alone (None: none)."""
    import _reshadow_native

    if not (out.flags.c_contiguous and new.flags.c_contiguous):
        # flat views of them are what the pass writes
        raise ValueError("`out` and `new` must be C-contiguous")
    if idx is not None and len(idx) == 0:
        return  # no pixel (an empty index array would mean all of them)
    n = out.shape[0] * out.shape[1]
    _reshadow_native.shade_channels(
        np.ascontiguousarray(img).reshape(-1, 4),
        np.zeros(0, np.int64) if idx is None else np.ascontiguousarray(idx, np.int64),
        np.ascontiguousarray(maps).reshape(len(maps), n),
        np.ascontiguousarray(wts, np.float64).reshape(len(maps), -1, 3),
        np.zeros(0, bool) if free is None else np.ascontiguousarray(free, bool),
        old.reshape(-1), float(strength), double == "channel",
        out.reshape(-1, 4), new.reshape(-1),
    )  # fmt: skip


def _as_maps(m, shape, name, keep_float=False) -> np.ndarray:
    a = np.asarray(m)
    if not (keep_float and a.dtype in (np.float32, np.float64)):
        a = a.astype(np.float64)
    if a.ndim == 2:
        a = a[None]
    if a.ndim != 3 or a.shape[1:] != tuple(shape) or a.shape[0] == 0:
        raise ValueError(
            f"`{name}` must have shape {tuple(shape)} or (L, *{tuple(shape)}), "
            f"got {np.asarray(m).shape}"
        )
    return a
