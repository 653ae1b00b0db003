"""The shadow engine: one path from depth images to their shadows.

Every entry point (:func:`reshadow_pair`, :func:`cast_shadow_maps`, the
command line, jobs and their plans, Dask frames) runs these stages, with one
:class:`reshadow.shadows.settings.ShadowSettings`:

1. **prepare** the geometry of each image: quantized depth de-terraced
   (:func:`geometry_depth`), casters segmented (:func:`caster_labels`);
2. **build** each caster (:func:`build_caster`): downsampled to
   ``density``, reconstructed with its ``back`` and ``hidden`` completion,
   decimated, put in the backend's structure (a BVH for the ray cast);
3. **blocked fractions** of each receiver's pixels per light
   (:func:`blocked_fractions`): the backend's, with the receiver's ray
   offsets (a quantization step off quantized depth), supersampling and
   ``receiver_density``;
4. **filter and apply** (:func:`shade`): each light's map filtered (thesis
   5.2), the colour darkened by each light's share of it
   (:func:`reshadow.shadows.apply.apply_shadow`), the ``shadow`` channel
   updated.
"""

from __future__ import annotations

import inspect
import logging
import time
from dataclasses import dataclass, replace

import numpy as np

from .settings import ShadowSettings, resolve

__all__ = [
    "Caster",
    "blocked_fractions",
    "build_caster",
    "cast_shadow_maps",
    "caster_labels",
    "downsample_depth",
    "geometry_depth",
    "has_depth_jumps",
    "one_region",
    "reshadow_pair",
    "settings_of",
    "shade",
    "shadow_maps",
    "thickness",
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
# 1. prepare


def geometry_depth(image) -> np.ndarray:
    """The depth to build shadow geometry from: de-terraced if quantized."""
    if not image.zstep:
        return image.z
    from ..surface import deterrace

    return deterrace(image.z, image.zstep).astype(np.float32)


def has_depth_jumps(image) -> bool:
    """Whether segmentation could split a depth image into several regions.

    False when its pixels with depth form one 4-connected region and no
    neighbour pair's relative depth change exceeds its slopes enough to seed
    a Canny edge: Canny's gradient is at most sqrt(2) times the largest pair
    excess (:func:`segmentation.jump_excess`), and an edge needs the high
    threshold (:data:`segmentation.DEFAULT_HIGH`); a 10 % margin covers the
    int16 rounding of the gradient. Segmentation then gives every pixel one
    label.
    """
    import cv2

    from segmentation import DEFAULT_HIGH, jump_excess

    z = np.asarray(image.z)
    valid = np.isfinite(z) & (z > 0)
    if not valid.any():
        return False
    n, _ = cv2.connectedComponents(valid.astype(np.uint8), connectivity=4)
    if n - 1 > 1:
        return True
    _, ex, _, ey = jump_excess(z)
    big = max(
        float(np.nanmax(ex)) if ex.size else 0.0,
        float(np.nanmax(ey)) if ey.size else 0.0,
    )
    return bool(big * np.sqrt(2.0) >= 0.9 * float(np.log1p(DEFAULT_HIGH)))


def caster_labels(image, settings: ShadowSettings, labels=None, *, cull=True):
    """Region labels a caster is reconstructed with; None: one surface.

    `labels` given win. Else, with ``segment``, the image's ``segment.id``
    channel or its Canny depth segmentation
    (:func:`segmentation.segment_for_reshadow`); with `cull`, an image
    without depth jumps is one region without running the segmentation
    (:func:`has_depth_jumps`: the same labels).
    """
    if labels is not None:
        return labels
    if not settings.segment or not image.has_depth.any():
        return None
    from segmentation import SEGMENT_ID, segment_for_reshadow

    if cull and SEGMENT_ID not in image.channels and not has_depth_jumps(image):
        return one_region(image)
    return segment_for_reshadow(image)


def one_region(image) -> np.ndarray:
    """The labels segmentation gives an image without depth jumps: one."""
    return (np.isfinite(image.z) & (image.z > 0)).astype(np.int32)


# --------------------------------------------------------------------------
# 2. build


def downsample_depth(depth, camera, factor: int, *, labels=None):
    """A depth image of every `factor`-th pixel, with its camera.

    Each block of ``factor x factor`` pixels becomes one pixel of a camera
    with the same projection (the block's centre is the new pixel's centre).
    A block with depth in at least half its pixels has depth: the harmonic
    mean of its depths (exact at the block centre for a plane seen with
    planar depth), over the pixels of its nearest pixel's label when
    `labels` are given (so that no depth mixes two objects). Without labels
    a block on a depth jump averages both sides, as the unlabelled
    reconstruction bridges them anyway. Blocks over the image's right and
    bottom edges average the pixels they have.

    Parameters
    ----------
    depth : ndarray of float32, shape (M, N)
        +inf: no depth.
    camera : Camera
    factor : int
        Block size, >= 1; 1 returns the inputs.
    labels : ndarray of int, shape (M, N), optional
        Region labels, taken at each block's nearest pixel.

    Returns
    -------
    depth : ndarray of float32, shape (ceil(M / f), ceil(N / f))
    camera : Camera
    labels : ndarray of int, or None
    """
    from ..camera import Camera

    f = int(factor)
    if f != factor or f < 1:
        raise ValueError(f"`factor` must be an integer >= 1, got {factor}")
    z = np.asarray(depth, np.float32)
    if f == 1:
        return z, camera, labels
    from .backends._kernels import block_depth

    h, w = z.shape
    hh, ww = -(-h // f), -(-w // f)
    # One compiled pass per block (the numpy form's block copies and
    # temporaries are several times slower). Harmonic mean: 1/z is affine in
    # screen space on a plane, so the mean of 1/z is the plane's depth at the
    # block centre exactly (planar depth). Majority coverage: silhouettes
    # stay where they were on average
    out = np.empty((hh, ww), np.float32)
    lab = np.empty((hh, ww), np.int64)
    lbl = np.zeros((0, 0), np.int64) if labels is None else labels
    block_depth(z, f, np.ascontiguousarray(lbl, np.int64), out, lab)
    # Same projection over a window of f x f times fewer pixels: the padded
    # window spans (ww f / w) of the original NDC, so NDC scales by w / (ww f)
    s = np.diag([w / (ww * f), h / (hh * f), 1.0, 1.0])
    cam = Camera(
        camera.world_to_camera, camera.world_to_ndc @ s, ww, hh,
        camera.sampling, camera.depth,
    )  # fmt: skip
    return out, cam, (None if labels is None else lab)


#: The contract's back-depth channel and thickness attribute.
ZBACK = "Zback"
THICKNESS = "reshadow:thickness"


def thickness(image) -> float | None:
    """The image's ``reshadow:thickness`` (scene units), or None.

    Raises
    ------
    DepthImageError
        If the attribute is not a finite number >= 0.
    """
    for name, _, value in image.attributes:
        if name != THICKNESS:
            continue
        try:
            t = float(value)
        except (TypeError, ValueError):
            t = float("nan")
        if not (t >= 0.0 and np.isfinite(t)):
            from ..errors import DepthImageError

            raise DepthImageError(
                f"{image.name}: {THICKNESS} must be a finite number >= 0, got {value!r}"
            )
        return t or None
    return None


@dataclass(frozen=True)
class Caster:
    """A caster image built for one backend.

    Attributes
    ----------
    name : str
        The image's name, for messages.
    method : str
        The backend it was built for.
    obj : ShadowCaster, Mesh or DepthCaster
        What the backend's ``fraction`` takes.
    is_empty : bool
        It has no surface: it shadows nothing.
    """

    name: str
    method: str
    obj: object
    is_empty: bool


def build_caster(image, settings: ShadowSettings, *, labels=None) -> Caster:
    """Build a caster image for `settings`' backend.

    Parameters
    ----------
    image : DepthImage
        With a camera.
    settings : ShadowSettings
    labels : ndarray of int, shape (M, N), optional
        From :func:`caster_labels`.

    Returns
    -------
    Caster
    """
    from .backends import METHODS

    cam0 = image.require_camera("casting shadows")
    z, cam, lab = downsample_depth(
        geometry_depth(image), cam0, settings.density, labels=labels
    )
    if METHODS[settings.method].CASTER == "depth":
        from .backends.screenspace import DepthCaster

        return Caster(
            image.name, settings.method, DepthCaster(z, cam), not np.isfinite(z).any()
        )
    from ..surface import reconstruct

    zback = image.channels.get(ZBACK)
    if zback is not None:
        zback, _, _ = downsample_depth(zback, cam0, settings.density, labels=labels)
    mesh = reconstruct(
        z, cam, labels=lab, back=settings.back, hidden=settings.hidden,
        extrapolate=settings.extrapolate, zback=zback, thickness=thickness(image),
    )  # fmt: skip
    if settings.decimate:
        mesh = _decimate(mesh, settings.decimate)
    obj = mesh
    if settings.method == "raycast":
        from .caster import ShadowCaster

        obj = ShadowCaster(mesh, engine=settings.engine)
    return Caster(image.name, settings.method, obj, mesh.is_empty)


def _decimate(mesh, fraction):
    from ..surface import Mesh

    try:
        import fast_simplification
    except ImportError:  # pragma: no cover - optional dependency
        raise ImportError(
            "`decimate` needs the optional dependency 'fast-simplification'; "
            "install with: pip install fast-simplification"
        ) from None
    if mesh.is_empty:
        return mesh
    v, f = fast_simplification.simplify(
        mesh.vertices.astype(np.float32), mesh.faces, target_reduction=float(fraction)
    )
    return Mesh(v.astype(np.float64), f)


# --------------------------------------------------------------------------
# 3. blocked fractions


#: A jittered receiver point may move at most this many times the pixel's
#: footprint along its tangent plane; beyond, the plane is too oblique to
#: the ray (or its normal is a silhouette's) and the point keeps the pixel's
#: depth instead.
JITTER_MAX_FOOTPRINT = 4.0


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
        From :func:`build_caster` with the same `settings`.
    lights : sequence of Light
        Camera space.
    settings : ShadowSettings
    """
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
    if (
        settings.supersample == 1
        and not ray
        and of_depth is not None
        and set(knobs) <= set(inspect.signature(of_depth).parameters)
    ):
        # the backend makes the receivers' points itself (only those it needs)
        f = of_depth(
            z, cam, caster.obj, lights, samples=settings.samples, per_light=True,
            **knobs,
        )  # fmt: skip
        return f.astype(np.float32)
    from ..camera import subsample_offsets

    n = settings.supersample
    centre = cam.points(z)
    if n > 1:
        from .caster import grid_normals

        nrm = grid_normals(centre)
    acc = None
    offsets = subsample_offsets(n)
    for off in offsets:
        pts = centre if n == 1 else _jittered(cam, z, centre, nrm, off)
        f = backend.fraction(
            pts, caster.obj, lights, samples=settings.samples, per_light=True,
            **knobs, **ray,
        )  # fmt: skip
        acc = f if acc is None else acc + f
    return (acc / len(offsets)).astype(np.float32)


def _jittered(camera, z, centre, nrm, off):
    """Receiver points on rays through `off` (pixels) of each footprint.

    Each lands on its pixel's tangent plane (point `centre`, normal `nrm`),
    so that the jitter moves along the surface: at the pixel's own depth, a
    ground plane's points would move off it, vertically, and never cross a
    shadow edge parallel to the image rows.
    """
    # One compiled pass per point; the sub-sample at the pixel's depth from
    # the same rays
    from .._camera_kernels import points
    from .backends._kernels import jitter_points

    o, d = camera.rays(offsets=tuple(off))
    o, d, centre, nrm = (np.ascontiguousarray(x, np.float64).reshape(-1, 3)
                         for x in (o, d, centre, nrm))  # fmt: skip
    flat = np.empty(o.shape)
    points(np.ascontiguousarray(z, np.float64).ravel(), o, d,
           camera.depth == "planar", flat)  # fmt: skip
    out = np.empty(o.shape)
    jitter_points(flat, o, d, centre, nrm, JITTER_MAX_FOOTPRINT, out)
    return out.reshape(*z.shape, 3)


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


def shade(receiver, fractions, lights, settings: ShadowSettings, *, own=None):
    """`receiver` darkened by the blocked `fractions` (L, M, N) of `lights`.

    Parameters
    ----------
    receiver : DepthImage
    fractions : ndarray of shape (L, M, N)
        From :func:`blocked_fractions`.
    lights : sequence of Light
    settings : ShadowSettings
    own : ndarray of shape (L, M, N), optional
        The receiver's blocked fractions by its own reconstruction, for
        ``double='selfmap'``.

    Returns
    -------
    DepthImage
        A copy with darkened colour and the updated ``shadow`` channel.
    """
    from .apply import apply_shadow
    from .lights import light_shares

    self_map = None if own is None else 1.0 - np.nan_to_num(own, nan=0.0)
    rgba, shadow = apply_shadow(
        receiver.rgba, shadow_maps(fractions, settings, receiver.z),
        strength=settings.strength, share=light_shares(lights),
        shadow=receiver.channels.get("shadow"), self_map=self_map,
        double=settings.double,
    )  # fmt: skip
    channels = dict(receiver.channels)
    channels["shadow"] = shadow
    return replace(receiver, rgba=rgba, channels=channels)


# --------------------------------------------------------------------------
# entry points


def _view_and_lights(x, y, lights, what):
    """The two images' cameras (one view) and the lights: given, or both's."""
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
        ``worldToCamera``, every distinct light once.
    labels_a, labels_b : ndarray of int, shape (M, N), optional
        Region labels of each image (else :func:`caster_labels`).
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
    if stats is not None:
        stats["settings"] = s
        stats["shadow_s"] = 0.0
    if not lights:
        log.info("reshadow: neither %s nor %s has lights: unchanged", a.name, b.name)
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
        spent = time.perf_counter() - t
        return shade(recv, frac, lights, s, own=own), spent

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

    The caster is built (:func:`build_caster`) and a shadow ray (or the
    backend's equivalent) goes from every receiver pixel to every light
    (thesis 5.1); each light's map is then filtered (thesis 5.2).

    Parameters
    ----------
    receiver, caster : DepthImage
        The same view.
    settings, quality, lights, **knobs
        As :func:`reshadow_pair`.
    labels : ndarray of int, shape (M, N), optional
        Region labels of the caster (else :func:`caster_labels`).

    Returns
    -------
    maps : ndarray of float32, shape (L, M, N)
        1 lit .. 0 shadowed per light; NaN where the receiver has no depth.
        L = 0 when there are no lights.
    lights : list of Light
        The lights of the maps, in camera space.

    Examples
    --------
    >>> import numpy as np
    >>> from reshadow.camera import Camera
    >>> from reshadow.io import DepthImage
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
    built = build_caster(caster, s, labels=caster_labels(caster, s, labels))
    frac = blocked_fractions(receiver, built, lights, s)
    return shadow_maps(frac, s, receiver.z), lights
