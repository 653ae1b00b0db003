"""The reference renderer: ground-truth depth images of TOML scenes.

It plays the part of the thesis' raytracer *optik* (Appendix A): it renders
colour, alpha and depth with supersampling, and picks the antialiased depth by
one of optik's rules (the minimum, the maximum, or a fixed sub-sample) or the
mean. Rendering only some layers, with shadows from those layers only, gives
the images to composite and reshadow; rendering every layer gives the ground
truth they should match.

Geometry. Spheres, planes, quads and boxes are intersected analytically in
float64, so rendered depth is exact to float32 rounding; triangle meshes go
through the Embree backend (:func:`reshadow.shadows.ray.get_backend`). Surfaces are
two-sided: the shading normal faces the viewer.

Shading. ``'lambert'``: the contract's radiometry
(:mod:`reshadow.shadows.radiometry`), ``albedo * (ambient + sum_l color_l *
sum_k w_lk vis_lk)``: each light's sample points ``k`` (one for point and
directional lights; ``samples`` points of an area light,
:meth:`reshadow.shadows.lights.Light.sample_points`, which gives soft
shadows) carry the irradiance ``w_lk`` of
:func:`~reshadow.shadows.radiometry.sample_weights` (a point light's ``I
cos / r^2``), and ``vis_lk`` is 1 where no rendered object lies between.
A dome light gives ``pi x intensity x color`` times the fraction of
cosine-weighted hemisphere rays
(:func:`~reshadow.shadows.radiometry.hemisphere_directions`, ``samples`` of
them per sub-sample, a new pattern for each) that no rendered object stops:
contact shadows. ``ambient`` is a constant, unoccluded term that no
contract file can carry (0 unless the scene sets it). ``'flat'``: each light
adds ``color * intensity`` wherever it is visible, whatever the distance and
N.L, so a shadowed pixel keeps only its ambient term; with ``ambient``
equal to a light's ``color * intensity`` a shadow halves the colour, which
is the thesis' default reshadowing (section 5.3).

Light groups. With ``light_groups=True`` each light's own colour (albedo
times its visible irradiance) is written as the contract's light-group layer
``<name>.R``, ``.G``, ``.B``; lights are named by the scene
(:func:`reshadow.testing.scene.named_lights`), and the beauty is the sum of
the groups and of the ambient term.

Shadow channel. Per light, the blocked fraction is the irradiance that
rendered objects take away over the irradiance the light gives unoccluded,
1 where the surface faces away from all of it (attached shadow: the
thesis' "shadow" is the light a pixel does not get); a dome's is its
fraction of blocked hemisphere rays. ``shadow`` = those fractions weighted
by the lights' shares (:func:`reshadow.shadows.lights.light_shares`, which
gives domes none), averaged over the pixel's covered sub-samples: 0 fully
lit, 1 fully shadowed.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from .._constants import RAY_OFFSET_ABS, RAY_OFFSET_REL
from .._validation import validate_method
from ..camera import subsample_offsets
from ..shadows.lights import Light, light_shares
from ..shadows.radiometry import hemisphere_directions, irradiance, sample_weights
from ._tracer import _to_camera, _Tracer, _xform
from .cryptomatte import CRYPTO_LAYER, cryptomatte_channels, cryptomatte_id
from .scene import Scene
from .scene_file import load_scene

__all__ = [
    "render",
    "render_layers",
    "cryptomatte_channels",
    "cryptomatte_id",
    "CRYPTO_LAYER",
    "DEPTH_RULES",
]

log = logging.getLogger(__name__)

#: Primary rays traced together: large enough to amortize numpy's per-call
#: cost, small enough that a tile's temporaries (~40 arrays of 3 x 8 bytes per
#: ray) stay in cache and in memory the allocator reuses.
CHUNK = 1 << 15

#: Ways to pick an antialiased pixel's depth from its covered sub-samples.
DEPTH_RULES = ("min", "max", "mean", "sample")


def _resolve(scene, frame, width, height, sampling, depth) -> Scene:
    scene = load_scene(scene)
    if frame is not None:
        if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)):
            raise ValueError(f"`frame` must be an integer, got {frame!r}")
        scene = scene.at_frame(int(frame))
    if sampling is not None:
        validate_method(sampling, ("center", "corner"), "sampling")
    if depth is not None:
        validate_method(depth, ("planar", "ray"), "depth")
    return scene.with_camera(width=width, height=height, sampling=sampling, depth=depth)


def _trace_tile(
    o, d, tracer, cam, lights, shading, albedo, ambient, back, seed, ngroups
):
    """Trace and shade one tile of primary rays.

    Parameters
    ----------
    o, d : ndarray
        Ray origins ((3,) or (N, 3)) and unit directions (N, 3), world space.
    lights : list of _LightSamples
    seed : int
        Seed of the dome lights' hemisphere directions for this tile and
        sub-sample.
    ngroups : int
        Light groups to return (0: none).

    Returns
    -------
    mask : (N,) bool
        Rays that hit.
    oid : (N,) int
        Object ids (0: none).
    colour : (M, 3), blocked : (M,), zs : (M,)
        Colour, blocked light fraction and depth of the M hits.
    zback : (M,) or None
        With `back`: depth where each hit's ray leaves its object (NaN:
        unknown).
    groups : (ngroups, M, 3)
        Each light group's colour at the hits (albedo times the visible
        irradiance of its lights).
    """
    t, oid, normal = tracer.intersect(o, d)
    mask = oid > 0
    hit = np.flatnonzero(mask)
    if hit.size == 0:
        z0 = np.zeros(0)
        return mask, oid, np.zeros((0, 3)), z0, z0, None, np.zeros((ngroups, 0, 3))
    dh = d[hit]
    p = (o if o.ndim == 1 else o[hit]) + t[hit, None] * dh
    zback = None
    if back:
        oh = o if o.ndim == 1 else o[hit]
        tx = tracer.exit(oh, dh, t[hit], oid[hit])
        known = np.isfinite(tx)
        q = oh + np.where(known, tx, 0.0)[:, None] * dh
        zback = np.where(
            known, cam.depth_of(_to_camera(q, cam.world_to_camera)), np.nan
        )
    # Two-sided surfaces: the shading normal faces the viewer
    nf = normal[hit]
    nf *= np.where(np.einsum("ij,ij->i", nf, dh) > 0, -1.0, 1.0)[:, None]
    zs = cam.depth_of(_to_camera(p, cam.world_to_camera))

    # Shading: each light's visible irradiance, times its colour
    m = len(hit)
    light_sum = np.zeros((m, 3))
    groups = np.zeros((ngroups, m, 3))
    blocked = np.zeros(m)
    if lights:
        eps = RAY_OFFSET_REL * np.abs(p).max(axis=-1) + RAY_OFFSET_ABS
        # Shadow rays start off the surface, on the viewer's (the lit) side
        start = p + eps[:, None] * nf
    for ls in lights:
        light = ls.light
        if light.type == "dome":
            e, frac_blocked = _dome(ls, tracer, start, nf, hit, len(d), seed)
        elif shading == "lambert":
            e, frac_blocked = _lambert(ls, tracer, p, start, nf)
        else:
            e, frac_blocked = _flat(ls, tracer, p, eps, nf)
        light_sum += e
        if ngroups:
            groups[ls.group] += e
        blocked += ls.share * frac_blocked
    a = albedo[oid[hit]]
    colour = a * (ambient + light_sum)
    return mask, oid, colour, blocked, zs, zback, a[None] * groups


def _occluded_where(tracer, start, lv, dist, need):
    """Occlusion of the rays of `need` (bool (M,)); False elsewhere."""
    lit = np.zeros(len(start), bool)
    if need.all():
        k = slice(None)  # no gather when every point needs a ray
    elif need.any():
        k = np.flatnonzero(need)
    else:
        return lit
    lit[k] = ~tracer.occluded(start[k], np.ascontiguousarray(lv[k]), dist[k])
    return lit


def _sample_rays(ls, p, q):
    """Unit directions (M, 3) and distances (M,) from `p` to sample `q`."""
    if ls.points is None:  # directional: towards where the light comes from
        lv = -np.asarray(ls.light.direction, np.float64)
        lv = np.broadcast_to(lv / np.linalg.norm(lv), p.shape)
        return lv, np.full(len(p), np.inf)
    lv = q - p
    dist = np.linalg.norm(lv, axis=-1)
    return lv / np.where(dist > 0, dist, 1.0)[:, None], dist


def _lambert(ls, tracer, p, start, nf):
    """The contract's radiometry: visible irradiance (M, 3), blocked (M,).

    Each sample of the light carries its own irradiance
    (:func:`reshadow.shadows.radiometry.sample_weights`); the blocked
    fraction is the irradiance that occluders take, over what the light
    would give unoccluded; 1 where it gives nothing (the surface faces away:
    an attached shadow).
    """
    w = sample_weights(ls.light, p, nf, ls.samples)
    seen = np.zeros(len(p))
    lost = np.zeros(len(p))
    total = np.zeros(len(p))
    qs = ls.points if ls.points is not None else [None]
    for k, q in enumerate(qs[: len(w)]):
        lv, dist = _sample_rays(ls, p, q)
        wk = w[k]
        lit = _occluded_where(tracer, start, lv, dist, wk > 0)
        # Seen and lost are summed apart, in the same order as the total,
        # so that a fully lit point is blocked by exactly 0 and a fully
        # occluded one by exactly 1
        seen += np.where(lit, wk, 0.0)
        lost += np.where(lit, 0.0, wk)
        total += wk
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(total > 0, lost / total, 1.0)
    return seen[:, None] * np.asarray(ls.light.color, np.float64), frac


def _flat(ls, tracer, p, eps, nf):
    """Flat shading: ``color * intensity`` times the visible fraction of
    the light's samples, whatever the distance and the angle."""
    qs = ls.points if ls.points is not None else [None]
    lit_sum = np.zeros(len(p))
    for q in qs:
        lv, dist = _sample_rays(ls, p, q)
        # Whatever the angle: the ray starts off the surface on the light's side
        cos = np.einsum("ij,ij->i", nf, lv)
        start = p + np.where(cos >= 0, eps, -eps)[:, None] * nf
        lit_sum += _occluded_where(tracer, start, lv, dist, dist > 0)
    frac = lit_sum / len(qs)
    light = ls.light
    e = frac[:, None] * (np.asarray(light.color, np.float64) * light.intensity)
    return e, 1.0 - frac


