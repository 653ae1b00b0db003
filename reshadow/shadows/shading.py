"""The engine's last stage: each light's blocked fractions filtered into a
shadow map and the receiver darkened by them (:func:`shade`).

How much a blocked light takes (:func:`darkening_mode`) is decided once per
receiver: from its light-group layers, from the lights' irradiance at each
pixel, or the thesis' constant strength. :mod:`reshadow.shadows.engine`
computes the blocked fractions and calls :func:`shade`.
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np

from .settings import ShadowSettings, resolve

__all__ = ["darkening_mode", "full_shadow_strength", "shade", "shadow_maps"]


log = logging.getLogger("reshadow.shadows")


def shadow_maps(fractions, settings: ShadowSettings, depth) -> np.ndarray:
    """Filtered shadow maps (L, M, N) float32, 1 lit: each ``1 - fraction``."""
    from .filtering import filter_shadow_map

    f = np.asarray(fractions)
    out = np.empty(f.shape, np.float32)
    lit = np.empty(f.shape[1:], np.float32)
    for i, fi in enumerate(f):
        # 1 - f made in float32 as the float32 fractions give it, in one
        # buffer for every light
        np.subtract(np.float32(1.0), fi, out=lit, casting="unsafe")
        out[i] = filter_shadow_map(lit, kind=settings.filter, width=settings.width,
                                   depth=depth)  # fmt: skip
    return out


def shade(receiver, fractions, lights, settings: ShadowSettings, *, own=None,
          sky=None, mode=None, frame=None, frame_at=None):  # fmt: skip
    """`receiver` darkened by the blocked `fractions` (L, M, N) of `lights`.

    How much each blocked light takes (``strength='auto'``,
    :func:`darkening_mode`):
    where the receiver carries the light-group layers of all the `lights`
    (:func:`reshadow.io.light_groups`, matched by the lights' names), each
    pixel loses exactly the blocked part of each light's own colour there,
    and the group layers are darkened with it; else, where every light gives
    its intensity, each pixel loses the blocked part of each light's share
    of its irradiance (:mod:`reshadow.shadows.shares`); else each light
    removes the thesis' 0.5 of its share of the colour
    (:func:`reshadow.shadows.lights.light_shares`). An explicit ``strength``
    is the thesis' formula with that strength over the last shares.

    Parameters
    ----------
    receiver : DepthImage
    fractions : ndarray of shape (L, M, N)
        From :func:`reshadow.shadows.engine.blocked_fractions` (a dome's
        row: its blocked part of the sky, :mod:`reshadow.shadows.dome`).
    lights : sequence of Light
    settings : ShadowSettings
    own : ndarray of shape (L, M, N), optional
        The receiver's blocked fractions by its own reconstruction, for
        ``double='selfmap'``.
    sky : ndarray of shape (M, N), optional
        The sky the receiver's own geometry leaves it (``V_own``), for a
        dome's share; None: all of it.
    mode : tuple, optional
        ``(mode, groups)`` of :func:`darkening_mode` for `receiver`,
        `lights` and `settings`, where the caller has it already; None:
        computed here.
    frame : callable, optional
        ``frame()`` -> the receiver's points and normals, (M, N, 3) each, as
        :func:`~reshadow.shadows.shares.receiver_frame` makes them, or
        None; called once, where the irradiance shares need them, and may
        hand over its only reference (the arrays are then freed as soon as
        the shadowed pixels' are read). None, or a None answer: the shares
        make them at the shadowed pixels, by `frame_at` where it is given.
    frame_at : callable, optional
        ``frame_at(rows, cols)`` -> the points and normals (K, 3) of those
        pixels, the same values (:meth:`reshadow.shadows.casters.Frame.at`);
        None: :func:`~reshadow.shadows.shares.receiver_frame` makes them.

    Returns
    -------
    DepthImage
        A new image with darkened colour (and light-group layers) and the
        updated ``shadow`` channel; where nothing darkens, its colour is the
        receiver's own array.
    """
    from .apply import apply_shadow, apply_shadow_at

    lights = list(lights)
    if mode is None:
        mode = darkening_mode(receiver, lights, settings)
    if _nothing_darkens(receiver, fractions, settings, own, mode):
        # apply_shadow_at with no pixel: the colour as it is (shared, not
        # copied), the shadow channel at its old value
        from .apply import old_shadow

        channels = dict(receiver.channels)
        channels["shadow"] = old_shadow(receiver.channels.get("shadow"),
                                        receiver.shape, np.float32)  # fmt: skip
        return replace(receiver, channels=channels)
    maps = shadow_maps(fractions, settings, receiver.z)
    self_map = None if own is None else 1.0 - np.nan_to_num(own, nan=0.0)
    at = None
    if mode[0] in ("groups", "radiometry"):
        # Per-pixel shares are needed only where a shadow falls: elsewhere
        # apply_shadow leaves the pixel as it is
        at = _shadowed(maps, self_map if settings.double == "selfmap" else None)
    strength, share, groups = _darkening(receiver, lights, settings, mode,
                                         own=own, sky=sky, at=at, frame=frame,
                                         frame_at=frame_at)  # fmt: skip
    # A dome's share, where it has one, is no second shadow: the 'channel'
    # remedy leaves it alone (apply_shadow's `remedied`)
    remedied = None
    if np.ndim(share) > 1:
        remedied = [light.type != "dome" for light in lights]
    kw = dict(strength=strength, share=share, shadow=receiver.channels.get("shadow"),
              self_map=self_map, double=settings.double, remedied=remedied)  # fmt: skip
    if at is None:
        rgba, shadow = apply_shadow(receiver.rgba, maps, **kw)
    else:
        rgba, shadow = apply_shadow_at(receiver.rgba, maps, at, **kw)
    channels = dict(receiver.channels)
    channels["shadow"] = shadow
    if groups:
        from .shares import darkened_groups

        channels.update(darkened_groups(receiver, rgba, maps, lights, groups))
    return replace(receiver, rgba=rgba, channels=channels)


def _nothing_darkens(receiver, fractions, settings, own, mode) -> bool:
    """Whether :func:`shade` darkens no pixel of `receiver` and its general
    path would end in :func:`~reshadow.shadows.apply.apply_shadow_at` with
    no pixel to shade: shares by the lights' radiometry (no light-group
    layer to clip, no self map), and no blocked fraction above 0 (every
    filter keeps a lit map lit)."""
    f = np.asarray(fractions)
    return (
        own is None
        and settings.double != "selfmap"
        and mode[0] == "radiometry"
        and not mode[1]
        and f.shape[1:] == receiver.shape
        and not np.any(f > 0)
    )


def darkening_mode(receiver, lights, settings: ShadowSettings):
    """How shadows darken `receiver` (:func:`shade`).

    Parameters
    ----------
    receiver : DepthImage
    lights : list of Light
    settings : ShadowSettings

    Returns
    -------
    mode : {'explicit', 'groups', 'radiometry', 'thesis'}
        An explicit ``strength``; else the light groups' exact shares, each
        pixel's shares of the lights' irradiance, or the thesis' strength.
    groups : dict of str to tuple of str
        The receiver's light-group channels of the `lights` (name -> its R,
        G, B channel names).
    """
    if settings.strength != "auto":
        return "explicit", {}
    groups = {}
    if receiver.channels and lights:
        from ..io.lightgroups import light_group_channels

        groups = light_group_channels(receiver, lights=lights)
    if lights and all(light.name in groups for light in lights):
        return "groups", groups
    if lights and all(light.intensity_given for light in lights):
        return "radiometry", groups
    return "thesis", groups


def full_shadow_strength(receiver, lights, settings: ShadowSettings | None = None):
    """What a full shadow removes of a blocked light's share in `receiver`.

    The `settings`' strength, or under ``strength='auto'`` 1 where the light
    groups or the lights' radiometry say each light's share exactly, else
    the thesis' 0.5 (:func:`shade`).
    """
    from .knobs import THESIS_STRENGTH

    settings = resolve() if settings is None else settings
    mode, _ = darkening_mode(receiver, list(lights), settings)
    if mode == "explicit":
        return float(settings.strength)
    return THESIS_STRENGTH if mode == "thesis" else 1.0


def _shadowed(maps, self_map=None) -> np.ndarray:
    """(M, N) bool: the pixels some map darkens, for :func:`apply_shadow`
    (a blackness ``1 - S`` above 0: S below 1 and finite, NaN being lit);
    with `self_map` (``double='selfmap'``) also those its own maps darken,
    whose ``shadow`` channel they raise."""
    out = np.zeros(maps.shape[1:], bool)
    for m in [*maps, *([] if self_map is None else self_map)]:
        out |= (m < 1) & np.isfinite(m)
    return out


def _darkening(receiver, lights, settings: ShadowSettings, how, *, own=None,
               sky=None, at=None, frame=None, frame_at=None):  # fmt: skip
    """(strength, share, groups) for :func:`apply_shadow`, by `how`
    (:func:`darkening_mode`'s ``(mode, groups)``):
    exact shares from the receiver's light groups (groups: name -> its R, G,
    B channel names), each pixel's shares of the lights' irradiance, or the
    lights' shares of the whole image (groups None); logged. Per-pixel
    shares at the pixels of `at` ((M, N) bool) only where it is given: (L,
    K, 3) in ``np.nonzero(at)`` order. `frame`, `frame_at`: as :func:`shade`
    takes them."""
    from .knobs import THESIS_STRENGTH
    from .lights import light_shares

    lights = list(lights)
    mode, groups = how
    if mode == "explicit":
        return float(settings.strength), light_shares(lights), None
    missing = [i for i, light in enumerate(lights) if light.name not in groups]
    names = ", ".join(lights[i].name or f"{i} (unnamed)" for i in missing)
    plural = "s" if len(missing) > 1 else ""
    why = (
        f"light groups {', '.join(groups)} do not cover light{plural} {names}"
        if groups
        else "no light-group layers"
    )
    if mode == "radiometry":
        from .shares import radiometric_shares, receiver_frame

        log.info(
            "%s: %s; every light gives its intensity: each shadow removes its "
            "light's share of the irradiance at each pixel", receiver.name, why,
        )  # fmt: skip
        # The shadowed pixels in np.nonzero(at) order, by their flat index:
        # a take of rows of the flat grids, far cheaper than indexing the
        # (M, N, 3) grids by rows and columns
        flat = None if at is None else np.flatnonzero(at)
        made = None if frame is None else frame()
        if made is None:
            idx = None if flat is None else np.divmod(flat, at.shape[1])
            if idx is not None and frame_at is not None:
                pts, nrm = frame_at(*idx)
            else:
                pts, nrm = receiver_frame(receiver, at=idx)
        else:
            pts, nrm = made if flat is None else (
                np.take(a.reshape(-1, 3), flat, axis=0) for a in made)  # fmt: skip
            del made  # the grids' last reference where `frame` handed it over
        if flat is not None:
            sky = None if sky is None else np.take(np.asarray(sky).reshape(-1), flat)
            if own is not None:
                own = np.asarray(own)
                own = np.take(own.reshape(len(own), -1), flat, axis=1)
        share = radiometric_shares(
            lights, pts, nrm, samples=settings.samples, sky=sky, own=own
        )
        return 1.0, share, None
    if mode == "thesis":
        dark = [light.name or f"{i} (unnamed)" for i, light in enumerate(lights)
                if not light.intensity_given]  # fmt: skip
        if dark:
            why += (
                f" and light{'s' if len(dark) > 1 else ''} {', '.join(dark)} "
                f"give{'' if len(dark) > 1 else 's'} no intensity"
            )
        log.info("%s: %s: strength %g (the thesis')", receiver.name, why,
                 THESIS_STRENGTH)  # fmt: skip
        return THESIS_STRENGTH, light_shares(lights), None
    from .shares import group_shares

    log.info(
        "%s: light groups %s: each shadow removes its light's own colour",
        receiver.name, ", ".join(groups),
    )  # fmt: skip
    return 1.0, group_shares(receiver, lights, groups, at=at), groups
