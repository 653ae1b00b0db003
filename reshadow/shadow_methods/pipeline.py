"""Reshadowing with every cost knob: backend, density, samples, filters.

:func:`reshadow_layers` is :func:`reshadow.reshade.reshadow_pair` with the
knobs that trade accuracy for time (``examples/accuracy_vs_time.py``
measures them) and the quality presets of :mod:`reshadow.presets`;
:func:`shadow_maps` is :func:`reshadow.reshade.cast_shadow_maps` with the
same knobs:

* ``method``: the shadow backend (:data:`reshadow.shadow_methods.METHODS`);
* ``density``: reconstruct the caster from every ``density``-th pixel
  (:func:`downsample_depth`), ``decimate``: then remove that fraction of
  its triangles (fast-simplification, an optional dependency);
* ``receiver_density`` (ray casting): rays from every n-th receiver pixel
  and the edges between (:func:`reshadow.shadow_methods.raycast.fraction`);
* ``samples``: rays (or maps) per area light;
* ``supersample``: n x n receiver points per pixel, jittered over the
  pixel's footprint, averaged (antialiased shadow edges);
* ``filter`` / ``width``: the shadow-map filter (thesis 5.2);
* ``segment``: reconstruct the caster per depth segment
  (:func:`segmentation.segment_for_reshadow`);
* ``back``: back-surface completion of the caster.
"""

from __future__ import annotations

import inspect
import logging
import time
from dataclasses import replace

import numpy as np

from .._validation import check_depth, validate_method

__all__ = [
    "downsample_depth",
    "build_caster",
    "layer_fraction",
    "reshadow_layers",
    "shadow_maps",
    "method_knobs",
]

log = logging.getLogger(__name__)