def _dome(ls, tracer, start, nf, hit, nrays, seed):
    """A dome's visible irradiance (M, 3) and blocked fraction (M,).

    Cosine-weighted hemisphere rays (:func:`radiometry.hemisphere_directions`)
    that no rendered object stops see the sky; the irradiance is ``pi x
    intensity`` times their fraction (:func:`radiometry.irradiance`).
    """
    # Directions are drawn for every ray of the tile, hit or not, so that a
    # pixel gets the same pattern whichever objects are rendered: a layer
    # alone and the full render then differ only where the occlusion does
    nall = np.full((nrays, 3), np.nan)
    nall[hit] = nf
    dirs = hemisphere_directions(nall, ls.samples, seed=seed)[:, hit]
    inf = np.full(len(start), np.inf)
    everywhere = np.ones(len(start), bool)
    vis = np.zeros(len(start))
    for k in range(ls.samples):
        vis += _occluded_where(tracer, start, dirs[k], inf, everywhere)
    frac = vis / ls.samples
    e = irradiance(ls.light, start, nf, dome_visibility=frac)
    return e, (ls.samples - vis) / ls.samples


@dataclass(frozen=True)
class _LightSamples:
    """A light ready to shade: its samples, shadow share and light group."""

    light: Light
    points: np.ndarray | None  # (S, 3); None: directional and dome lights
    samples: int  # area samples, or a dome's hemisphere rays
    share: float
    group: int


