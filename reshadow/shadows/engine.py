"""The shadow engine: one path from depth images to their shadows.

Every entry point (:func:`reshadow_pair`, :func:`cast_shadow_maps`, the
command line, jobs and their plans, Dask frames) runs these stages, with one
:class:`reshadow.shadows.settings.ShadowSettings`:

1. **prepare** the geometry of each image: quantized depth de-terraced
   (:func:`reshadow.shadows.geometry.geometry_depth`), casters segmented
   (:func:`reshadow.shadows.geometry.caster_labels`);
2. **build** each caster (:func:`reshadow.shadows.geometry.build_caster`):
   downsampled to ``density``, reconstructed with its ``back`` and ``hidden``
   completion, decimated, put in the backend's structure (a BVH for the ray
   cast);
3. **blocked fractions** of each receiver's pixels per light
   (:func:`blocked_fractions`): the backend's, with the receiver's ray
   offsets (a quantization step off quantized depth), supersampling and
   ``receiver_density``; a dome's, the part of each pixel's sky the caster
   hides and its own reconstruction does not (:mod:`reshadow.shadows.dome`);
4. **filter and apply** (:func:`shade`): each light's map filtered (thesis
   5.2), the colour darkened by each light's share of it
   (:func:`reshadow.shadows.apply.apply_shadow`; the shares from the light
   groups, from the lights' irradiance at each pixel
   (:mod:`reshadow.shadows.shares`), or the thesis' constant strength), the
   ``shadow`` channel updated.
"""

from __future__ import annotations

import inspect
import logging
import time
from dataclasses import replace

import numpy as np

from .antialias import refine_edges, subpixel_points
from .geometry import Caster, build_caster, caster_labels, geometry_depth, ray_caster
from .settings import ShadowSettings, resolve

__all__ = [
    "blocked_fractions",
    "full_shadow_strength",
    "cast_shadow_maps",
    "reshadow_pair",
    "settings_of",
    "shade",
    "shadow_maps",
]


log = logging.getLogger("reshadow.shadows")


def settings_of(settings=None, quality=None, **knobs) -> ShadowSettings:
    """The settings of a call: `settings` as given, or `quality` + `knobs`."""
    if settings is None:
        return resolve(quality, **knobs)
    if quality is not None or any(v is not None for v in knobs.values()):
        raise TypeError("give either `settings` or `quality` and knobs, not both")
    if not isinstance(settings, ShadowSettings):
        raise TypeError(
            f"`settings` must be a ShadowSettings, got {type(settings).__name__}"
        )
    return settings


# --------------------------------------------------------------------------
# 3. blocked fractions


def _ray_knobs(receiver, z, settings) -> dict:
    """Ray origins' offsets and normals of a receiver, for the ray cast.

    Quantized depth is known to half a step: rays start a step off the
    receiver (or the usual magnitude-scaled offset, if larger). With
    ``double='selfmap'`` the cast and the self-shadow rays share origins
    a pixel's footprint off the receiver (its own facets are that close),
    so that the two maps agree where both are dark.
    """
    if settings.method != "raycast" or not (
        receiver.zstep or settings.double == "selfmap"
    ):
        return {}
    from .._constants import RAY_OFFSET_ABS, RAY_OFFSET_REL

    pts = receiver.camera.points(z)
    if settings.double == "selfmap":
        from .caster import grid_normals

        off = _footprint(pts)
        if receiver.zstep:
            off = np.fmax(off, receiver.zstep)
        return dict(normals=grid_normals(pts), offset=off)
    usual = RAY_OFFSET_REL * np.linalg.norm(pts, axis=-1) + RAY_OFFSET_ABS
    return dict(offset=np.fmax(usual, receiver.zstep))


