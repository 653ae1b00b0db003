"""Tests of reshadow.shadows.shading: shading computed where shadows fall only."""

from __future__ import annotations

import numpy as np
import pytest

from reshadow.image import DepthImage
from reshadow.shadows.apply import apply_shadow
from reshadow.shadows.knobs import FILTERS
from reshadow.shadows.lights import Light
from reshadow.shadows.settings import resolve
from reshadow.shadows.shading import _darkening, darkening_mode, shade, shadow_maps

#: shade against the dense computation: one float32 rounding of the output
#: (2 ulps relative). The sparse path takes the receiver's points and normals
#: from the compiled per-pixel kernels, the dense one from the camera's numpy
#: form on small images: the same formulas, float64 roundings apart.
SPARSE_RTOL = 2.4e-7

WORLD_LIGHTS = [
    Light("point", position=(0.0, 5.0, 1.0), intensity=20.0, name="key"),
    Light(
        "sphere",
        position=(-3.0, 4.0, 2.0),
        radius=0.8,
        intensity=9.0,
        color=(0.9, 0.8, 1.0),
        name="fill",
    ),  # fmt: skip
    Light("directional", direction=(0.3, -1.0, -0.2), intensity=0.7, name="sun"),
    Light("dome", intensity=0.1, name="sky"),
]


def _receiver(camera, plane_depth, rng, *, groups=False):
    h, w = plane_depth.shape
    rgba = np.ones((h, w, 4), np.float32)
    rgba[..., :3] = rng.uniform(0.0, 1.0, (h, w, 3))
    rgba[2, :, :3] = 0.0  # black pixels: the channels' mean
    old = rng.uniform(-0.2, 1.2, (h, w)).astype(np.float32)
    old[3, :] = np.nan
    ch = {"shadow": old}
    if groups:
        parts = rng.dirichlet(np.ones(len(WORLD_LIGHTS)), (h, w, 3))
        for i, light in enumerate(WORLD_LIGHTS):
            for k, comp in enumerate("RGB"):
                ch[f"RGBA_{light.name}.{comp}"] = (
                    rgba[..., k] * parts[..., k, i]
                ).astype(np.float32)
    return DepthImage(rgba, plane_depth, camera=camera, lights=WORLD_LIGHTS,
                      channels=ch)  # fmt: skip


def _sparse(rng, shape, n, depth, density=0.2):
    """(n, *shape) float32 fractions: some pixels blocked, NaN without depth."""
    f = rng.uniform(0.0, 1.0, (n, *shape)) * (rng.random((n, *shape)) < density)
    f[:, ~depth] = np.nan
    return f.astype(np.float32)


def _dense(receiver, frac, lights, s, *, own=None, sky=None):
    """shade's result computed on every pixel: shares of the whole image."""
    maps = shadow_maps(frac, s, receiver.z)
    how = darkening_mode(receiver, lights, s)
    strength, share, _ = _darkening(receiver, lights, s, how, own=own, sky=sky)
    self_map = None if own is None else 1.0 - np.nan_to_num(own, nan=0.0)
    return apply_shadow(
        receiver.rgba, maps, strength=strength, share=share,
        shadow=receiver.channels.get("shadow"), self_map=self_map,
        double=s.double, remedied=[light.type != "dome" for light in lights],
    )  # fmt: skip


@pytest.mark.parametrize("double", ["channel", "selfmap", "none"])
@pytest.mark.parametrize("groups", [False, True])
@pytest.mark.parametrize("filter", ["none", "weighted"])
def test_shading_where_shadows_fall_equals_the_dense_computation(
    camera, plane_depth, double, groups, filter
):
    rng = np.random.default_rng(7)
    receiver = _receiver(camera, plane_depth, rng, groups=groups)
    lights = receiver.camera_lights()
    s = resolve(None, filter=filter, double=double)
    assert darkening_mode(receiver, lights, s)[0] == (
        "groups" if groups else "radiometry"
    )
    depth = receiver.has_depth
    frac = _sparse(rng, receiver.shape, len(lights), depth)
    sky = rng.uniform(0.3, 1.0, receiver.shape)
    own = _sparse(rng, receiver.shape, len(lights), depth, 0.1)
    own = own if double == "selfmap" else None
    out = shade(receiver, frac, lights, s, own=own, sky=sky)
    rgba, shadow = _dense(receiver, frac, lights, s, own=own, sky=sky)
    # The points and normals the caller made already (the rays'): the same
    # image bit for bit, the frame asked for once and only for the shares
    from reshadow.shadows.shares import receiver_frame

    asked = []

    def frame():
        asked.append(1)
        return receiver_frame(receiver)

    given = shade(receiver, frac, lights, s, own=own, sky=sky, frame=frame)
    assert asked == ([] if groups else [1])
    np.testing.assert_array_equal(given.rgba, out.rgba)
    np.testing.assert_array_equal(given.channels["shadow"], out.channels["shadow"])
    assert out.rgba.dtype == np.float32
    assert not np.allclose(out.rgba, receiver.rgba)
    np.testing.assert_allclose(out.rgba, rgba, rtol=SPARSE_RTOL, atol=0)
    np.testing.assert_allclose(out.channels["shadow"], shadow, rtol=SPARSE_RTOL,
                               atol=0)  # fmt: skip
    if groups:
        maps = shadow_maps(frac, s, receiver.z)
        from reshadow.shadows.shares import darkened_groups

        how = darkening_mode(receiver, lights, s)
        dense = darkened_groups(receiver, rgba, maps, lights, how[1])
        for c, v in dense.items():
            np.testing.assert_allclose(out.channels[c], v, rtol=SPARSE_RTOL,
                                       atol=1e-7)  # fmt: skip


