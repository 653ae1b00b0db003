"""Applying shadow maps to images, and reshadowing a pair (thesis 5.3, 5.4).

The thesis darkens a pixel of colour c under shadow-map value S (1 lit,
0 black) to ``c' = (S (1 - D) + D) c``. It calls D "the intensity reduction
to be performed when S is 0", but at S = 0 the formula gives ``c' = D c``:
D is the fraction of the intensity *kept*. Its default halves the colour
(D = 0.5), which both readings agree on. This module exposes the unambiguous
``strength = 1 - D``, the fraction of the colour a full shadow removes, and
evaluates the thesis' formula exactly: ``c' = (1 - strength (1 - S)) c``.

Several lights: each light's map removes only that light's share of the
colour (:func:`reshadow.lights.light_shares`),
``c' = (1 - strength * sum_l share_l (1 - S_l)) c``.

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

import logging
from dataclasses import replace
from typing import Literal

import numpy as np

from ._validation import check_rgba, validate_method
from .camera import COMPILED_RAYS_MIN as COMPILED_PIXELS_MIN
from .filtering import FILTERS, filter_shadow_map
from .lights import Light, light_shares

__all__ = [
    "apply_shadow",
    "cast_shadow_maps",
    "reshadow_pair",
    "union_lights",
    "DOUBLE_MODES",
]

log = logging.getLogger(__name__)

DOUBLE_MODES = ("channel", "selfmap", "none")


def apply_shadow(
    rgba,
    shadow_map,
    *,
    strength: float = 0.5,
    share=None,
    shadow=None,
    self_map=None,
    double: Literal["channel", "selfmap", "none"] = "channel",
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
    share : array_like of shape (L,), optional
        Each light's share of the light; None: equal shares.
    shadow : array_like of shape (M, N), optional
        The image's ``shadow`` channel (0 lit .. 1 shadowed); None: 0.
    self_map : array_like of shape (M, N) or (L, M, N), optional
        The receiver's own shadow map per light, for ``double='selfmap'``.
    double : {'channel', 'selfmap', 'none'}, optional
        Remedy against darkening twice (module docstring).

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
    if not 0.0 <= float(strength) <= 1.0:
        raise ValueError(f"`strength` must be in [0, 1], got {strength}")
    maps = _as_maps(shadow_map, (h, w), "shadow_map", keep_float=True)
    n = maps.shape[0]
    if share is None:
        wts = np.full(n, 1.0 / n)
    else:
        wts = np.asarray(share, np.float64).reshape(-1)
        if wts.shape != (n,):
            raise ValueError(f"`share` must have {n} values, got {wts.size}")
    if double != "selfmap" and h * w >= COMPILED_PIXELS_MIN:
        return _apply_compiled(img, maps, wts, shadow, strength, double)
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
        present = np.tensordot(wts, np.maximum(black, self_black), axes=1)
        black = np.maximum(0.0, black - self_black)
    cast = np.clip(np.tensordot(wts, black, axes=1), 0.0, 1.0)
    old = np.zeros((h, w))
    if shadow is not None:
        old = np.asarray(shadow, np.float64)
        if old.shape != (h, w):
            raise ValueError(f"`shadow` must have shape {(h, w)}, got {old.shape}")
        old = np.clip(np.nan_to_num(old, nan=0.0, posinf=1.0, neginf=0.0), 0, 1)
    if double == "channel":
        darken = np.maximum(0.0, cast - old)
        new = np.maximum(old, cast)
    elif double == "selfmap":
        darken = cast
        new = np.maximum(old, present)
    else:
        darken = cast
        new = np.maximum(old, cast)
    factor = (1.0 - float(strength) * darken).astype(np.float32)
    out = img.copy()
    out[..., :3] *= factor[..., None]
    return out, new.astype(np.float32)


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


def _same_light(a: Light, b: Light) -> bool:
    da, db = a.to_dict(), b.to_dict()
    if da.keys() != db.keys():
        return False
    for k, va in da.items():
        vb = db[k]
        if isinstance(va, (list, tuple, float, int)) and not isinstance(va, bool):
            x, y = np.asarray(va, float), np.asarray(vb, float)
            if x.shape != y.shape or not np.allclose(x, y, rtol=1e-6, atol=1e-9):
                return False
        elif va != vb:
            return False
    return True


def union_lights(*groups) -> list[Light]:
    """The lights of all `groups` (camera space), each distinct light once."""
    out: list[Light] = []
    for group in groups:
        for light in group:
            if not any(_same_light(light, o) for o in out):
                out.append(light)
    return out


def _geometry_depth(img) -> np.ndarray:
    """The depth to build shadow geometry from: de-terraced if quantized."""
    if not img.zstep:
        return img.z
    from .quantized import deterrace

    return deterrace(img.z, img.zstep).astype(np.float32)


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


def reshadow_pair(
    a,
    b,
    *,
    mutual: bool = True,
    strength: float = 0.5,
    filter: str = "box",
    width: int = 1,
    samples: int = 1,
    lights=None,
    double: Literal["channel", "selfmap", "none"] = "channel",
    back: Literal["none", "mirror", "slab", "auto"] = "auto",
    engine: str = "auto",
    extrapolate: bool = False,
    labels_a=None,
    labels_b=None,
    hidden: Literal["none", "extend"] = "none",
    method: str | None = None,
    quality: str | None = None,
    **method_options,
):
    """Give two depth images of one view the shadows they cast on each other.

    A's visible surface is reconstructed (:func:`reshadow.surface.reconstruct`)
    and shadows B (thesis chapter 5); with `mutual`, B's shadows A as well.

    Parameters
    ----------
    a, b : DepthImage
        The same view (:func:`reshadow.camera.require_same_view`).
    mutual : bool, optional
        Also shadow A by B (the thesis' mutual reshadowing). If False only B
        is reshadowed and A comes back unchanged.
    strength : float, optional
        Fraction of the colour a full shadow removes (thesis' ``1 - D``).
    filter : {'box', 'weighted', 'gaussian', 'bilateral', 'none'}, optional
        Shadow-map filter (:func:`reshadow.filtering.filter_shadow_map`).
        The default is the thesis' box filter (section 5.2), chosen by
        measurement: against the full render of the ball-over-plane scene
        (320x240, 4x4 supersampling) it gives shadow IoU 0.988 and PSNR
        32.08 dB, where the thesis' preferred weighted filter, which only
        darkens and so grows each shadow by a ring, gives 0.944 and 31.91 dB
        (no filter: 0.991, 32.05 dB).
    width : int, optional
        Filter half-width.
    samples : int, optional
        Shadow rays per area light.
    lights : sequence of Light, optional
        Lights in the shared camera space. None: the union of both files'
        lights, each carried into camera space by its own file's
        ``worldToCamera``, every distinct light once.
    double : {'channel', 'selfmap', 'none'}, optional
        Double-shadow remedy (:func:`apply_shadow`).
    back : {'auto', 'none', 'mirror', 'slab'}, optional
        Close each caster segment with a back surface
        (:func:`reshadow.surface.reconstruct`): recovers the part of a
        shadow cast by the caster's hidden back. 'none' is the thesis'
        front surface only. The default 'auto' (facet slabs for segments
        made of planar facets, the mirror for curved ones) was chosen by
        measurement: on every example scene its shadow IoU against the full
        render is at least the front-only one, where 'mirror' alone makes
        boxes too deep (``examples/reshadow_accuracy.py``).
    engine : str, optional
        Ray backend (:func:`reshadow.ray.get_backend`).
    extrapolate : bool, optional
        Reconstruct with extrapolated silhouette corners.
    labels_a, labels_b : ndarray of int, shape (M, N), optional
        Region labels of each image: segments reconstructed separately.
    hidden : {'none', 'extend'}, optional
        'extend': each caster's regions are continued behind the nearer
        regions of the same image that hide part of them, as extra caster
        geometry only (:func:`reshadow.surface.reconstruct`); receivers and
        colour are unchanged. 'none' (default): visible surfaces only.
        Measured by ``examples/reshadow_accuracy.py`` (320 px wide): with
        segmentation labels 'extend' is within 0.001 of 'none' on every
        example scene (occluding: shadow IoU 0.988 both); without labels it
        lifts occluding from 0.735 to 0.795 and costs a segmentation of
        each caster, hence 'none' here and 'extend' in the CLI's
        ``--reshadow``, which guards against occlusions its segmentation
        misses.

    method : {'raycast', 'shadowmap', 'screenspace'}, optional
        Shadow backend (:mod:`reshadow.shadow_methods`); None is the exact
        ray cast of this function.
    quality : {'draft', 'default', 'final'}, optional
        A preset of cost knobs read off the measured accuracy/time front
        (:mod:`reshadow.presets`, ``examples/accuracy_vs_time.py``).
    **method_options
        Backend and cost knobs (``density``, ``receiver_density``,
        ``supersample``, ``resolution``,
        ``bias``, ``pcf``, ``steps``, ``thickness`` ...). Any of `method`,
        `quality` or these hands the work to
        :func:`reshadow.shadow_methods.reshadow_layers` (which does not
        complete hidden surfaces).

    Returns
    -------
    a2, b2 : DepthImage
        Copies with darkened colour and updated ``shadow`` channel. When
        there are no lights, or the caster is empty, the inputs come back
        unchanged (and the reason is logged at INFO level).

    Notes
    -----
    Awkward lights give finite results, each tested in
    ``tests/reshadow/test_shadow.py``:

    * a point light inside a caster's bounding box is handled like any
      other: a receiver point is shadowed when the caster's surface lies
      between it and the light, so a light enclosed by a closed (completed)
      caster shadows every receiver point;
    * a light exactly at a caster vertex lights what it would light from
      just off the caster on the receiver's side (shadow rays aim at the
      light from their pushed origin and stop short of it);
    * lights behind the camera (negative camera-space z) need nothing
      special: shadow rays run from the receivers to the light wherever it
      is;
    * a directional light parallel to a receiving plane never shadows the
      plane by itself, and a caster standing on the plane casts its endless
      strip (the ray origin goes to the camera's side of the plane);
    * any number of lights: each is its own map, weighted by its share.
    """
    if quality is not None or method not in (None, "raycast") or method_options:
        from .shadow_methods import reshadow_layers

        given = dict(filter=filter, width=width, samples=samples, back=back)
        dflt = dict(filter="box", width=1, samples=1, back="auto")
        return reshadow_layers(
            a, b, quality=quality, method=method, mutual=mutual,
            strength=strength, lights=lights, double=double, engine=engine,
            extrapolate=extrapolate, labels_a=labels_a, labels_b=labels_b,
            **{k: v for k, v in given.items() if v != dflt[k]}, **method_options,
        )  # fmt: skip
    from .camera import require_same_view

    validate_method(filter, FILTERS, "filter")
    validate_method(double, DOUBLE_MODES, "double")
    from .surface import BACKS

    validate_method(back, BACKS, "back")
    ca = a.require_camera("reshadowing")
    cb = b.require_camera("reshadowing")
    require_same_view(ca, cb, (a.name, b.name))
    if lights is None:
        lights = union_lights(a.camera_lights(), b.camera_lights())
    lights = list(lights)
    if not lights:
        log.info("reshadow: neither %s nor %s has lights: unchanged", a.name, b.name)
        return a, b
    from .shadow import ShadowCaster
    from .surface import HIDDEN, reconstruct

    validate_method(hidden, HIDDEN, "hidden")
    kw = dict(extrapolate=extrapolate, back=back, hidden=hidden)
    # Quantized depth: shadow geometry from the de-terraced surface
    geo = {"a": _geometry_depth(a), "b": _geometry_depth(b)}
    mesh = {
        "a": reconstruct(geo["a"], ca, labels=labels_a, **kw),
        "b": reconstruct(geo["b"], cb, labels=labels_b, **kw),
    }
    casters: dict = {}

    def caster(key):
        if key not in casters:
            casters[key] = ShadowCaster(mesh[key], engine=engine)
        return casters[key]

    shares = light_shares(lights)

    def shade(recv, key_recv, key_cast):
        if mesh[key_cast].is_empty:
            log.info(
                "reshadow: %s has no surface to cast shadows: %s unchanged",
                (a if key_cast == "a" else b).name,
                recv.name,
            )
            return recv
        cam = recv.camera
        pts = cam.points(geo[key_recv])
        ray_kw = {}
        if recv.zstep:
            from ._constants import RAY_OFFSET_ABS, RAY_OFFSET_REL

            # Depth known to half a step: rays start a step off the receiver
            # (or the usual magnitude-scaled offset, if that is larger)
            usual = RAY_OFFSET_REL * np.linalg.norm(pts, axis=-1) + RAY_OFFSET_ABS
            ray_kw = dict(offset=np.fmax(usual, recv.zstep))
        if double == "selfmap":
            from .shadow import grid_normals

            # One set of ray origins for the cast and the self-shadow map, off
            # the receiver by a pixel's footprint (its own facets are that
            # close), so that the two maps agree where both are dark
            off = _footprint(pts)
            if recv.zstep:
                off = np.fmax(off, recv.zstep)
            ray_kw = dict(normals=grid_normals(pts), offset=off)
        frac = _fraction(pts, caster(key_cast), lights, samples, engine, **ray_kw)
        maps = np.stack(
            [
                filter_shadow_map(1.0 - f, kind=filter, width=width, depth=recv.z)
                for f in frac
            ]
        )
        self_map = None
        if double == "selfmap":
            if mesh[key_recv].is_empty:
                self_map = np.ones_like(maps)
            else:
                sf = _fraction(pts, caster(key_recv), lights, samples, engine, **ray_kw)
                self_map = 1.0 - np.nan_to_num(sf, nan=0.0)
        rgba, shadow = apply_shadow(
            recv.rgba,
            maps,
            strength=strength,
            share=shares,
            shadow=recv.channels.get("shadow"),
            self_map=self_map,
            double=double,
        )
        channels = dict(recv.channels)
        channels["shadow"] = shadow
        return replace(recv, rgba=rgba, channels=channels)

    b2 = shade(b, "b", "a")
    a2 = shade(a, "a", "b") if mutual else a
    return a2, b2


def cast_shadow_maps(
    receiver,
    caster,
    *,
    lights=None,
    samples: int = 1,
    filter: str = "none",
    width: int = 1,
    back: Literal["none", "mirror", "slab", "auto"] = "auto",
    engine: str = "auto",
    extrapolate: bool = False,
    labels=None,
    method: str | None = None,
    quality: str | None = None,
    **method_options,
):
    """The shadow maps a caster image casts on a receiver image, per light.

    The caster's visible surface is reconstructed
    (:func:`reshadow.surface.reconstruct`, with its `back` completion) and a
    shadow ray goes from every receiver pixel to every light (thesis 5.1);
    each light's map is then filtered (thesis 5.2).

    Parameters
    ----------
    receiver, caster : DepthImage
        The same view (:func:`reshadow.camera.require_same_view`).
    lights : sequence of Light, optional
        Lights in the shared camera space; None: the union of both files'
        lights (as :func:`reshadow_pair`).
    samples, filter, width, back, engine, extrapolate
        As for :func:`reshadow_pair`; the filter defaults to 'none' here.
    labels : ndarray of int, shape (M, N), optional
        Region labels of the caster.
    method, quality, **method_options
        As for :func:`reshadow_pair`: any of them hands the work to
        :func:`reshadow.shadow_methods.shadow_maps` (another backend, a
        preset, the cost knobs).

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
    >>> from reshadow.lights import Light
    >>> cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=4, height=3)
    >>> wall = DepthImage(None, np.full((3, 4), 5.0), cam)
    >>> nothing = DepthImage(None, np.full((3, 4), np.inf), cam)
    >>> maps, _ = cast_shadow_maps(wall, nothing, lights=[Light("point", (0, 0, 1))])
    >>> maps.shape, float(maps.min())
    ((1, 3, 4), 1.0)
    """
    if quality is not None or method not in (None, "raycast") or method_options:
        from .shadow_methods import shadow_maps

        given = dict(filter=filter, width=width, samples=samples, back=back)
        dflt = dict(filter="none", width=1, samples=1, back="auto")
        return shadow_maps(
            receiver, caster, quality=quality, method=method, lights=lights,
            engine=engine, extrapolate=extrapolate, labels=labels,
            **{k: v for k, v in given.items() if v != dflt[k]}, **method_options,
        )  # fmt: skip
    from .camera import require_same_view
    from .shadow import ShadowCaster
    from .surface import BACKS, reconstruct

    validate_method(filter, FILTERS, "filter")
    validate_method(back, BACKS, "back")
    cr = receiver.require_camera("casting shadows")
    cc = caster.require_camera("casting shadows")
    require_same_view(cr, cc, (receiver.name, caster.name))
    if lights is None:
        lights = union_lights(receiver.camera_lights(), caster.camera_lights())
    lights = list(lights)
    h, w = receiver.shape
    if not lights:
        return np.zeros((0, h, w), np.float32), lights
    mesh = reconstruct(caster.z, cc, extrapolate=extrapolate, labels=labels, back=back)
    pts = cr.points(receiver.z)
    frac = _fraction(pts, ShadowCaster(mesh, engine=engine), lights, samples, engine)
    maps = np.stack(
        [
            filter_shadow_map(1.0 - f, kind=filter, width=width, depth=receiver.z)
            for f in frac
        ]
    )
    return maps.astype(np.float32), lights


def _fraction(pts, caster, lights, samples, engine, **kw):
    from .shadow import shadow_fraction

    return shadow_fraction(
        pts, caster, lights, samples=samples, per_light=True, engine=engine, **kw
    )