def _footprint(points: np.ndarray) -> np.ndarray:
    """Distance to the neighbouring pixel's point (NaN-safe), shape (M, N)."""
    d = np.full(points.shape[:2], np.nan)
    for axis in (1, 0):
        diff = np.linalg.norm(np.diff(points, axis=axis), axis=-1)
        pad = [(0, 0), (0, 0)]
        pad[axis] = (0, 1)
        f = np.pad(diff, pad, constant_values=np.nan)
        b = np.pad(diff, [(p[1], p[0]) for p in pad], constant_values=np.nan)
        d = np.fmin(d, np.fmin(f, b))
    return d


def blocked_fractions(receiver, caster: Caster, lights, settings: ShadowSettings):
    """Per-light blocked fraction of a receiver's pixels, (L, M, N) float32.

    0 lit .. 1 blocked; NaN where the receiver has no depth.

    Parameters
    ----------
    receiver : DepthImage
    caster : Caster
        From :func:`~reshadow.shadows.geometry.build_caster` with the same `settings`.
    lights : sequence of Light
        Camera space. The backend never sees dome lights: their rows are 0
        here (NaN where the receiver has no depth); :func:`reshadow_pair`
        fills them with the sky the caster hides (:mod:`reshadow.shadows.dome`).
    settings : ShadowSettings
    """
    lights = list(lights)
    cast = [i for i, light in enumerate(lights) if light.casts_shadows]
    if len(cast) < len(lights):
        out = np.zeros((len(lights), *receiver.shape), np.float32)
        if cast:
            f = _blocked_fractions(receiver, caster, [lights[i] for i in cast],
                                   settings)  # fmt: skip
            out[cast] = f
            out[:, np.isnan(f[0])] = np.nan
        else:
            out[:, ~receiver.has_depth] = np.nan
        return out
    return _blocked_fractions(receiver, caster, lights, settings)


def _blocked_fractions(receiver, caster: Caster, lights, settings: ShadowSettings):
    from .backends import METHODS

    backend = METHODS[settings.method]
    cam = receiver.camera
    z = geometry_depth(receiver)
    knobs = settings.backend_knobs()
    if settings.method == "raycast":
        knobs["engine"] = settings.engine
    ray = _ray_knobs(receiver, z, settings)
    lights = list(lights)
    of_depth = getattr(backend, "fraction_of_depth", None)
    n = settings.supersample
    if (
        n == 1
        and not ray
        and of_depth is not None
        and set(knobs) <= set(inspect.signature(of_depth).parameters)
    ):
        # the backend makes the receivers' points itself (only those it needs)
        f = of_depth(
            z, cam, caster.obj, lights, samples=settings.samples, per_light=True,
            **knobs,
        )  # fmt: skip
    else:
        f = _supersampled(backend, receiver, z, caster, lights, settings, knobs, ray)
    f = f.astype(np.float32)
    if settings.antialias > n:
        # shadow edges' pixels integrated over more points than the rest
        f = refine_edges(f, receiver, z, backend, caster.obj, lights,
                         n=settings.antialias, samples=settings.samples,
                         knobs=knobs, ray=ray)  # fmt: skip
    return f


def _supersampled(backend, receiver, z, caster, lights, settings, knobs, ray):
    """(L, M, N) fractions, each pixel the mean of n x n sub-samples."""
    from ..camera import subsample_offsets

    cam = receiver.camera
    n = settings.supersample
    centre = cam.points(z)
    if n > 1:
        from .caster import grid_normals

        nrm = grid_normals(centre)
    acc = None
    offsets = subsample_offsets(n)
    for off in offsets:
        pts = centre if n == 1 else subpixel_points(cam, z, centre, nrm, off)
        f = backend.fraction(
            pts, caster.obj, lights, samples=settings.samples, per_light=True,
            **knobs, **ray,
        )  # fmt: skip
        acc = f if acc is None else acc + f
    return acc / len(offsets)


# --------------------------------------------------------------------------
# 4. filter and apply


def shadow_maps(fractions, settings: ShadowSettings, depth) -> np.ndarray:
    """Filtered shadow maps (L, M, N) float32, 1 lit: each ``1 - fraction``."""
    from .filtering import filter_shadow_map

    return np.stack(
        [
            filter_shadow_map(
                1.0 - f, kind=settings.filter, width=settings.width, depth=depth
            )
            for f in fractions
        ]
    ).astype(np.float32)