def method_knobs(method: str) -> tuple[str, ...]:
    """Names of the keyword knobs a backend's ``fraction`` takes."""
    from . import METHODS

    sig = inspect.signature(METHODS[method].fraction)
    common = {"points", "caster", "lights", "samples", "per_light"}
    return tuple(
        n
        for n, p in sig.parameters.items()
        if n not in common and p.kind == p.KEYWORD_ONLY
    )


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
    depth : ndarray of shape (M, N)
        +inf or NaN: no depth.
    camera : Camera
    factor : int
        Block size; 1 returns the inputs.
    labels : ndarray of int, shape (M, N), optional
        Region labels, taken at each block's nearest pixel.

    Returns
    -------
    depth : ndarray of float32, shape (ceil(M / f), ceil(N / f))
    camera : Camera
    labels : ndarray of int, or None
    """
    from ..camera import Camera

    if int(factor) != factor or factor < 1:
        raise ValueError(f"`factor` must be an integer >= 1, got {factor}")
    f = int(factor)
    z = check_depth(depth).astype(np.float32)
    if f == 1:
        return z, camera, labels
    from ._kernels import block_depth

    h, w = z.shape
    hh, ww = -(-h // f), -(-w // f)
    # One compiled pass per block (the numpy form's block copies and
    # temporaries cost 40 ms a 1080p layer). Harmonic mean: 1/z is affine in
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


def _decimate(mesh, fraction):
    from ..surface import Mesh

    try:
        import fast_simplification
    except ImportError:  # pragma: no cover - optional dependency
        raise ImportError(
            "`decimate` needs the optional dependency 'fast-simplification'; "
            "install with: pip install fast-simplification"
        ) from None
    if mesh.is_empty or fraction <= 0:
        return mesh
    v, f = fast_simplification.simplify(
        mesh.vertices.astype(np.float32), mesh.faces, target_reduction=float(fraction)
    )
    return Mesh(v.astype(np.float64), f)


def build_caster(
    method: str,
    depth,
    camera,
    *,
    density: int = 1,
    decimate: float | None = None,
    back: str = "auto",
    extrapolate: bool = False,
    labels=None,
    engine: str = "auto",
):
    """The caster object a backend takes, from a caster's depth image.

    Returns a :class:`reshadow.shadow.ShadowCaster` (raycast, BVH built), a
    :class:`reshadow.surface.Mesh` (shadowmap) or a
    :class:`reshadow.shadow_methods.screenspace.DepthCaster` (screenspace,
    at the reduced `density` when above 1).
    """
    from . import METHODS

    validate_method(method, tuple(METHODS), "method")
    z, cam, lab = downsample_depth(depth, camera, density, labels=labels)
    if METHODS[method].CASTER == "depth":
        from .screenspace import DepthCaster

        return DepthCaster(z, cam)
    from ..surface import reconstruct

    mesh = reconstruct(z, cam, labels=lab, back=back, extrapolate=extrapolate)
    if decimate:
        mesh = _decimate(mesh, decimate)
    if method == "raycast":
        from ..shadow import ShadowCaster

        return ShadowCaster(mesh, engine=engine)
    return mesh


def layer_fraction(
    receiver_depth,
    camera,
    caster,
    lights,
    *,
    method: str = "raycast",
    samples: int = 1,
    supersample: int = 1,
    **knobs,
) -> np.ndarray:
    """Per-light blocked fraction of a receiver's pixels, (L, M, N) float32.

    Parameters
    ----------
    receiver_depth : ndarray of shape (M, N)
    camera : Camera
    caster
        From :func:`build_caster` with the same `method`.
    lights : sequence of Light
        Camera space.
    method : str
    samples : int
        Rays per area light.
    supersample : int
        n: n x n receiver points per pixel over its footprint
        (:func:`reshadow.render.subsample_offsets`), each on the pixel's
        tangent plane (grid normals), averaged.
    **knobs
        The backend's own (:func:`method_knobs`).
    """
    from ..render import subsample_offsets
    from . import METHODS

    backend = METHODS[validate_method(method, tuple(METHODS), "method")]
    z = check_depth(receiver_depth)
    of_depth = getattr(backend, "fraction_of_depth", None)
    if (
        supersample == 1
        and of_depth is not None
        and set(knobs) <= set(inspect.signature(of_depth).parameters)
    ):
        # the backend makes the receivers' points itself (only those it needs)
        f = of_depth(
            z, camera, caster, lights, samples=samples, per_light=True, **knobs
        )
        return f.astype(np.float32)
    offsets = subsample_offsets(supersample)
    centre = camera.points(z)
    if supersample > 1:
        from ..shadow import grid_normals

        nrm = grid_normals(centre)
    acc = None
    for off in offsets:
        pts = centre if supersample == 1 else _jittered(camera, z, centre, nrm, off)
        f = backend.fraction(
            pts, caster, lights, samples=samples, per_light=True, **knobs
        )
        acc = f if acc is None else acc + f
    return (acc / len(offsets)).astype(np.float32)


#: A jittered receiver point may move at most this many times the pixel's
#: footprint along its tangent plane; beyond, the plane is too oblique to
#: the ray (or its normal is a silhouette's) and the point keeps the pixel's
#: depth instead.
JITTER_MAX_FOOTPRINT = 4.0


def _jittered(camera, z, centre, nrm, off):
    """Receiver points on rays through `off` (pixels) of each footprint.

    Each lands on its pixel's tangent plane (point `centre`, normal `nrm`),
    so that the jitter moves along the surface: at the pixel's own depth, a
    ground plane's points would move off it, vertically, and never cross a
    shadow edge parallel to the image rows.
    """
    # One compiled pass per point (every backend loads numba anyway); the
    # sub-sample at the pixel's depth from the same rays
    from .._camera_kernels import points
    from ._kernels import jitter_points

    o, d = camera.rays(offsets=tuple(off))
    o, d, centre, nrm = (np.ascontiguousarray(x, np.float64).reshape(-1, 3)
                         for x in (o, d, centre, nrm))  # fmt: skip
    flat = np.empty(o.shape)
    points(np.ascontiguousarray(z, np.float64).ravel(), o, d,
           camera.depth == "planar", flat)  # fmt: skip
    out = np.empty(o.shape)
    jitter_points(flat, o, d, centre, nrm, JITTER_MAX_FOOTPRINT, out)
    return out.reshape(*z.shape, 3)


def reshadow_layers(
    a,
    b,
    *,
    quality: str | None = None,
    method: str | None = None,
    mutual: bool = True,
    strength: float = 0.5,
    filter: str | None = None,
    width: int | None = None,
    samples: int | None = None,
    back: str | None = None,
    density: int | None = None,
    decimate: float | None = None,
    supersample: int | None = None,
    segment: bool | None = None,
    lights=None,
    double: str = "channel",
    engine: str = "auto",
    extrapolate: bool = False,
    labels_a=None,
    labels_b=None,
    stats: dict | None = None,
    **knobs,
):
    """Give two depth images of one view the shadows they cast on each other.

    :func:`reshadow.reshade.reshadow_pair` with a choice of shadow backend
    and the cost knobs of the module docstring. Every knob left None takes
    its value from the `quality` preset (:func:`reshadow.presets.resolve`),
    or the library default when `quality` is None.

    Parameters
    ----------
    a, b : DepthImage
        The same view.
    quality : {'draft', 'default', 'final'}, optional
        A preset of :data:`reshadow.presets.PRESETS`.
    method : {'raycast', 'shadowmap', 'screenspace'}, optional
    mutual, strength, lights, engine, extrapolate, labels_a, labels_b
        As :func:`reshadow.reshade.reshadow_pair`.
    filter, width, samples, back
        As :func:`reshadow.reshade.reshadow_pair`; None: the preset's.
    density, decimate, supersample, segment
        Module docstring; None: the preset's.
    double : {'channel', 'none'}
        Double-shadow remedy (:func:`reshadow.reshade.apply_shadow`);
        'selfmap' is :func:`reshadow.reshade.reshadow_pair`'s alone.
    stats : dict, optional
        Filled with ``shadow_s``, the seconds spent building casters and
        computing the blocked fractions (the shadow stage), and the
        resolved ``options``.
    **knobs
        The backend's own (:func:`method_knobs`), e.g. ``resolution`` or
        ``steps``.

    Returns
    -------
    a2, b2 : DepthImage
        Copies with darkened colour and updated ``shadow`` channel (A is
        returned unchanged when not `mutual`).
    """
    from ..lights import light_shares
    from ..reshade import apply_shadow

    opts, own = _options(
        quality, engine, method=method, filter=filter, width=width,
        samples=samples, back=back, density=density, decimate=decimate,
        supersample=supersample, segment=segment, **knobs,
    )  # fmt: skip
    validate_method(double, ("channel", "none"), "double")
    method = opts["method"]
    ca, cb, lights = _view_and_lights(a, b, lights, "reshadowing")
    if stats is not None:
        stats["options"] = dict(opts)
        stats["shadow_s"] = 0.0
    if not lights:
        log.info("reshadow: neither %s nor %s has lights: unchanged", a.name, b.name)
        return a, b
    t0 = time.perf_counter()
    if opts["segment"]:
        from segmentation import segment_for_reshadow

        labels_a = segment_for_reshadow(a) if labels_a is None else labels_a
        labels_b = segment_for_reshadow(b) if labels_b is None else labels_b
    kw = dict(
        density=opts["density"], decimate=opts["decimate"], back=opts["back"],
        extrapolate=extrapolate, engine=engine,
    )  # fmt: skip
    # A's surface shadows B; B's shadows A (mutual)
    casters = {"a": build_caster(method, a.z, ca, labels=labels_a, **kw)}
    if mutual:
        casters["b"] = build_caster(method, b.z, cb, labels=labels_b, **kw)
    spent = time.perf_counter() - t0
    shares = light_shares(lights)

    def shade(recv, cam, caster):
        nonlocal spent
        t = time.perf_counter()
        frac = layer_fraction(
            recv.z, cam, caster, lights, method=method, samples=opts["samples"],
            supersample=opts["supersample"], **own,
        )  # fmt: skip
        spent += time.perf_counter() - t
        maps = _filtered(frac, opts, recv.z)
        rgba, shadow = apply_shadow(
            recv.rgba, maps, strength=strength, share=shares,
            shadow=recv.channels.get("shadow"), double=double,
        )  # fmt: skip
        channels = dict(recv.channels)
        channels["shadow"] = shadow
        return replace(recv, rgba=rgba, channels=channels)

    b2 = shade(b, cb, casters["a"])
    a2 = shade(a, ca, casters["b"]) if mutual else a
    if stats is not None:
        stats["shadow_s"] = spent
    return a2, b2


def shadow_maps(
    receiver,
    caster,
    *,
    quality: str | None = None,
    method: str | None = None,
    filter: str | None = None,
    width: int | None = None,
    samples: int | None = None,
    back: str | None = None,
    density: int | None = None,
    decimate: float | None = None,
    supersample: int | None = None,
    segment: bool | None = None,
    lights=None,
    engine: str = "auto",
    extrapolate: bool = False,
    labels=None,
    **knobs,
):
    """The shadow maps a caster casts on a receiver, per light, with any backend.

    :func:`reshadow.reshade.cast_shadow_maps` with the knobs and presets of
    :func:`reshadow_layers` (None: the preset's, or the library default; the
    filter's default is 'none', as there).

    Parameters
    ----------
    receiver, caster : DepthImage
        The same view.
    quality, method, filter, width, samples, back, density, decimate,
    supersample, segment, lights, engine, extrapolate, **knobs
        As :func:`reshadow_layers`.
    labels : ndarray of int, shape (M, N), optional
        Region labels of the caster (else segmented when `segment`).

    Returns
    -------
    maps : ndarray of float32, shape (L, M, N)
        1 lit .. 0 shadowed per light; NaN where the receiver has no depth.
    lights : list of Light
        The lights of the maps, in camera space.
    """
    opts, own = _options(
        quality, engine, method=method,
        filter="none" if filter is None and quality is None else filter,
        width=width, samples=samples, back=back, density=density,
        decimate=decimate, supersample=supersample, segment=segment, **knobs,
    )  # fmt: skip
    method = opts["method"]
    cr, cc, lights = _view_and_lights(receiver, caster, lights, "casting shadows")
    h, w = receiver.shape
    if not lights:
        return np.zeros((0, h, w), np.float32), lights
    if opts["segment"] and labels is None:
        from segmentation import segment_for_reshadow

        labels = segment_for_reshadow(caster)
    built = build_caster(
        method, caster.z, cc, labels=labels, density=opts["density"],
        decimate=opts["decimate"], back=opts["back"], extrapolate=extrapolate,
        engine=engine,
    )  # fmt: skip
    frac = layer_fraction(
        receiver.z, cr, built, lights, method=method, samples=opts["samples"],
        supersample=opts["supersample"], **own,
    )  # fmt: skip
    return _filtered(frac, opts, receiver.z).astype(np.float32), lights


def _options(quality, engine, **given):
    """(options, the backend's own knobs) of a call: `given` over the preset."""
    from ..filtering import FILTERS
    from ..presets import resolve

    opts = resolve(quality, **given)
    validate_method(opts["filter"], FILTERS, "filter")
    own = {k: opts[k] for k in method_knobs(opts["method"]) if k in opts}
    if opts["method"] == "raycast":
        own.setdefault("engine", engine)
    return opts, own


def _view_and_lights(x, y, lights, what):
    """The two images' cameras (one view) and the lights: given, or both's."""
    from ..camera import require_same_view
    from ..reshade import union_lights

    cx = x.require_camera(what)
    cy = y.require_camera(what)
    require_same_view(cx, cy, (x.name, y.name))
    if lights is None:
        lights = union_lights(x.camera_lights(), y.camera_lights())
    return cx, cy, list(lights)


def _filtered(frac, opts, depth):
    """Shadow maps (L, M, N), 1 lit: each light's ``1 - frac``, filtered."""
    from ..filtering import filter_shadow_map

    return np.stack(
        [
            filter_shadow_map(
                1.0 - f, kind=opts["filter"], width=opts["width"], depth=depth
            )  # fmt: skip
            for f in frac
        ]
    )