def render(
    scene,
    *,
    layers=None,
    width: int | None = None,
    height: int | None = None,
    supersample: int = 4,
    depth_rule: str = "min",
    sampling: str | None = None,
    depth: str | None = None,
    shading: str | None = None,
    light_samples: int | None = None,
    frame: int | None = None,
    engine: str = "auto",
    zback: bool = False,
    cryptomatte: bool = False,
    light_groups: bool = False,
):
    """Render a scene, or some of its layers, to a depth image.

    Parameters
    ----------
    scene : Scene, path, TOML text or dict
        Anything :func:`reshadow.testing.load_scene` reads.
    layers : str or sequence of str, optional
        Render only the objects of these layers, shadowed only by each other.
        If None, every object.
    width, height : int, optional
        Image size; one alone keeps the scene's aspect ratio. If None, the
        scene's.
    supersample : int
        ``n`` gives ``n x n`` stratified sub-samples per pixel, over the pixel's
        footprint around its sample point (see
        :func:`reshadow.camera.subsample_offsets`).
    depth_rule : {'min', 'max', 'mean', 'sample'}
        Depth of an antialiased pixel, over its covered sub-samples: the
        minimum (the contract's rule, thesis section 3.2), the maximum, the
        mean (the averaging the thesis warns against, figure 3.4), or
        ``'sample'``: always the lower-left sub-sample, +inf when it missed
        (optik's "consistent sample number", figure 3.5).
    sampling : {'center', 'corner'}, optional
        Pixel sample point; if None, the scene camera's.
    depth : {'planar', 'ray'}, optional
        Depth convention; if None, the scene camera's.
    shading : {'lambert', 'flat'}, optional
        If None, the scene's.
    light_samples : int, optional
        Shadow rays per area light and hemisphere rays per dome light (per
        sub-sample), for every such light; if None, each light's
        ``samples``.
    frame : int, optional
        Animation frame (:meth:`Scene.at_frame`); if None, the scene as given.
    engine : str
        Ray backend for triangle meshes (:func:`reshadow.shadows.ray.get_backend`).
    zback : bool
        Also write the contract's ``Zback`` channel: the depth where the ray
        of the sub-sample that gives the pixel's depth leaves the object it
        hit (spheres and boxes; +inf for surfaces without an inside and
        where nothing was hit), as deep renderers write it.
    cryptomatte : bool
        Also write a Cryptomatte layer ``CryptoObject`` of the rendered
        objects (:func:`cryptomatte_channels`): the ground truth of id-based
        segmentation, as Blender, Arnold or RenderMan write it. Needs the
        ``mmh3`` package.
    light_groups : bool
        Also write each light group's own colour as the contract's plain
        light-group layer: channels ``<name>.R``, ``<name>.G``, ``<name>.B``,
        the albedo times the visible irradiance of the lights of that name,
        premultiplied like the beauty. The beauty is the sum of the groups
        and of the scene's unoccluded ``ambient`` term
        (:func:`reshadow.io.light_groups` finds them by the lights' names).

    Returns
    -------
    image : reshadow.image.DepthImage
        ``rgba`` (H, W, 4) float32 premultiplied, alpha the covered fraction
        of sub-samples; ``z`` (H, W) float32, +inf where nothing was hit;
        ``channels['shadow']`` (H, W) float32 in [0, 1]; ``channels['id']``
        (H, W) float32, the 1-based index in ``scene.objects`` of the object
        most of the pixel's covered sub-samples hit (ties: the lower id),
        0 for background. ``camera`` is the rendering camera and ``lights``
        the scene's lights in world space, so writing the image gives a
        contract file.

    Raises
    ------
    ValueError
        For an unknown layer, rule or option, or `supersample` < 1.

    Examples
    --------
    >>> from reshadow.testing.render import render
    >>> from reshadow.testing.scene import DEFAULT_SCENE
    >>> img = render(DEFAULT_SCENE, width=32, supersample=1)
    >>> img.shape
    (24, 32)
    >>> sorted(img.channels)
    ['id', 'shadow']
    """
    from ..image import DepthImage

    offsets = subsample_offsets(supersample)
    validate_method(depth_rule, DEPTH_RULES, "depth_rule")
    scene = _resolve(scene, frame, width, height, sampling, depth)
    shading = scene.shading if shading is None else shading
    validate_method(shading, ("lambert", "flat"), "shading")
    if light_samples is not None and (
        isinstance(light_samples, bool)
        or not isinstance(light_samples, (int, np.integer))
        or light_samples < 1
    ):
        raise ValueError(
            f"`light_samples` must be an integer >= 1, got {light_samples!r}"
        )
    ids = scene.object_ids(layers)
    cam = scene.camera
    h, w = cam.shape
    tracer = _Tracer(scene, ids, engine)

    # Light samples in world space, each with its share of the shadow channel
    # and its light group (the lights' names; several lights may share one)
    shares = light_shares(scene.lights)
    names = list(dict.fromkeys(light.name for light in scene.lights))
    lights = []
    for light, n, share in zip(scene.lights, scene.light_samples, shares, strict=True):
        if (light.is_area or light.type == "dome") and light_samples is not None:
            n = int(light_samples)
        n = n if light.is_area or light.type == "dome" else 1
        pts = None
        if light.type not in ("directional", "dome"):
            pts = light.sample_points(n)
        lights.append(
            _LightSamples(light, pts, n, float(share), names.index(light.name))
        )
    ngroups = len(names) if light_groups else 0
    albedo = np.zeros((len(scene.objects) + 1, 3))
    for i, o in enumerate(scene.objects):
        albedo[i + 1] = o.color
    ambient = np.asarray(scene.ambient, np.float64)

    # Accumulators over the sub-samples
    npx = h * w
    s_total = len(offsets)
    rgb = np.zeros((npx, 3))
    cover = np.zeros(npx, np.int64)
    shadow = np.zeros(npx)
    zmin = np.full(npx, np.inf)
    zmax = np.full(npx, -np.inf)
    zsum = np.zeros(npx)
    zpick = np.full(npx, np.inf)
    zb = np.full(npx, np.inf) if zback else None
    grp = np.zeros((ngroups, npx, 3))
    # The lower-left sub-sample: smallest dx, largest dy (rows grow downwards)
    pick = int(np.lexsort((offsets[:, 0], -offsets[:, 1]))[0])
    rendered = sorted(ids)
    slot = {oid: k for k, oid in enumerate(rendered)}
    votes = np.zeros((len(rendered), npx), np.uint16 if s_total > 255 else np.uint8)

    c2w = cam.camera_to_world
    # A pinhole: every ray starts at the eye, one origin for all
    eye = cam.to_world(np.zeros(3)) if cam.is_perspective else None
    ntiles = -(-npx // CHUNK)
    for s, off in enumerate(offsets):
        # Primary rays, carried to world space
        oc, dc = cam.rays(off)
        oc, dc = oc.reshape(-1, 3), dc.reshape(-1, 3)
        # Tiles of CHUNK rays: their temporaries stay in reused, cached memory
        for a in range(0, npx, CHUNK):
            sl = slice(a, min(a + CHUNK, npx))
            o = eye if eye is not None else cam.to_world(oc[sl])
            d = _xform(dc[sl], c2w[:3, :3])
            d /= np.linalg.norm(d, axis=-1, keepdims=True)
            # A seed per tile and sub-sample: dome rays never repeat a pattern
            seed = s * ntiles + a // CHUNK
            mask, oid, colour, blocked, zs, zx, g = _trace_tile(
                o,
                d,
                tracer,
                cam,
                lights,
                shading,
                albedo,
                ambient,
                zback,
                seed,
                ngroups,
            )
            if ngroups:
                grp[:, sl][:, mask] += g
            # Accumulate the sub-sample
            full = np.zeros((len(d), 5))
            full[mask, :3] = colour
            full[mask, 3] = blocked
            full[mask, 4] = zs
            rgb[sl] += full[:, :3]
            shadow[sl] += full[:, 3]
            zsum[sl] += full[:, 4]
            cover[sl] += mask
            zfull = np.where(mask, full[:, 4], np.inf)
            if zb is not None:
                # The back of the sub-sample that holds the pixel's minimum
                nearer = zfull < zmin[sl]
                back_full = np.full(len(d), np.inf)
                if zx is not None:
                    back_full[mask] = np.where(np.isnan(zx), np.inf, zx)
                zb[sl] = np.where(nearer, back_full, zb[sl])
            np.minimum(zmin[sl], zfull, out=zmin[sl])
            np.maximum(zmax[sl], np.where(mask, zfull, -np.inf), out=zmax[sl])
            if s == pick:
                zpick[sl] = zfull
            for oid_k in np.unique(oid[mask]):
                votes[slot[int(oid_k)], sl] += oid == oid_k

    # Resolve the pixel values
    covered = cover > 0
    rgba = np.empty((npx, 4), np.float32)
    rgba[:, :3] = rgb / s_total
    rgba[:, 3] = cover / s_total
    with np.errstate(divide="ignore", invalid="ignore"):
        sh = np.where(covered, shadow / np.maximum(cover, 1), 0.0)
        if depth_rule == "min":
            z = zmin
        elif depth_rule == "max":
            z = np.where(covered, zmax, np.inf)
        elif depth_rule == "mean":
            z = np.where(covered, zsum / np.maximum(cover, 1), np.inf)
        else:
            z = zpick
    idc = np.zeros(npx)
    if rendered:
        # argmax takes the first of equal counts: ties go to the lower id
        best = np.argmax(votes, axis=0)
        idc = np.where(covered, np.asarray(rendered)[best], 0)
    log.debug("rendered %dx%d, %d sub-samples, objects %s", w, h, s_total, rendered)
    groups = {}
    for k, name in enumerate(names[:ngroups]):
        for c, comp in enumerate("RGB"):
            groups[f"{name}.{comp}"] = (
                (grp[k, :, c] / s_total).reshape(h, w).astype(np.float32)
            )
    crypto, crypto_attrs = {}, []
    if cryptomatte:
        names = [scene.objects[oid - 1].name for oid in rendered]
        crypto, crypto_attrs = cryptomatte_channels(
            votes.reshape(len(rendered), h, w) / s_total, names
        )
    return DepthImage(
        rgba=rgba.reshape(h, w, 4),
        z=z.reshape(h, w).astype(np.float32),
        camera=cam,
        lights=list(scene.lights),
        channels={
            "shadow": np.clip(sh, 0.0, 1.0).reshape(h, w).astype(np.float32),
            "id": idc.reshape(h, w).astype(np.float32),
            **({} if zb is None else {"Zback": zb.reshape(h, w).astype(np.float32)}),
            **groups,
            **crypto,
        },
        attributes=crypto_attrs,
    )


def render_layers(scene, layers=None, **kwargs) -> dict:
    """Render each layer on its own: ``{layer: DepthImage}``.

    Each image holds one layer's objects, shadowed by that layer only: the
    inputs of a composite whose ground truth is ``render(scene)``.
    """
    scene = load_scene(scene)
    names = scene.layers if layers is None else list(layers)
    return {name: render(scene, layers=[name], **kwargs) for name in names}