def shade(receiver, fractions, lights, settings: ShadowSettings, *, own=None,
          sky=None):  # fmt: skip
    """`receiver` darkened by the blocked `fractions` (L, M, N) of `lights`.

    How much each blocked light takes (``strength='auto'``, :func:`_darkening`):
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
        From :func:`blocked_fractions` (a dome's row: its blocked part of
        the sky, :mod:`reshadow.shadows.dome`).
    lights : sequence of Light
    settings : ShadowSettings
    own : ndarray of shape (L, M, N), optional
        The receiver's blocked fractions by its own reconstruction, for
        ``double='selfmap'``.
    sky : ndarray of shape (M, N), optional
        The sky the receiver's own geometry leaves it (``V_own``), for a
        dome's share; None: all of it.

    Returns
    -------
    DepthImage
        A copy with darkened colour (and light-group layers) and the updated
        ``shadow`` channel.
    """
    from .apply import apply_shadow

    maps = shadow_maps(fractions, settings, receiver.z)
    strength, share, groups = _darkening(receiver, lights, settings, own=own, sky=sky)
    self_map = None if own is None else 1.0 - np.nan_to_num(own, nan=0.0)
    # A dome's share, where it has one, is no second shadow: the 'channel'
    # remedy leaves it alone (apply_shadow's `remedied`)
    remedied = None
    if np.ndim(share) > 1:
        remedied = [light.type != "dome" for light in lights]
    rgba, shadow = apply_shadow(
        receiver.rgba, maps, strength=strength, share=share,
        shadow=receiver.channels.get("shadow"), self_map=self_map,
        double=settings.double, remedied=remedied,
    )  # fmt: skip
    channels = dict(receiver.channels)
    channels["shadow"] = shadow
    if groups:
        from .shares import darkened_groups

        channels.update(darkened_groups(receiver, rgba, maps, lights, groups))
    return replace(receiver, rgba=rgba, channels=channels)


def _mode(receiver, lights, settings: ShadowSettings):
    """(mode, groups): how shadows darken, 'explicit', 'groups',
    'radiometry' or 'thesis' (:func:`shade`), and the receiver's light-group
    channels of the `lights` (name -> its R, G, B channel names)."""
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
    mode, _ = _mode(receiver, list(lights), settings)
    if mode == "explicit":
        return float(settings.strength)
    return THESIS_STRENGTH if mode == "thesis" else 1.0


def _darkening(receiver, lights, settings: ShadowSettings, *, own=None, sky=None):
    """(strength, share, groups) for :func:`apply_shadow`, by :func:`_mode`:
    exact shares from the receiver's light groups (groups: name -> its R, G,
    B channel names), each pixel's shares of the lights' irradiance, or the
    lights' shares of the whole image (groups None); logged."""
    from .knobs import THESIS_STRENGTH
    from .lights import light_shares

    lights = list(lights)
    mode, groups = _mode(receiver, lights, settings)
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
        pts, nrm = receiver_frame(receiver)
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
    return 1.0, group_shares(receiver, lights, groups), groups


# --------------------------------------------------------------------------
# entry points


def _view_and_lights(x, y, lights, what):
    """The two images' cameras (one view) and their lights: given, or
    both's."""
    from ..camera import require_same_view
    from .lights import union_lights

    cx = x.require_camera(what)
    cy = y.require_camera(what)
    require_same_view(cx, cy, (x.name, y.name))
    if lights is None:
        lights = union_lights(x.camera_lights(), y.camera_lights())
    return list(lights)


