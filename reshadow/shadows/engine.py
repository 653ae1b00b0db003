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
4. **filter and apply** (:func:`reshadow.shadows.shading.shade`): each
   light's map filtered (thesis 5.2), the colour darkened by each light's
   share of it (:func:`reshadow.shadows.apply.apply_shadow`; the shares from
   the light groups, from the lights' irradiance at each pixel
   (:mod:`reshadow.shadows.shares`), or the thesis' constant strength), the
   ``shadow`` channel updated.

Stages 2 to 4 for one receiver and one caster are :func:`shade_receiver`,
which every entry point that darkens images calls (:func:`reshadow_pair`,
:func:`reshadow.jobs.execute`), each image's casters held by an
:class:`ImageCasters`.
"""

from __future__ import annotations

import inspect
import logging
import time

import numpy as np

from .antialias import refine_edges, subpixel_points
from .casters import Frame, ImageCasters
from .geometry import Caster, geometry_depth
from .settings import ShadowSettings, resolve
from .shading import darkening_mode, full_shadow_strength, shade, shadow_maps

__all__ = [
    "ImageCasters",
    "blocked_fractions",
    "full_shadow_strength",
    "cast_shadow_maps",
    "reshadow_pair",
    "settings_of",
    "shade",
    "shade_receiver",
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


def blocked_fractions(receiver, caster: Caster, lights, settings: ShadowSettings,
                      *, frame=None):  # fmt: skip
    """Per-light blocked fraction of a receiver's pixels, (L, M, N) float32.

    0 lit .. 1 blocked; NaN where the receiver has no depth.

    Parameters
    ----------
    receiver : DepthImage
    caster : Caster
        From :func:`~reshadow.shadows.geometry.build_caster` with the same `settings`.
    lights : sequence of Light
        Camera space. The backend never sees dome lights: their rows are 0
        here (NaN where the receiver has no depth); :func:`shade_receiver`
        fills them with the sky the caster hides (:mod:`reshadow.shadows.dome`).
    settings : ShadowSettings
    frame : callable, optional
        ``frame()`` -> the receiver's points and normals
        (:func:`~reshadow.shadows.shares.receiver_frame`'s), made once for its
        passes (:func:`shade_receiver`); None: each pass makes its own.
    """
    lights = list(lights)
    cast = [i for i, light in enumerate(lights) if light.casts_shadows]
    if len(cast) < len(lights):
        out = np.zeros((len(lights), *receiver.shape), np.float32)
        if cast:
            f = _blocked_fractions(receiver, caster, [lights[i] for i in cast],
                                   settings, frame)  # fmt: skip
            out[cast] = f
            np.copyto(out, np.nan, where=np.isnan(f[0]))  # every row
        else:
            np.copyto(out, np.nan, where=~receiver.has_depth)
        return out
    return _blocked_fractions(receiver, caster, lights, settings, frame)


def _blocked_fractions(receiver, caster: Caster, lights, settings: ShadowSettings,
                       frame=None):  # fmt: skip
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
    params = set() if of_depth is None else set(inspect.signature(of_depth).parameters)
    if n == 1 and not ray and of_depth is not None and set(knobs) <= params:
        # the backend makes the receivers' points itself (only those it needs)
        extra = {"frame": frame} if frame is not None and "frame" in params else {}
        f = of_depth(
            z, cam, caster.obj, lights, samples=settings.samples, per_light=True,
            **knobs, **extra,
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
# one receiver by one caster


def shade_receiver(
    receiver,
    caster: ImageCasters | None,
    lights,
    settings: ShadowSettings,
    *,
    own: ImageCasters | None = None,
    traced=None,
    stats: dict | None = None,
):
    """`receiver` darkened by the shadows `caster` casts on it.

    The blocked fractions of the `traced` lights
    (:func:`blocked_fractions`); with ``double='selfmap'`` the receiver's
    own (every light's); for dome lights, where their share is known (light
    groups or every light's intensity, :func:`darkening_mode`), the part of
    the sky `caster` hides and the sky the receiver's own geometry leaves it
    (:mod:`reshadow.shadows.dome`); then :func:`shade`.

    Parameters
    ----------
    receiver : DepthImage
        Its colour as it stands (an earlier caster's shadows included).
    caster : ImageCasters or None
        The other image's; None only where no light is `traced`.
    lights : sequence of Light
        Camera space.
    settings : ShadowSettings
        The settings `caster` and `own` were made with.
    own : ImageCasters, optional
        The receiver's own geometry, for ``double='selfmap'`` and a dome's
        sky; None: ``ImageCasters(receiver, settings)`` where needed.
    traced : sequence of int, optional
        Indices of the lights whose rays are cast; the others reach every
        point unblocked (the lights a plan culled: what their rays would
        give). None: every light.
    stats : dict, optional
        Its ``shadow_s`` grows by the seconds spent building casters and
        computing blocked fractions.

    Returns
    -------
    DepthImage
        A copy with darkened colour and updated ``shadow`` channel; the
        receiver itself (the reason logged at INFO level) when `caster` has
        no surface. When a plane keeps the receiver and the lights from the
        caster (:mod:`reshadow.shadows.reach`), no ray is cast: every light
        is shaded as untraced, which is what its rays would give.
    """
    lights = list(lights)
    s = settings
    t = time.perf_counter()
    idx = list(range(len(lights))) if traced is None else sorted(traced)
    if idx and caster.built.is_empty:
        log.info(
            "reshadow: %s has no surface to cast shadows: %s unchanged",
            caster.built.name, receiver.name,
        )  # fmt: skip
        return receiver
    how = darkening_mode(receiver, lights, s)
    from . import reach

    # A dome's sky counts where the shares are known (the caster hides sky
    # from any side): then the rays are cast
    counts = how[0] in ("groups", "radiometry")
    dome_sky = counts and any(lt.type == "dome" for lt in lights)
    cast = [lights[i] for i in idx]
    z = lambda: geometry_depth(receiver)  # noqa: E731 - made only if tested
    if idx and not dome_sky and reach.out_of_reach(z, receiver, caster.built, cast, s):
        log.info(
            "reshadow: no shadow ray from %s to its lights can meet %s: none cast",
            receiver.name, caster.built.name,
        )  # fmt: skip
        idx = []  # every light reaches every pixel: what the rays would give
    if own is None:
        own = ImageCasters(receiver, s)
    # The receiver's points and normals, made once for the passes that read
    # them (the lights' rays from every pixel, a dome's sky); the points are
    # those its own caster's reconstruction reads
    frame = Frame(receiver, own.points)
    if len(idx) == len(lights):
        frac = blocked_fractions(receiver, caster.built, lights, s, frame=frame)
    else:
        frac = np.zeros((len(lights), *receiver.shape), np.float32)
        # NaN where no depth, every row (a broadcast mask: no gathered index)
        np.copyto(frac, np.nan, where=~receiver.has_depth)
        if idx:
            frac[idx] = blocked_fractions(
                receiver, caster.built, [lights[i] for i in idx], s, frame=frame
            )
    own_frac = None
    if s.double == "selfmap":
        # The receiver's own shadows do not depend on the other caster:
        # every light's, whatever is traced
        mine = own.built
        own_frac = (np.zeros_like(frac) if mine.is_empty
                    else blocked_fractions(receiver, mine, lights, s,
                                           frame=frame))  # fmt: skip
    sky = None
    if idx and dome_sky:
        domes = [i for i in idx if lights[i].type == "dome"]
        # The sky the receiver saw counts in every light's share, a culled
        # dome's included: computed whenever any light is traced
        other = caster.rays if domes else None
        frac, sky = _with_domes(receiver, frac, domes, other, own.rays, s,
                                shares=how[0] == "radiometry", frame=frame)  # fmt: skip
    if stats is not None:
        stats["shadow_s"] = stats.get("shadow_s", 0.0) + time.perf_counter() - t
    # The points and normals the rays started from, where a pass made them:
    # the irradiance shares read them at the shadowed pixels, and then they
    # are freed (the frame hands them over); no other mode reads them
    take = frame.take if how[0] == "radiometry" else None
    at = frame.at if take is not None and not frame.made else None
    del frame
    return shade(receiver, frac, lights, s, own=own_frac, sky=sky, mode=how,
                 frame=take, frame_at=at)  # fmt: skip


def _with_domes(receiver, fractions, rows, other, own, settings, *, shares=False,
                frame=None):  # fmt: skip
    """`fractions` with the dome rows `rows` their blocked part of the sky,
    and the sky the receiver's own geometry leaves it.

    `other` and `own`: the other layer's and the receiver's own
    :func:`~reshadow.shadows.geometry.ray_caster` (None: empty). The sky
    is needed where the dome is blocked and, when it enters the lights'
    radiometric `shares`, where another light is: elsewhere nothing darkens.
    """
    from .dome import dome_occlusion, sky_step, sparse_dome_occlusion
    from .shares import receiver_frame

    rest = [i for i in range(len(fractions)) if i not in rows]
    if shares and rest and (settings.filter != "none" or settings.double == "selfmap"):
        # A filter spreads the darkening, a self map darkens where the other
        # caster does not: the shares are wanted beyond the blocked pixels
        needed = None
    else:
        with np.errstate(invalid="ignore"):
            needed = np.zeros(receiver.shape, bool) if not (shares and rest) else (
                np.asarray(fractions)[rest] > 0).any(0)  # fmt: skip
    step = settings.sky_density or sky_step(receiver.shape)
    planar = receiver.camera.depth == "planar"
    if frame is not None and not frame.made and step > 1 and planar:
        # No other pass made every pixel's points and normals: the sparse
        # sky makes those of the pixels it casts from only (its depth edges
        # found on the planar depth, the points' camera-space z; a ray
        # depth is not: the whole frame's z then)
        blocked, sky = sparse_dome_occlusion(
            geometry_depth(receiver), frame.at, other, own,
            samples=settings.samples, offset=receiver.zstep or None,
            needed=needed, step=step,
        )  # fmt: skip
    else:
        pts, nrm = receiver_frame(receiver) if frame is None else frame()
        blocked, sky = dome_occlusion(
            pts, nrm, other, own, samples=settings.samples,
            offset=receiver.zstep or None, needed=needed, density=step,
        )  # fmt: skip
    out = np.array(fractions, np.float32)
    out[rows] = blocked
    return out, sky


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
    with ``mutual`` (the default), B's shadows A as well: A's pass then runs
    in a thread beside B's where the machine has the CPUs and the memory
    (the same images as one pass after the other).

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
        groups, or every light's intensity: :func:`shade`;
        :func:`shade_receiver`).
    labels_a, labels_b : ndarray of int, shape (M, N), optional
        Region labels of each image (else
        :func:`~reshadow.shadows.geometry.caster_labels`).
    stats : dict, optional
        Filled with ``shadow_s``, the seconds spent building casters and
        computing blocked fractions (each receiver's pass counted, so with
        the two side by side more than the time they take together), and
        ``settings``.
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
    ca = ImageCasters(a, s, labels=labels_a)
    cb = ImageCasters(b, s, labels=labels_b)
    if not s.mutual or not _side_by_side(a.shape, len(lights), s):
        b2 = shade_receiver(b, ca, lights, s, own=cb, stats=stats)
        a2 = shade_receiver(a, cb, lights, s, own=ca, stats=stats) if s.mutual else a
        return a2, b2
    # A's pass runs in a thread beside B's. Each builds what its rays need
    # first (the other image's caster), so the two casters are built at
    # once, and where one pass waits on numpy or the interpreter the
    # other's kernels take the CPU; a pass with nothing to cast (its lights
    # out of the other's reach) ends at once. Each image's casters are
    # built once, whichever pass asks first (ImageCasters)
    from .._parallel import Beside

    mine = None if stats is None else {}
    job = Beside(shade_receiver, a, cb, lights, s, own=ca, stats=mine,
                 thread_name="reshadow-receiver")  # fmt: skip
    try:
        b2 = shade_receiver(b, ca, lights, s, own=cb, stats=stats)
    except Exception:
        # B's error is the one raised, once A's pass is over: nothing of
        # the pair runs on into what the caller does next (Ctrl-C does not
        # wait: the process is ending)
        try:
            job.result()
        except Exception as also:
            log.debug("reshadow: %s's pass failed too: %s", a.name, also)
        raise
    a2 = job.result()
    if stats is not None:
        stats["shadow_s"] += mine.get("shadow_s", 0.0)
    return a2, b2


def _side_by_side(shape, n_lights: int, s: ShadowSettings) -> bool:
    """Whether the two receivers of a pair are shaded at once, in two
    threads: with two CPUs or more, where the memory budget holds both
    passes' arrays at once (``SIDE_BY_SIDE_ESTIMATES`` times
    :meth:`ShadowSettings.check_memory`'s estimate of one), and where
    numba's parallel kernels may run in two threads at once
    (:func:`reshadow._parallel.numba_threadsafe`)."""
    from .._budget import max_memory
    from .._constants import SIDE_BY_SIDE_ESTIMATES
    from .._parallel import numba_threadsafe, threads

    one = sum(s.memory_terms(shape, n_lights).values())
    return (
        threads() >= 2
        and SIDE_BY_SIDE_ESTIMATES * one <= max_memory()
        and numba_threadsafe()  # the passes' numba kernels run at once
    )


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
    by = ImageCasters(caster, s, labels=labels)
    frac = blocked_fractions(receiver, by.built, lights, s)
    domes = [i for i, light in enumerate(lights) if light.type == "dome"]
    if domes and not by.built.is_empty:
        frac, _ = _with_domes(receiver, frac, domes, by.rays,
                              ImageCasters(receiver, s).rays, s)  # fmt: skip
    return shadow_maps(frac, s, receiver.z), lights