@pytest.mark.parametrize("double", ["channel", "selfmap"])
@pytest.mark.parametrize("filter", FILTERS)
def test_a_receiver_without_shadow_comes_back_unchanged(
    camera, plane_depth, double, filter, monkeypatch
):
    import reshadow.shadows.shading as shading
    import reshadow.shadows.shares as shares

    rng = np.random.default_rng(8)
    receiver = _receiver(camera, plane_depth, rng)
    receiver.channels["shadow"][0, :4] = [-0.0, 0.0, np.inf, -np.inf]
    lights = receiver.camera_lights()
    s = resolve(None, double=double, filter=filter, width=2)
    frac = np.zeros((len(lights), *receiver.shape), np.float32)
    frac[:, ~receiver.has_depth] = np.nan
    frac[0, 1, 1] = -0.25  # below 0: lit too
    own = frac.copy() if double == "selfmap" else None
    calls = []
    real = shares.radiometric_shares

    def counted(*args, **kwargs):
        calls.append(args[1].shape)
        return real(*args, **kwargs)

    monkeypatch.setattr(shares, "radiometric_shares", counted)
    out = shade(receiver, frac, lights, s, own=own)
    # no pixel's shares computed; without a self map, no shading at all
    assert calls == ([] if own is None else [(0, 3)])
    assert (out.rgba is receiver.rgba) == (own is None)
    np.testing.assert_array_equal(out.rgba, receiver.rgba)
    old = receiver.channels["shadow"]
    want = np.clip(np.nan_to_num(old, nan=0.0), 0.0, 1.0)
    np.testing.assert_array_equal(out.channels["shadow"], want)
    # Byte for byte what the general path gives, every filter run
    monkeypatch.setattr(shading, "_nothing_darkens", lambda *a: False)
    general = shade(receiver, frac, lights, s, own=own)
    assert out.rgba.tobytes() == general.rgba.tobytes()
    assert out.channels["shadow"].tobytes() == general.channels["shadow"].tobytes()
    # The same as a dense computation
    rgba, shadow = _dense(receiver, frac, lights, s, own=own)
    np.testing.assert_array_equal(out.rgba, rgba)
    np.testing.assert_array_equal(out.channels["shadow"], shadow)


@pytest.mark.parametrize("strength", ["auto", 0.5])
def test_nothing_blocked_under_other_modes_takes_the_general_path(
    camera, plane_depth, strength
):
    # Without the lights' intensities (the thesis' strength) or with an
    # explicit one, the dense apply_shadow shades: no shortcut
    import reshadow.shadows.shading as shading
    from reshadow.shadows.lights import Light

    rng = np.random.default_rng(3)
    receiver = _receiver(camera, plane_depth, rng)
    lights = [Light("point", position=(0.0, 5.0, 1.0), name="key")]
    s = resolve(None, strength=strength)
    mode = darkening_mode(receiver, lights, s)
    assert mode[0] in ("thesis", "explicit")
    frac = np.zeros((1, *receiver.shape), np.float32)
    assert not shading._nothing_darkens(receiver, frac, s, None, mode)
    assert shade(receiver, frac, lights, s).rgba is not receiver.rgba