def _with_domes(receiver, fractions, lights, other, own, settings):
    """`fractions` with each dome light's row its blocked part of the sky,
    and the sky the receiver's own geometry leaves it (None without domes).

    `other` and `own`: the other layer's and the receiver's own
    :func:`~reshadow.shadows.geometry.ray_caster` (None: empty).
    """
    domes = [i for i, light in enumerate(lights) if light.type == "dome"]
    if not domes or other is None:
        return fractions, None
    from .dome import dome_occlusion
    from .shares import receiver_frame

    pts, nrm = receiver_frame(receiver)
    blocked, sky = dome_occlusion(
        pts, nrm, other, own, samples=settings.samples, offset=receiver.zstep or None
    )
    out = np.array(fractions, np.float32)
    out[domes] = blocked
    return out, sky


def reshadow_pair(
    a,
    b,
    *,
    settings: ShadowSettings | None = None,
    quality: str | None = None,
    lights=None,
    labels_a=None,
    labels_b=None,
    stats: dict | None = None,
    **knobs,
):
    """Give two depth images of one view the shadows they cast on each other.

    A's visible surface is reconstructed and shadows B (thesis chapter 5);
    with ``mutual`` (the default), B's shadows A as well.

    Parameters
    ----------
    a, b : DepthImage
        The same view (:func:`reshadow.camera.require_same_view`).
    settings : ShadowSettings, optional
        Every knob; else resolved from `quality` and `knobs`
        (:func:`reshadow.shadows.settings.resolve`).
    quality : {'thesis', 'draft', 'default', 'final'}, optional
        The preset; None: 'default'.
    lights : sequence of Light, optional
        Lights in the shared camera space. None: the union of both files'
        lights, each carried into camera space by its own file's
        ``worldToCamera``, every distinct light once. A dome light darkens
        each receiver by the sky the other layer hides from it
        (:mod:`reshadow.shadows.dome`), where its share is known (light
        groups, or every light's intensity: :func:`shade`).
    labels_a, labels_b : ndarray of int, shape (M, N), optional
        Region labels of each image (else
        :func:`~reshadow.shadows.geometry.caster_labels`).
    stats : dict, optional
        Filled with ``shadow_s``, the seconds spent building casters and
        computing blocked fractions, and ``settings``.
    **knobs
        Knobs of :data:`reshadow.shadows.settings.KNOBS` (``samples``,
        ``method``, ``strength``, ``double``, ``mutual`` ...), each over the
        preset's.

    Returns
    -------
    a2, b2 : DepthImage
        Copies with darkened colour and updated ``shadow`` channel (A comes
        back unchanged when not ``mutual``). When there are no lights, or a
        caster is empty, the receivers come back unchanged (and the reason
        is logged at INFO level).

    Notes
    -----
    Awkward lights give finite results (tests/reshadow/test_shadow.py): a
    point light inside a caster's bounding box is handled like any other (a
    light enclosed by a closed caster shadows every receiver point); a light
    at a caster vertex lights what it would light from just off the caster
    on the receiver's side; lights behind the camera need nothing special; a
    directional light parallel to a receiving plane never shadows the plane
    by itself; any number of lights each remove their own share.
    """
    s = settings_of(settings, quality, **knobs)
    lights = _view_and_lights(a, b, lights, "reshadowing")
    if lights:
        s.check_memory(a.shape, len(lights))  # before any work (--maxmemory)
    if stats is not None:
        stats["settings"] = s
        stats["shadow_s"] = 0.0
    if not lights:
        log.info(
            "reshadow: neither %s nor %s has lights: unchanged",
            a.name, b.name,
        )  # fmt: skip
        return a, b
    t0 = time.perf_counter()
    given = {"a": labels_a, "b": labels_b}
    images = {"a": a, "b": b}
    casters: dict = {}

    def caster(key):
        if key not in casters:
            img = images[key]
            casters[key] = build_caster(
                img, s, labels=caster_labels(img, s, given[key])
            )
        return casters[key]

    def rays(key):
        """The caster of `key` for rays of any direction (a dome's)."""
        if ("rays", key) not in casters:
            img = images[key]
            casters["rays", key] = ray_caster(
                caster(key), img, s, labels=caster_labels(img, s, given[key])
            )
        return casters["rays", key]

    domes = any(light.type == "dome" for light in lights)

    def shade_by(recv_key, cast_key):
        recv, by = images[recv_key], caster(cast_key)
        if by.is_empty:
            log.info(
                "reshadow: %s has no surface to cast shadows: %s unchanged",
                by.name, recv.name,
            )  # fmt: skip
            return recv, 0.0
        t = time.perf_counter()
        frac = blocked_fractions(recv, by, lights, s)
        own = None
        if s.double == "selfmap":
            mine = caster(recv_key)
            own = (np.zeros_like(frac) if mine.is_empty
                   else blocked_fractions(recv, mine, lights, s))  # fmt: skip
        sky = None
        if domes and _mode(recv, lights, s)[0] in ("groups", "radiometry"):
            frac, sky = _with_domes(recv, frac, lights, rays(cast_key),
                                    rays(recv_key), s)  # fmt: skip
        spent = time.perf_counter() - t
        return shade(recv, frac, lights, s, own=own, sky=sky), spent

    built = time.perf_counter() - t0
    b2, tb = shade_by("b", "a")
    a2, ta = shade_by("a", "b") if s.mutual else (a, 0.0)
    if stats is not None:
        stats["shadow_s"] = built + tb + ta
    return a2, b2


def cast_shadow_maps(
    receiver,
    caster,
    *,
    settings: ShadowSettings | None = None,
    quality: str | None = None,
    lights=None,
    labels=None,
    **knobs,
):
    """The shadow maps a caster image casts on a receiver image, per light.

    The caster is built (:func:`~reshadow.shadows.geometry.build_caster`) and a shadow
    ray (or the backend's equivalent) goes from every receiver pixel to every light
    (thesis 5.1); each light's map is then filtered (thesis 5.2).

    Parameters
    ----------
    receiver, caster : DepthImage
        The same view.
    settings, quality, lights, **knobs
        As :func:`reshadow_pair`.
    labels : ndarray of int, shape (M, N), optional
        Region labels of the caster (else
        :func:`~reshadow.shadows.geometry.caster_labels`).

    Returns
    -------
    maps : ndarray of float32, shape (L, M, N)
        1 lit .. 0 shadowed per light; NaN where the receiver has no depth.
        L = 0 when there are no lights.
    lights : list of Light
        The lights of the maps, in camera space; a dome's map is the part of
        the sky the caster hides (:mod:`reshadow.shadows.dome`).

    Examples
    --------
    >>> import numpy as np
    >>> from reshadow.camera import Camera
    >>> from reshadow.image import DepthImage
    >>> from reshadow.shadows.lights import Light
    >>> cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=4, height=3)
    >>> wall = DepthImage(None, np.full((3, 4), 5.0), cam)
    >>> nothing = DepthImage(None, np.full((3, 4), np.inf), cam)
    >>> maps, _ = cast_shadow_maps(wall, nothing, lights=[Light("point", (0, 0, 1))])
    >>> maps.shape, float(maps.min())
    ((1, 3, 4), 1.0)
    """
    s = settings_of(settings, quality, **knobs)
    lights = _view_and_lights(receiver, caster, lights, "casting shadows")
    if not lights:
        return np.zeros((0, *receiver.shape), np.float32), lights
    s.check_memory(receiver.shape, len(lights))  # before any work (--maxmemory)
    labels = caster_labels(caster, s, labels)
    built = build_caster(caster, s, labels=labels)
    frac = blocked_fractions(receiver, built, lights, s)
    if any(light.type == "dome" for light in lights) and not built.is_empty:
        own = caster_labels(receiver, s, None)
        mine = build_caster(receiver, s, labels=own)
        frac, _ = _with_domes(
            receiver, frac, lights, ray_caster(built, caster, s, labels=labels),
            ray_caster(mine, receiver, s, labels=own), s,
        )  # fmt: skip
    return shadow_maps(frac, s, receiver.z), lights