def test_apply_at_reads_the_old_shadow_as_apply_shadow_does():
    # apply_shadow_at reads the shadow channel in float32 for the whole
    # image: the same values as apply_shadow's float64 reading, rounded,
    # for NaN, infinities, values out of 0 .. 1 and past float32's range
    from reshadow.shadows.apply import apply_shadow_at

    old = np.array([[np.nan, np.inf, -np.inf, 1e300, -1e300, 0.3, 2.0, -0.5]])
    rgba = np.ones((1, 8, 4), np.float32)
    lit = np.ones((1, 1, 8))
    at = np.zeros((1, 8), bool)
    at[0, 5] = True
    _, new_at = apply_shadow_at(rgba, lit, at, shadow=old)
    _, new = apply_shadow(rgba, lit, shadow=old)
    assert new_at.dtype == np.float32
    assert np.array_equal(new_at, new.astype(np.float32))
    assert new_at.tolist() == [[0.0, 1.0, 0.0, 1.0, 0.0, np.float32(0.3), 1.0, 0.0]]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_old_shadow_reads_as_nan_to_num_then_clip_bit_for_bit(dtype):
    # NaN 0, +inf 1, -inf 0, the rest clipped to 0 .. 1: the bytes of
    # nan_to_num followed by the clip, signed zeros and denormals included
    from reshadow.shadows.apply import old_shadow

    x = np.array([[np.nan, np.inf, -np.inf, -0.0, 0.0, 0.5, -2.0, 3.0, 1e-45,
                   -1e-45, 1e300, -1e300]])  # fmt: skip
    with np.errstate(over="ignore"):
        want = np.array(x, dtype)
    np.nan_to_num(want, copy=False, nan=0.0, posinf=1.0, neginf=0.0)
    np.clip(want, 0, 1, out=want)
    got = old_shadow(x, x.shape, dtype)
    assert got.dtype == dtype and got.tobytes() == want.tobytes()


def test_irradiance_shares_in_chunks_are_one_pass_bit_for_bit(monkeypatch):
    # Many pixels' shares in chunks side by side (reshadow._parallel): each
    # pixel's from its own point and normal, the same doubles as one pass,
    # every kind of light, the dome's sky and the receiver's own map
    from reshadow import _parallel
    from reshadow.shadows.shares import radiometric_shares

    rng = np.random.default_rng(5)
    k = 3 * _parallel.MIN_CHUNK + 11
    pts = rng.uniform(-2.0, 2.0, (k, 3)) + [0.0, 0.0, 6.0]
    nrm = rng.normal(size=(k, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    pts[::97] = np.nan  # no depth
    sky = rng.uniform(0.0, 1.0, k)
    own = rng.uniform(0.0, 1.0, (len(WORLD_LIGHTS), k))
    monkeypatch.setattr(_parallel, "threads", lambda: 3)
    chunked = radiometric_shares(WORLD_LIGHTS, pts, nrm, samples=4, sky=sky, own=own)
    monkeypatch.setattr(_parallel, "threads", lambda: 1)
    whole = radiometric_shares(WORLD_LIGHTS, pts, nrm, samples=4, sky=sky, own=own)
    np.testing.assert_array_equal(chunked, whole)
    assert chunked.shape == (len(WORLD_LIGHTS), k, 3)
    assert (chunked.sum(0) > 0.99).mean() > 0.5  # lit pixels' shares sum to 1
    # no light: no share, whatever the self map's (empty) rows
    none = radiometric_shares([], pts, nrm, samples=4, own=own[:0])
    assert none.shape == (0, k, 3)


def test_the_shares_of_each_pixels_irradiance_are_the_array_rule():
    # The compiled pass against numpy's rule it replaces: no light where a
    # value is NaN or infinite, each light's part of the sum, 0 where
    # nothing lights the pixel, in 0 .. 1
    import _reshadow_native as _native

    rng = np.random.default_rng(7)
    e = rng.uniform(0.0, 2.0, (3, 5000, 3))
    e[0, ::7] = np.nan
    e[1, ::11, 1] = np.inf
    e[2, ::13] = -np.inf
    e[:, ::17] = 0.0  # unlit
    e[1, ::19, 2] = -0.5  # a negative part: shares clipped
    want = np.nan_to_num(e, nan=0.0, posinf=0.0, neginf=0.0)
    total = want.sum(0)
    with np.errstate(invalid="ignore", divide="ignore"):
        want = np.clip(np.where(total > 0, want / total, 0.0), 0.0, 1.0)
    got = e.copy()
    _native.normalize_shares(got, 0, 2500)
    _native.normalize_shares(got, 2500, 5000)
    np.testing.assert_array_equal(got, want)
    assert (got[:, ::17] == 0).all() and ((got.sum(0) > 0.99).mean() > 0.5)
    with pytest.raises(ValueError, match="out of range"):
        _native.normalize_shares(got, 0, 5001)
