"""Tests of reshadow.shadows: applying shadow maps (apply), reshadowing a pair
(engine), every entry point on one engine."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from _strategies import float32_values
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from reshadow.camera import Camera, ViewMismatchError
from reshadow.shadows import apply_shadow, reshadow_pair
from reshadow.shadows.lights import Light, union_lights

SCENES = Path(__file__).resolve().parents[3] / "examples" / "scenes"


def img(value=0.8, shape=(4, 5)):
    rgba = np.full((*shape, 4), value, np.float32)
    rgba[..., 3] = 1.0
    return rgba


@pytest.mark.parametrize("strength", [0.0, 0.3, 0.5, 1.0])
def test_thesis_formula_exact(strength, rng):
    c = rng.rand(4, 5, 4).astype(np.float32)
    s = rng.rand(4, 5).astype(np.float32)
    out, _ = apply_shadow(c, s, strength=strength)
    d = 1.0 - strength  # the thesis' D: fraction kept at S = 0
    expect = ((s * (1 - d)) + d)[..., None] * c[..., :3]
    assert np.allclose(out[..., :3], expect, rtol=1e-6)
    assert np.array_equal(out[..., 3], c[..., 3])


def test_thesis_example_halves():
    c = np.array([[[150, 90, 60, 255]]], np.float32) / 255
    out, shadow = apply_shadow(c, np.zeros((1, 1)))
    assert np.allclose(out[0, 0, :3] * 255, [75, 45, 30], atol=1e-4)
    assert shadow[0, 0] == 1.0


def test_two_lights_each_remove_their_share():
    maps = np.ones((2, 1, 3), np.float32)
    maps[0, 0, 0] = 0  # shadowed from light 0 only
    maps[1, 0, 1] = 0  # from light 1 only
    maps[:, 0, 2] = 0  # from both
    out, shadow = apply_shadow(img(1.0, (1, 3)), maps, strength=1.0, share=[0.75, 0.25])
    assert np.allclose(out[0, :, 0], [0.25, 0.75, 0.0])
    assert np.allclose(shadow[0], [0.75, 0.25, 1.0])


def test_channel_not_darkened_twice():
    s = np.zeros((1, 2), np.float32)  # a new shadow on both pixels
    old = np.array([[1.0, 0.0]], np.float32)  # the first already shadowed
    out, new = apply_shadow(img(0.6, (1, 2)), s, shadow=old, double="channel")
    assert out[0, 0, 0] == pytest.approx(0.6) and out[0, 1, 0] == pytest.approx(0.3)
    assert np.allclose(new, 1.0)
    # Without the remedy the shadowed pixel darkens again
    out, _ = apply_shadow(img(0.6, (1, 2)), s, shadow=old, double="none")
    assert out[0, 0, 0] == pytest.approx(0.3)
    # A partial old shadow: darkened only by the increase
    out, _ = apply_shadow(img(1.0, (1, 1)), np.zeros((1, 1)), shadow=[[0.4]])
    assert out[0, 0, 0] == pytest.approx(1 - 0.5 * 0.6)


def test_selfmap_not_darkened_twice():
    s = np.zeros((1, 2), np.float32)
    self_map = np.array([[0.0, 1.0]], np.float32)  # own shadow on the first
    out, new = apply_shadow(img(0.6, (1, 2)), s, self_map=self_map, double="selfmap")
    assert out[0, 0, 0] == pytest.approx(0.6) and out[0, 1, 0] == pytest.approx(0.3)
    with pytest.raises(ValueError, match="needs `self_map`"):
        apply_shadow(img(), np.ones((4, 5)), double="selfmap")


@given(
    hnp.arrays(np.float32, (3, 4), elements=st.floats(-2, 3, width=32)),
    hnp.arrays(np.float32, (3, 4), elements=st.floats(0, 1, width=32)),
    st.floats(0, 1),
)
def test_never_brightens(s, old, strength):
    c = img(0.7, (3, 4))
    out, new = apply_shadow(c, s, strength=strength, shadow=old)
    assert (out[..., :3] <= c[..., :3] + 1e-7).all() and np.isfinite(out).all()
    assert (new >= old - 1e-7).all()


def test_validation():
    with pytest.raises(ValueError, match="`strength` must be in"):
        apply_shadow(img(), np.ones((4, 5)), strength=2)
    with pytest.raises(ValueError, match="`shadow_map` must have shape"):
        apply_shadow(img(), np.ones((3, 5)))
    with pytest.raises(ValueError, match="`share` must have 1"):
        apply_shadow(img(), np.ones((4, 5)), share=[0.5, 0.5])
    with pytest.raises(ValueError, match="`double` must be one of"):
        apply_shadow(img(), np.ones((4, 5)), double="twice")


def test_union_lights_dedupes():
    a = Light("point", position=(1.0, 2.0, 3.0))
    b = Light("point", position=(1.0, 2.0, 3.0 + 1e-9))
    c = Light("directional", direction=(0.0, -1.0, 0.0))
    assert union_lights([a, c], [b]) == [a, c]


# --- pairs of depth images -----------------------------------------------------


def depth_image(z, rgba=None, lights=(), camera=None, **ch):
    from reshadow.image import DepthImage

    return DepthImage(
        rgba, z.astype(np.float32), camera=camera, lights=list(lights), channels=ch
    )


@pytest.fixture
def pair(camera, plane_depth):
    """A ball hovering over the ground plane, as two images."""
    o, d = camera.rays()
    eye = camera.to_world(np.zeros(3))
    w = camera.to_world(o + d) - eye
    oc = eye - np.array([0.0, 1.0, 0.0])
    b = w @ oc
    disc = b * b - (oc @ oc - 0.6**2)
    with np.errstate(invalid="ignore"):
        t = -b - np.sqrt(disc)
    zs = np.where(disc > 0, t * d[..., 2], np.inf)
    light = Light("point", position=(0.0, 5.0, 1.0))
    a = depth_image(zs, img(0.9, zs.shape), [light], camera)
    b = depth_image(plane_depth, img(0.8, zs.shape), [light], camera)
    return a, b


def test_pair_shadows_receiver_only(pair):
    a, b = pair
    a2, b2 = reshadow_pair(a, b)
    assert (b2.rgba[..., :3] < b.rgba[..., :3] - 1e-3).any()
    assert (b2.rgba[..., :3] <= b.rgba[..., :3] + 1e-7).all()
    assert np.array_equal(b2.rgba[..., 3], b.rgba[..., 3])
    assert "shadow" in b2.channels and b2.channels["shadow"].max() > 0.5
    # The plane under a light overhead casts nothing on the square above it
    assert np.allclose(a2.rgba, a.rgba)


def test_pair_no_lights_or_caster_unchanged(pair, caplog, camera):
    a, b = pair
    a0 = depth_image(a.z, a.rgba, [], camera)
    b0 = depth_image(b.z, b.rgba, [], camera)
    with caplog.at_level(logging.INFO, logger="reshadow.shadows"):
        a2, b2 = reshadow_pair(a0, b0)
    assert a2 is a0 and b2 is b0 and "has lights" in caplog.text
    empty = depth_image(np.full(a.z.shape, np.inf), None, a.lights, camera)
    _, b3 = reshadow_pair(empty, b)
    assert np.array_equal(b3.rgba, b.rgba)


def test_pair_double_remedies(pair):
    a, b = pair
    _, first = reshadow_pair(a, b, filter="none", mutual=False)
    for double in ("channel", "selfmap"):
        # Reshadowing the result again by the same caster changes nothing
        _, again = reshadow_pair(a, first, filter="none", double=double, mutual=False)
        if double == "channel":
            assert np.allclose(again.rgba, first.rgba)
    _, twice = reshadow_pair(a, first, filter="none", double="none", mutual=False)
    assert (twice.rgba[..., 0] < first.rgba[..., 0] - 1e-3).any()


def test_pair_selfmap_leaves_own_shadow(camera):
    # The receiver is a step whose tall part already shadows its low part
    z = np.full((camera.height, camera.width), 9.0, np.float32)
    z[:, camera.width // 2 :] = 6.0
    light = Light("point", position=(30.0, 0.0, 7.5))  # camera space, to the right
    world_light = light.transformed(np.linalg.inv(camera.world_to_camera))
    b = depth_image(z, img(0.8, z.shape), [world_light], camera)
    a = depth_image(z, img(0.8, z.shape), [world_light], camera)
    kw = dict(back="none", filter="none", segment=False)  # the riser casts
    _, none = reshadow_pair(a, b, double="none", **kw)
    _, selfm = reshadow_pair(a, b, double="selfmap", **kw)
    assert (none.rgba[..., 0] < 0.8 - 1e-3).any()
    assert np.allclose(selfm.rgba, b.rgba)


def test_pair_needs_same_view(pair):
    a, b = pair
    other = Camera.look_at(
        (0.0, 2.0, 8.0), (0.0, 0.0, 0.0), fov=45, width=32, height=24
    )
    b_other = depth_image(b.z, b.rgba, b.lights, other)
    with pytest.raises(ViewMismatchError, match="field of view"):
        reshadow_pair(a, b_other)


@settings(max_examples=25, deadline=None)
@given(
    hnp.arrays(
        np.float32, (6, 7),
        elements=float32_values(np.inf, np.nan, 0.0, 1e-30, 1.0, 3.0, 7.5, 1e30),
    ),
    hnp.arrays(
        np.float32, (6, 7), elements=float32_values(np.inf, np.nan, 2.0, 5.0)
    ),
)  # fmt: skip
def test_pair_nan_inf_depths_give_finite_output(za, zb):
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=7, height=6)
    light = Light("point", position=(1.0, 3.0, 2.0))
    a = depth_image(
        np.where(np.isnan(za), np.inf, za), img(0.5, za.shape), [light], cam
    )
    b = depth_image(
        np.where(np.isnan(zb), np.inf, zb), img(0.5, zb.shape), [light], cam
    )
    for double in ("channel", "selfmap"):
        a2, b2 = reshadow_pair(a, b, double=double)
        for im in (a2, b2):
            shadow = im.channels.get("shadow", np.zeros(im.shape))
            assert np.isfinite(im.rgba).all() and np.isfinite(shadow).all()
            assert (im.rgba[..., :3] <= 0.5 + 1e-7).all()


# --- against the reference renderer ---------------------------------------------


def composite(a, b):
    try:
        from reshadow.composite import zcomposite
    except ImportError:  # plain point-sampled Z select
        front = (a.z <= b.z)[..., None]
        return np.where(front, a.rgba, b.rgba)
    return zcomposite(a.rgba, a.z, b.rgba, b.z)[0]


def shadow_iou(scene_file, *, back="mirror", width=160):
    render = pytest.importorskip("reshadow.testing.render")
    from reshadow.shadows.lights import light_shares, shadowing_lights

    path = SCENES / scene_file
    if not path.exists():
        pytest.skip(f"{path} not there")
    kw = dict(width=width, height=width * 3 // 4, supersample=1)
    full = render.render(path, **kw)
    ball = render.render(path, layers=["ball"], **kw)
    plane = render.render(path, layers=["plane"], **kw)
    # The lights' shadows, as the full render's shadow channel counts them
    # (a dome's contact darkening is tests/reshadow/shadows/test_dome.py's)
    lights = shadowing_lights(ball.camera_lights())
    a2, b2 = reshadow_pair(ball, plane, back=back, filter="none", lights=lights)
    out = composite(a2, b2)
    base = composite(ball, plane)
    # Half the weakest light's share (a dome's own occlusion is no shadow here)
    tau = 0.5 * light_shares(shadowing_lights(full.lights)).min()
    plane_id = plane.channels["id"][-1, width // 2]
    on_plane = (full.channels["id"] == plane_id) & (full.rgba[..., 3] > 0.99)
    with np.errstate(invalid="ignore", divide="ignore"):
        dark = 1 - out[..., :3].sum(-1) / base[..., :3].sum(-1)
    truth = (full.channels["shadow"] > tau) & on_plane
    ours = (dark > 0.5 * tau) & on_plane
    return (truth & ours).sum() / max((truth | ours).sum(), 1)


@pytest.mark.slow  # the first render compiles the renderer's kernels
@pytest.mark.parametrize("scene_file", ["ball_over_plane.toml", "two_lights.toml"])
def test_matches_full_render(scene_file):
    assert shadow_iou(scene_file) >= 0.95


@pytest.mark.slow
def test_front_only_misses_the_back_shadow():
    assert shadow_iou("two_lights.toml", back="none") < 0.9


@pytest.mark.parametrize("double", ["channel", "none"])
@pytest.mark.parametrize("lights", [1, 3])
def test_compiled_apply_matches_numpy(double, lights, monkeypatch):
    # From COMPILED_PIXELS_MIN pixels apply_shadow runs compiled: the same
    # image and shadow channel as the numpy form (NaN maps and channels,
    # out-of-range values included)
    import reshadow.shadows.apply as rs

    rng = np.random.default_rng(3)
    h, w = 260, 260
    rgba = rng.random((h, w, 4)).astype(np.float32)
    maps = rng.uniform(-0.2, 1.2, (lights, h, w)).astype(np.float32)
    maps[:, :10] = np.nan
    old = rng.uniform(-0.5, 1.5, (h, w)).astype(np.float32)
    old[5, :] = np.nan
    old[6, :] = np.inf
    old[7, :] = -np.inf
    share = rng.random(lights)
    share /= share.sum()
    assert h * w >= rs.COMPILED_PIXELS_MIN
    kw = dict(strength=0.6, share=share, shadow=old, double=double)
    fast = rs.apply_shadow(rgba, maps, **kw)
    monkeypatch.setattr(rs, "COMPILED_PIXELS_MIN", 10**12)
    slow = rs.apply_shadow(rgba, maps, **kw)
    for f, s in zip(fast, slow, strict=True):
        assert f.dtype == s.dtype == np.float32
        np.testing.assert_allclose(f, s, rtol=2e-7, atol=0)
    assert not np.allclose(fast[0], rgba)


# --- one engine, one settings object -------------------------------------------


def test_no_options_is_the_default_preset_bit_for_bit(pair):
    from reshadow.shadows.settings import resolve

    a, b = pair
    runs = [reshadow_pair(a, b), reshadow_pair(a, b, quality="default"),
            reshadow_pair(a, b, settings=resolve())]  # fmt: skip
    for other in runs[1:]:
        for x, y in zip(runs[0], other, strict=True):
            np.testing.assert_array_equal(x.rgba, y.rgba)
            np.testing.assert_array_equal(x.channels["shadow"], y.channels["shadow"])


def test_settings_or_knobs_not_both(pair):
    from reshadow.shadows.settings import resolve

    with pytest.raises(TypeError, match="not both"):
        reshadow_pair(*pair, settings=resolve(), samples=3)


def test_an_explicit_knob_wins_over_the_preset(camera, plane_depth):
    from reshadow._instrument import counting

    # A caster with a depth jump (a step), which draft segments
    z = np.full(plane_depth.shape, 9.0, np.float32)
    z[:, : z.shape[1] // 2] = 6.0
    light = Light("point", position=(0.0, 5.0, 1.0))
    a = depth_image(z, img(0.9, z.shape), [light], camera)
    b = depth_image(plane_depth, img(0.8, z.shape), [light], camera)
    with counting() as c:
        reshadow_pair(a, b, quality="draft")
        draft = dict(c)
    with counting() as c:
        reshadow_pair(a, b, quality="draft", segment=False)
        off = dict(c)
    assert draft.get("segmentation_pixels", 0) > 0
    assert off.get("segmentation_pixels", 0) == 0


@pytest.mark.parametrize("quality", ["thesis", "draft", "default", "final"])
@pytest.mark.parametrize("method", ["raycast", "shadowmap", "screenspace"])
def test_quantized_depth_is_deterraced_on_every_path(
    pair, quality, method, monkeypatch
):
    # Shadow geometry of quantized depth is de-terraced whatever the preset
    # and backend: the receiver's and the caster's
    import reshadow.surface.terraces as q

    calls = []
    real = q.deterrace

    def spy(depth, step, **kw):
        calls.append(step)
        return real(depth, step, **kw)

    monkeypatch.setattr(q, "deterrace", spy)
    a, b = pair
    from dataclasses import replace

    a, b = replace(a, zstep=0.01), replace(b, zstep=0.02)
    reshadow_pair(a, b, quality=quality, method=method)
    assert 0.01 in calls and 0.02 in calls


# --- dome lights ------------------------------------------------------------------


def test_dome_without_known_shares_changes_nothing_and_casts_no_ray(pair, caplog):
    # The point light gives no intensity: the thesis' strength over the
    # power shares, where a dome has none; its sky is then not sampled
    from reshadow._instrument import counting

    a, b = pair
    with counting() as c:
        a1, b1 = reshadow_pair(a, b)
    alone = c["shadow_queries"]
    dome = Light("dome", intensity=50.0, color=(0.2, 0.4, 1.0), name="sky")
    ad = depth_image(a.z, a.rgba, [*a.lights, dome], a.camera)
    bd = depth_image(b.z, b.rgba, [dome, *b.lights], b.camera)
    with caplog.at_level(logging.INFO, logger="reshadow.shadows"), counting() as c:
        a2, b2 = reshadow_pair(ad, bd)
    assert "light 0 (unnamed) gives no intensity: strength 0.5" in caplog.text
    assert c["shadow_queries"] == alone
    np.testing.assert_array_equal(b2.rgba, b1.rgba)
    np.testing.assert_array_equal(a2.rgba, a1.rgba)
    np.testing.assert_array_equal(b2.channels["shadow"], b1.channels["shadow"])


def test_domes_in_maps_and_fractions(pair):
    from reshadow.shadows.engine import blocked_fractions, cast_shadow_maps
    from reshadow.shadows.geometry import build_caster, caster_labels
    from reshadow.shadows.settings import resolve

    a, b = pair
    dome = Light("dome")
    (point,) = a.lights
    maps, used = cast_shadow_maps(b, a, lights=[dome, point])
    ref, _ = cast_shadow_maps(b, a, lights=[point])
    assert used == [dome, point]
    np.testing.assert_array_equal(maps[1], ref[0])
    # The ball hides some of the ground's sky, never all of it
    sky = maps[0][np.isfinite(maps[0])]
    assert 0.0 < sky.min() < 0.95 and sky.max() == 1.0
    np.testing.assert_array_equal(np.isnan(maps[0]), np.isnan(ref[0]))
    # Given straight to the fractions (as a job's executor does): a row of
    # zeros for the dome, NaN where the receiver has no depth
    s = resolve(None)
    caster = build_caster(a, s, labels=caster_labels(a, s, None))
    f = blocked_fractions(b, caster, [dome, point], s)
    one = blocked_fractions(b, caster, [point], s)
    np.testing.assert_array_equal(f[1], one[0])
    assert np.nanmax(f[0]) == 0.0
    np.testing.assert_array_equal(np.isnan(f[0]), np.isnan(one[0]))
    only = blocked_fractions(b, caster, [dome], s)
    assert only.shape == (1, *b.shape) and np.nanmax(only) == 0.0


@pytest.mark.parametrize("method", ["raycast", "shadowmap", "screenspace"])
def test_backends_skip_domes(pair, method):
    from reshadow.shadows.geometry import build_caster, caster_labels
    from reshadow.shadows.settings import resolve

    a, b = pair
    s = resolve(None, method=method)
    caster = build_caster(a, s, labels=caster_labels(a, s, None))
    from reshadow.shadows.backends import METHODS

    pts = b.camera.points(b.z)
    f = METHODS[method].fraction(
        pts, caster.obj, [Light("dome"), *a.lights], per_light=True
    )
    assert np.nanmax(f[0]) == 0.0 and np.nanmax(f[1]) > 0.5


def _dome_ball(width=48, height=36):
    """Layers ball and plane of the dome-lit example, tiny."""
    from reshadow.testing import load_scene
    from reshadow.testing.render import render

    scene = load_scene(SCENES / "dome_ball.toml")
    return [render(scene, layers=[n], width=width, height=height, supersample=1)
            for n in ("ball", "plane")]  # fmt: skip


def test_shade_receiver_leaves_the_untraced_lights_unblocked():
    from reshadow.shadows.engine import ImageCasters, shade_receiver
    from reshadow.shadows.settings import resolve

    ball, plane = _dome_ball()
    s = resolve()
    lights = union_lights(ball.camera_lights(), plane.camera_lights())
    assert [light.type for light in lights] == ["dome", "point"]
    by = ImageCasters(ball, s)
    full = shade_receiver(plane, by, lights, s)
    _, want = reshadow_pair(ball, plane, settings=s)
    np.testing.assert_array_equal(full.rgba, want.rgba)
    every = shade_receiver(plane, by, lights, s, traced=[1, 0])
    np.testing.assert_array_equal(every.rgba, full.rgba)
    # Nothing traced: nothing blocked, the caster not even needed
    none = shade_receiver(plane, None, lights, s, traced=[])
    np.testing.assert_array_equal(none.rgba, plane.rgba)
    # The key light only: its shadow, not the sky the ball hides
    key = shade_receiver(plane, by, lights, s, traced=[1])
    lost = [(plane.rgba - im.rgba)[..., :3].sum() for im in (key, full)]
    assert 0.0 < lost[0] < lost[1]


def test_two_receivers_side_by_side_are_the_sequential_ones_bit_for_bit(monkeypatch):
    # Both receivers of the dome-lit pair cast rays (the sky each hides from
    # the other): the ball's pass runs in a thread beside the plane's, and
    # gives the images and the work of one pass after the other
    import threading

    from reshadow import _instrument
    from reshadow.shadows import engine

    ball, plane = _dome_ball()
    monkeypatch.setattr(engine, "_side_by_side", lambda *a: False)
    with _instrument.counting() as work:
        want = reshadow_pair(ball, plane)
    once = dict(work)
    where = []
    shade = engine.shade_receiver

    def spy(*a, **k):
        where.append(threading.current_thread().name)
        return shade(*a, **k)

    monkeypatch.setattr(engine, "shade_receiver", spy)
    monkeypatch.setattr(engine, "_side_by_side", lambda *a: True)
    with _instrument.counting() as work:
        got = reshadow_pair(ball, plane)
    assert any(w.startswith("reshadow-receiver") for w in where)
    assert dict(work) == once and once["bvh_builds"] == 2
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g.rgba, w.rgba)
        np.testing.assert_array_equal(g.channels["shadow"], w.channels["shadow"])
    assert not np.array_equal(got[1].rgba, plane.rgba)


def test_receivers_side_by_side_only_with_two_cpus_and_the_memory(monkeypatch):
    from reshadow import _budget, _parallel
    from reshadow._constants import SIDE_BY_SIDE_ESTIMATES
    from reshadow.shadows.engine import _side_by_side
    from reshadow.shadows.settings import resolve

    s = resolve()
    one = sum(s.memory_terms((1080, 1920), 2).values())
    monkeypatch.setattr(_parallel, "threads", lambda: 2)
    both = SIDE_BY_SIDE_ESTIMATES * one
    monkeypatch.setattr(_budget, "_budget", int(1.01 * both))
    assert _side_by_side((1080, 1920), 2, s)
    monkeypatch.setattr(_budget, "_budget", int(0.99 * both))
    assert not _side_by_side((1080, 1920), 2, s)
    # An 8K frame's passes side by side would outgrow a 24 GB machine's budget
    monkeypatch.setattr(_budget, "_budget", 12 * 10**9)
    assert not _side_by_side((4320, 7680), 1, s)
    assert _side_by_side((2160, 3840), 1, s)
    monkeypatch.setattr(_budget, "_budget", None)
    monkeypatch.setattr(_parallel, "threads", lambda: 1)
    assert not _side_by_side((1080, 1920), 2, s)
    # numba's workqueue layer ends the process on parallel kernels from
    # two threads at once
    monkeypatch.setattr(_parallel, "threads", lambda: 2)
    monkeypatch.setenv("NUMBA_THREADING_LAYER", "workqueue")
    assert not _side_by_side((1080, 1920), 2, s)
    monkeypatch.setenv("NUMBA_THREADING_LAYER", "omp")
    assert _side_by_side((1080, 1920), 2, s)


def test_a_deferred_pair_side_by_side_is_the_sequential_one_bit_for_bit(monkeypatch):
    # Large enough that each caster waits for a ray that may meet it
    # (DEFER_MIN_PIXELS) and that a camera's passes switch from rays made as
    # they are read to the rays' arrays: whichever pass builds a caster or
    # its slabs first, the same images
    from reshadow import _constants
    from reshadow.shadows import engine

    ball, plane = _dome_ball(width=320, height=240)
    assert ball.shape[0] * ball.shape[1] >= _constants.DEFER_MIN_PIXELS
    monkeypatch.setattr(engine, "_side_by_side", lambda *a: False)
    want = reshadow_pair(ball, plane)
    monkeypatch.setattr(engine, "_side_by_side", lambda *a: True)
    for _ in range(2):
        got = reshadow_pair(ball, plane)
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(g.rgba, w.rgba)
            np.testing.assert_array_equal(g.channels["shadow"], w.channels["shadow"])
    assert not np.array_equal(want[0].rgba, ball.rgba)


def test_an_error_in_b_s_pass_is_raised_once_a_s_pass_is_over(monkeypatch):
    import threading
    import time

    from reshadow.shadows import engine

    ball, plane = _dome_ball()
    shade = engine.shade_receiver
    over = threading.Event()

    def spy(receiver, *a, **k):
        if receiver is plane:
            raise RuntimeError("B's pass failed")
        time.sleep(0.2)  # A's pass outlasts B's
        try:
            return shade(receiver, *a, **k)
        finally:
            over.set()

    monkeypatch.setattr(engine, "shade_receiver", spy)
    monkeypatch.setattr(engine, "_side_by_side", lambda *a: True)
    with pytest.raises(RuntimeError, match="B's pass failed"):
        reshadow_pair(ball, plane)
    assert over.is_set()


def test_the_darkening_mode_is_decided_once_per_receiver(monkeypatch):
    from reshadow.shadows import engine, shading

    calls = []
    real = shading.darkening_mode

    def spy(receiver, lights, settings):
        calls.append(receiver)
        return real(receiver, lights, settings)

    monkeypatch.setattr(engine, "darkening_mode", spy)
    monkeypatch.setattr(shading, "darkening_mode", spy)
    ball, plane = _dome_ball()
    reshadow_pair(ball, plane)
    assert len(calls) == 2


# --- how much a shadow removes ---------------------------------------------------


def test_per_pixel_shares_remove_each_lights_colour():
    # Two lights whose shares differ per pixel and per channel: a pixel in
    # light 0's shadow loses exactly light 0's colour there
    c = img(1.0, (1, 2))
    share = np.zeros((2, 1, 2, 3))
    share[0] = [[0.2, 0.5, 0.9], [0.7, 0.1, 0.4]]
    share[1] = 1.0 - share[0]
    maps = np.ones((2, 1, 2), np.float32)
    maps[0] = 0.0  # light 0 blocked everywhere
    out, shadow = apply_shadow(c, maps, strength=1.0, share=share, double="none")
    np.testing.assert_allclose(out[0, :, :3], share[1, 0], rtol=1e-6)
    np.testing.assert_allclose(shadow[0], share[0, 0].mean(-1), rtol=1e-6)
    # Half blocked: half of it; a scalar share per pixel works the same
    out, _ = apply_shadow(c, maps * 0 + 0.5, strength=1.0, share=share[..., 0])
    np.testing.assert_allclose(out[0, :, 0], 1 - 0.5 * np.array([1.0, 1.0]), rtol=1e-6)
    with pytest.raises(ValueError, match="per-pixel `share`"):
        apply_shadow(c, maps, share=np.ones((2, 2, 2)))


def _grouped(image, groups):
    """`image` carrying light-group layers (name -> (H, W, 3)) as Arnold names them."""
    from dataclasses import replace

    ch = dict(image.channels)
    for name, g in groups.items():
        for k, comp in enumerate("RGB"):
            ch[f"RGBA_{name}.{comp}"] = g[..., k].astype(np.float32)
    rgba = image.rgba.copy()
    rgba[..., :3] = sum(groups.values())
    return replace(image, rgba=rgba, channels=ch)


def test_light_groups_make_shadows_remove_exactly_the_blocked_light(pair, caplog):
    from dataclasses import replace

    a, b = pair
    key = replace(b.lights[0], name="key")
    fill = Light("point", position=(-4.0, 5.0, 1.0), intensity=0.5, name="fill")
    a = replace(a, lights=[key, fill])
    h, w = b.shape
    # The key's colour varies across the ground; the fill is blue
    ramp = np.linspace(0.2, 0.8, w, dtype=np.float32)[None, :, None]
    groups = {
        "key": np.broadcast_to(ramp * [1.0, 0.9, 0.7], (h, w, 3)).copy(),
        "fill": np.broadcast_to(np.float32([0.05, 0.1, 0.2]), (h, w, 3)).copy(),
    }
    bg = _grouped(replace(b, lights=[key, fill]), groups)
    with caplog.at_level(logging.INFO, logger="reshadow.shadows"):
        _, b2 = reshadow_pair(a, bg, mutual=False)
    assert "each shadow removes its light's own colour" in caplog.text
    # What each light's blocked fraction says: that much of its own colour gone
    from reshadow.shadows.engine import blocked_fractions
    from reshadow.shadows.geometry import build_caster
    from reshadow.shadows.settings import resolve

    s = resolve()
    lights = [light.transformed(a.camera.world_to_camera) for light in a.lights]
    frac = blocked_fractions(bg, build_caster(a, s), lights, s)
    frac = np.nan_to_num(frac)
    lost = [
        f[..., None] * groups[n] for f, n in zip(frac, ("key", "fill"), strict=True)
    ]
    expect = bg.rgba[..., :3] - sum(lost)
    np.testing.assert_allclose(b2.rgba[..., :3], expect, atol=1e-5)
    assert (frac[0] > 0.99).sum() >= 3  # a real umbra of the key
    # The group layers lose the same light: still summing to the beauty
    got = sum(
        np.stack([b2.channels[f"RGBA_{n}.{c}"] for c in "RGB"], -1) for n in groups
    )
    np.testing.assert_allclose(got, b2.rgba[..., :3], atol=1e-5)
    # An explicit strength keeps the thesis' formula over the lights' shares
    _, b3 = reshadow_pair(a, bg, mutual=False, strength=0.5)
    assert not np.allclose(b3.rgba, b2.rgba)


def test_without_groups_for_every_light_auto_is_the_thesis_strength(pair, caplog):
    from dataclasses import replace

    a, b = pair
    key = replace(b.lights[0], name="key")
    a, b = replace(a, lights=[key]), replace(b, lights=[key])
    _, plain = reshadow_pair(a, b, mutual=False)
    _, thesis = reshadow_pair(a, b, mutual=False, strength=0.5)
    np.testing.assert_array_equal(plain.rgba, thesis.rgba)
    other = _grouped(b, {"rim": np.full((*b.shape, 3), 0.8, np.float32)})
    with caplog.at_level(logging.INFO, logger="reshadow.shadows"):
        _, b2 = reshadow_pair(a, other, mutual=False)
    assert "do not cover light key" in caplog.text
    _, b3 = reshadow_pair(a, other, mutual=False, strength=0.5)
    np.testing.assert_array_equal(b2.rgba, b3.rgba)


# --- how much each light's shadow takes: the lights' radiometry -------------------


def _plate_over_ground(lights, half=1.0, y=1.0):
    """(plate, ground): a square plate at height `y` over the ground y = 0
    seen from above at 45 degrees, two images of one view carrying `lights`
    (world space)."""
    camera = Camera.look_at((0.0, 7.0, 7.0), (0.0, 0.0, 0.0), fov=60, width=40,
                            height=30)  # fmt: skip
    o, d = camera.rays()
    w = camera.to_world(o + d) - camera.to_world(o)
    eye = camera.to_world(np.zeros(3))
    z = {}
    for key, height in (("plate", y), ("ground", 0.0)):
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (height - eye[1]) / w[..., 1]
        hit = eye + t[..., None] * w
        inside = t > 0
        if key == "plate":
            inside &= (np.abs(hit[..., 0]) <= half) & (np.abs(hit[..., 2]) <= half)
        z[key] = np.where(inside, t * d[..., 2], np.inf)
    plate = depth_image(z["plate"], img(0.5, z["plate"].shape), lights, camera)
    ground = depth_image(z["ground"], img(0.8, z["ground"].shape), lights, camera)
    return plate, ground


def _irradiance(light, points, normal):
    """A point light's I cos(theta) / r^2 at camera-space `points`."""
    v = np.asarray(light.position) - points
    r2 = (v * v).sum(-1)
    cos = np.maximum(0.0, (v @ normal) / np.sqrt(r2))
    return light.intensity * cos / r2


def test_shadowed_pixels_lose_the_blocked_lights_share_of_the_irradiance(
    caplog,
):
    # A near light overhead and a weaker one to the side: the plate's two
    # shadows fall apart; in the near light's shadow a pixel keeps exactly
    # the other light's share of its irradiance, I cos / r^2 each
    from reshadow.shadows.engine import blocked_fractions
    from reshadow.shadows.geometry import build_caster
    from reshadow.shadows.settings import resolve

    near = Light("point", position=(0.0, 4.0, 0.0), intensity=16.0)
    side = Light("point", position=(5.0, 3.0, 0.0), intensity=5.0)
    plate, ground = _plate_over_ground([near, side])
    knobs = dict(filter="none", back="none", mutual=False)
    with caplog.at_level(logging.INFO, logger="reshadow.shadows"):
        _, out = reshadow_pair(plate, ground, **knobs)
    assert "every light gives its intensity" in caplog.text
    s = resolve(None, **knobs)
    lights = plate.camera_lights()
    frac = blocked_fractions(ground, build_caster(plate, s), lights, s)
    up = ground.camera.world_to_camera[1, :3]  # world +y in camera space (rows)
    pts = ground.points()
    e = [_irradiance(light, pts, up / np.linalg.norm(up)) for light in lights]
    for blocked, kept in ((0, e[1]), (1, e[0])):
        only = (frac[blocked] == 1.0) & (frac[1 - blocked] == 0.0)
        assert only.sum() >= 4
        ratio = out.rgba[..., 0][only] / ground.rgba[..., 0][only]
        np.testing.assert_allclose(ratio, (kept / (e[0] + e[1]))[only], rtol=1e-5)
    lit = (frac == 0.0).all(0)
    np.testing.assert_array_equal(out.rgba[lit], ground.rgba[lit])
    # Not the lights' shares of the whole image (the thesis' 0.5 of them)
    _, thesis = reshadow_pair(plate, ground, strength=0.5, **knobs)
    assert not np.allclose(thesis.rgba, out.rgba)


def test_awkward_lights_give_finite_shares_and_never_brighten():
    # A light under the ground, a directional one parallel to it, a light
    # at a ground pixel's own position, and a dome: finite, no pixel brighter
    plate, ground = _plate_over_ground([])
    at = tuple(ground.camera.to_world(ground.points()[25, 20]))
    lights = [
        Light("point", position=(0.0, -1.0, 0.0), intensity=3.0),
        Light("directional", direction=(1.0, 0.0, 0.0), intensity=2.0),
        Light("point", position=at, intensity=1.0),
        Light("point", position=(0.0, 4.0, 0.0), intensity=16.0),
        Light("dome", intensity=0.5),
    ]
    plate, ground = _plate_over_ground(lights)
    a2, b2 = reshadow_pair(plate, ground, filter="none")
    for before, after in ((plate, a2), (ground, b2)):
        assert np.isfinite(after.rgba).all()
        assert (after.rgba[..., :3] <= before.rgba[..., :3]).all()
        assert np.isfinite(after.channels["shadow"][before.has_depth]).all()
    assert (b2.rgba[..., :3] < ground.rgba[..., :3] - 0.05).any()


def test_lights_without_intensity_take_the_thesis_strength(caplog):
    # One light of two gives no intensity: no weighing them at each pixel
    lights = [Light("point", position=(0.0, 4.0, 0.0), intensity=16.0, name="key"),
              Light("point", position=(5.0, 3.0, 0.0), name="fill")]  # fmt: skip
    plate, ground = _plate_over_ground(lights)
    with caplog.at_level(logging.INFO, logger="reshadow.shadows"):
        _, auto = reshadow_pair(plate, ground, mutual=False)
    assert "light fill gives no intensity: strength 0.5 (the thesis')" in caplog.text
    _, thesis = reshadow_pair(plate, ground, mutual=False, strength=0.5)
    np.testing.assert_array_equal(auto.rgba, thesis.rgba)


@pytest.mark.parametrize("strength", [0.3, 1.0])
def test_explicit_strength_is_the_thesis_formula_bit_for_bit(
    strength,
):
    # Intensities given and a dome: an explicit strength still takes each
    # light's share of the whole image's power, the dome none
    from reshadow.shadows.engine import blocked_fractions, shadow_maps
    from reshadow.shadows.geometry import build_caster
    from reshadow.shadows.lights import light_shares
    from reshadow.shadows.settings import resolve

    lights = [Light("point", position=(0.0, 4.0, 0.0), intensity=16.0),
              Light("point", position=(5.0, 3.0, 0.0), intensity=5.0),
              Light("dome", intensity=0.3)]  # fmt: skip
    plate, ground = _plate_over_ground(lights)
    knobs = dict(strength=strength, mutual=False)
    _, out = reshadow_pair(plate, ground, **knobs)
    s = resolve(None, **knobs)
    cam_lights = plate.camera_lights()
    frac = blocked_fractions(ground, build_caster(plate, s), cam_lights, s)
    rgba, shadow = apply_shadow(
        ground.rgba, shadow_maps(frac, s, ground.z), strength=strength,
        share=light_shares(cam_lights), shadow=None,
    )  # fmt: skip
    np.testing.assert_array_equal(out.rgba, rgba)
    np.testing.assert_array_equal(out.channels["shadow"], shadow)


def test_light_groups_win_over_the_radiometry(caplog):
    lights = [
        Light("point", position=(0.0, 4.0, 0.0), intensity=16.0, name="key"),
        Light("point", position=(5.0, 3.0, 0.0), intensity=5.0, name="fill"),
    ]
    plate, ground = _plate_over_ground(lights)
    h, w = ground.shape
    groups = {"key": np.full((h, w, 3), 0.2, np.float32),
              "fill": np.full((h, w, 3), 0.6, np.float32)}  # fmt: skip
    grouped = _grouped(ground, groups)
    with caplog.at_level(logging.INFO, logger="reshadow.shadows"):
        _, out = reshadow_pair(plate, grouped, mutual=False, filter="none")
    assert "each shadow removes its light's own colour" in caplog.text
    assert "every light gives its intensity" not in caplog.text
    # In the key's umbra only the fill's colour is left: 0.6, not the
    # fill's share of the irradiance
    assert np.isclose(out.rgba[..., :3], 0.6, atol=1e-6).all(-1).any()


def test_a_domes_share_escapes_the_channel_remedy():
    # A pixel the shadow channel says is shadowed (from the point light: it
    # faces away) still loses the sky the other layer hides; the point
    # light's part is remedied as ever
    c = img(1.0, (1, 2))
    share = np.zeros((2, 1, 2, 3))
    share[0] = 0.25  # the point light
    share[1] = 0.75  # the dome
    maps = np.zeros((2, 1, 2), np.float32)  # both blocked at both pixels
    old = np.array([[1.0, 0.0]], np.float32)
    kw = dict(strength=1.0, share=share, shadow=old, double="channel")
    out, new = apply_shadow(c, maps, remedied=[True, False], **kw)
    np.testing.assert_allclose(out[0, :, 0], [0.25, 0.0], atol=1e-7)
    # The channel counts the point light's shadow only, never the sky
    np.testing.assert_allclose(new[0], [1.0, 0.25])
    # So a later pass still darkens a new shadow of the point light where
    # only the sky was hidden before
    sky_only = np.stack([np.ones((1, 2), np.float32), np.zeros((1, 2), np.float32)])
    first, ch = apply_shadow(
        c, sky_only, remedied=[True, False], **dict(kw, shadow=None)
    )
    np.testing.assert_allclose(ch[0], [0.0, 0.0])
    point = share[:1] / first[..., :3]  # the point light's share of what is left
    second, _ = apply_shadow(
        first, maps[:1], strength=1.0, share=point, shadow=ch, double="channel"
    )
    assert (second[0, :, 0] < first[0, :, 0] - 0.2).all()
    # Without the exemption the old shadow hides the dome's darkening
    out, _ = apply_shadow(c, maps, **kw)
    np.testing.assert_allclose(out[0, :, 0], [1.0, 0.0], atol=1e-7)
    with pytest.raises(ValueError, match="`remedied` must have 2"):
        apply_shadow(c, maps, remedied=[True], **kw)


@pytest.mark.parametrize(
    "knobs", [dict(method="screenspace", steps=32), dict(method="shadowmap", bias=2.0)]
)
def test_a_dome_with_a_backend_knob_set_is_cast_by_rays(knobs):
    # The sky's rays need a ray caster; the method's own knob given by the
    # user (steps, resolution) has no meaning there and must not refuse it
    ball, plane = _dome_ball()
    _, plane2 = reshadow_pair(ball, plane, mutual=False, **knobs)
    assert (plane2.rgba[..., :3] < plane.rgba[..., :3] - 1e-4).any()


@pytest.mark.parametrize("double", ["channel", "none"])
@pytest.mark.parametrize("free", [None, [True, False, False], [False, True, True]])
def test_compiled_per_channel_apply_is_numpy_bit_for_bit(double, free, monkeypatch):
    # Per-pixel, per-channel shares (a radiometric darkening, a dome's free
    # part among them): the compiled pass gives the numpy form's image and
    # shadow channel bit for bit, NaN, negative and out-of-range values
    # included
    import reshadow.shadows.apply as rs

    rng = np.random.default_rng(5)
    h, w, n = 1, 70000, 3
    rgba = rng.uniform(-0.1, 1.5, (h, w, 4)).astype(np.float32)
    rgba[0, :50, 0] = np.nan
    rgba[0, 50:100, :3] = 0.0
    maps = rng.uniform(-0.2, 1.2, (n, h, w)).astype(np.float32)
    maps[:, :, 100:120] = np.nan
    maps[:, :, 120:140] = 1.0
    old = rng.uniform(-0.5, 1.5, (h, w)).astype(np.float32)
    old[0, 200:210], old[0, 210:220], old[0, 220:230] = np.nan, np.inf, -np.inf
    share = rng.random((n, h, w, 3))
    share /= share.sum(0)
    assert h * w >= rs.COMPILED_PIXELS_MIN
    kw = dict(strength=0.9, share=share, shadow=old, double=double, remedied=(
        None if free is None else [not f for f in free]))  # fmt: skip
    fast = _compiled_run(rs, monkeypatch, lambda: rs.apply_shadow(rgba, maps, **kw))
    monkeypatch.setattr(rs, "COMPILED_PIXELS_MIN", 10**12)
    slow = rs.apply_shadow(rgba, maps, **kw)
    for f, s in zip(fast, slow, strict=True):
        assert f.dtype == s.dtype == np.float32
        np.testing.assert_array_equal(f, s)
    assert not np.allclose(fast[0], rgba, equal_nan=True)


def _compiled_run(rs, monkeypatch, run):
    """run()'s result, checking that it took the compiled per-channel pass."""
    calls = []
    compiled = rs._apply_channels

    def spy(*a, **k):
        calls.append(1)
        return compiled(*a, **k)

    monkeypatch.setattr(rs, "_apply_channels", spy)
    out = run()
    monkeypatch.setattr(rs, "_apply_channels", compiled)
    assert calls, "the compiled pass did not run"
    return out


@pytest.mark.parametrize("order", ["C", "F"])
@pytest.mark.parametrize("remedied", [None, [True, False]])
def test_compiled_apply_at_the_shadowed_pixels_is_numpy_bit_for_bit(
    remedied, order, monkeypatch
):
    # apply_shadow_at's compiled pass reads and writes the pixels in place:
    # the same image and shadow channel as its numpy form, whatever the
    # inputs' memory layout (a transposed image and shadow channel are
    # regressions: the pass once wrote into a copy of them)
    import reshadow.shadows.apply as rs

    rng = np.random.default_rng(8)
    h, w, n = 300, 300, 2
    rgba = rng.uniform(0, 1.2, (h, w, 4)).astype(np.float32)
    maps = rng.uniform(-0.1, 1.3, (n, h, w)).astype(np.float32)
    maps[:, :40] = 1.0  # lit: not in `at`
    at = (maps < 1).any(0)
    maps[0, 100, :] = np.nan
    old = rng.uniform(-0.5, 1.5, (h, w)).astype(np.float32)
    old[200, :] = np.nan
    share = rng.random((n, int(at.sum()), 3))
    share /= share.sum(0)
    assert at.sum() >= rs.COMPILED_PIXELS_MIN
    if order == "F":
        rgba, old = np.asfortranarray(rgba), np.asfortranarray(old)
    kw = dict(strength=0.8, share=share, shadow=old, remedied=remedied)
    fast = _compiled_run(
        rs, monkeypatch, lambda: rs.apply_shadow_at(rgba, maps, at, **kw)
    )
    whole = _compiled_run(rs, monkeypatch, lambda: rs.apply_shadow(
        rgba, maps, share=_spread(share, at), shadow=old, strength=0.8,
        remedied=remedied))  # fmt: skip
    monkeypatch.setattr(rs, "COMPILED_PIXELS_MIN", 10**12)
    slow = rs.apply_shadow_at(rgba, maps, at, **kw)
    for f, s, g in zip(fast, slow, whole, strict=True):
        np.testing.assert_array_equal(f, s)
        np.testing.assert_array_equal(g, s)
    assert not np.array_equal(fast[0], rgba)


def _spread(share, at):
    """(L, K, 3) shares of the pixels of `at` as (L, M, N, 3), 0 elsewhere."""
    out = np.zeros((share.shape[0], *at.shape, 3))
    out[:, at] = share
    return out


def test_each_receiver_s_normals_are_made_once(monkeypatch):
    # The lights' rays from every pixel and a dome's sky read the same
    # points and normals of a receiver: made once for both passes
    import reshadow.shadows.caster as caster_mod

    render = pytest.importorskip("reshadow.testing.render")
    kw = dict(width=96, height=72, supersample=1)
    path = SCENES / "dome_ball.toml"
    a, b = (render.render(path, layers=[n], **kw) for n in ("ball", "plane"))
    assert {light.type for light in a.lights} >= {"dome", "point"}
    calls = []
    grid_normals = caster_mod.grid_normals

    def counted(points):
        if np.ndim(points) == 3 and np.shape(points)[:2] == a.shape:
            calls.append(1)
        return grid_normals(points)

    monkeypatch.setattr(caster_mod, "grid_normals", counted)
    reshadow_pair(a, b)
    assert len(calls) == 2  # one per receiver


@pytest.mark.parametrize("side_by_side", [False, True])
def test_each_images_points_are_made_once_for_its_frame_and_its_caster(
    monkeypatch, side_by_side
):
    # The dome-lit pair: each image is a receiver (its frame's points) and
    # a caster (its reconstruction's points); the same camera points serve
    # both, read-only, and the result is the one made with two calls each
    from reshadow.camera import Camera
    from reshadow.shadows import engine

    ball, plane = _dome_ball()
    monkeypatch.setattr(engine, "_side_by_side", lambda *a: side_by_side)
    made = []
    points = Camera.points

    def spy(self, depth, **kw):
        out = points(self, depth, **kw)
        made.append(out)
        return out

    monkeypatch.setattr(Camera, "points", spy)
    got = reshadow_pair(ball, plane)
    shared = [p for p in made if not p.flags.writeable]
    assert len(shared) == 2 and len(made) == 2, len(made)
    monkeypatch.setattr(engine.ImageCasters, "points", lambda self: spy(
        self.image.camera, engine.geometry_depth(self.image)))  # fmt: skip
    made.clear()
    want = reshadow_pair(ball, plane)
    assert len(made) == 4  # each image's points made twice
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g.rgba, w.rgba)
    assert not np.array_equal(got[1].rgba, plane.rgba)


def test_reconstruct_refuses_points_of_another_shape(camera):
    from reshadow.surface import reconstruct

    z = np.full((camera.height, camera.width), 5.0)
    with pytest.raises(ValueError, match="`points` has shape"):
        reconstruct(z, camera, points=np.zeros((2, 2, 3)))


def _bounds():
    """(knob, value) pairs: each knob at its bounds (the costly ones at a
    small top) and at each of its choices, with its backend's method."""
    from reshadow.shadows.knobs import KNOBS

    cap = {"samples": 24, "supersample": 3, "antialias": 4, "resolution": 256,
           "steps": 64, "density": 4, "width": 16, "decimate": 0.9}  # fmt: skip
    out = []
    for k in KNOBS:
        if k.kind == "choice":
            vals = [c for c in k.choices if c not in (k.aliases or {})]
        elif k.kind == "bool":
            vals = [False, True]
        else:
            lo = 0.0 if k.lo is None else k.lo
            hi = min(10.0 if k.hi is None else k.hi, cap.get(k.name, np.inf))
            vals = [type(lo)(lo) if k.kind == "float" else int(lo),
                    float(hi) if k.kind == "float" else int(hi)]  # fmt: skip
            vals += [c for c in k.choices]  # strength='auto'
        out += [(k, v) for v in vals]
    return out


@pytest.mark.parametrize("knob,value", _bounds(),
                         ids=lambda x: getattr(x, "name", str(x)))  # fmt: skip
def test_every_knob_at_its_bounds_shades_a_scene_of_every_light(knob, value):
    # Every knob at its lowest and highest value and every choice, on a
    # scene of every kind of light (area lights sampled once and more):
    # no error, finite colours, never brighter than the layers, and the
    # lights' shadows darkening the ground somewhere
    from _box_scene import box_and_ground

    lights = [
        Light("sphere", position=(1.0, 4.0, 1.0), radius=0.4, intensity=20.0),
        Light("rect", position=(-1.5, 3.0, -0.5), u=(0.0, 0.0, 1.0),
              v=(1.0, 0.0, 0.0), intensity=15.0),  # emits down
        Light("directional", direction=(0.3, -1.0, 0.2), intensity=1.0),
        Light("point", position=(-2.0, 3.0, 1.0), intensity=10.0),
        Light("dome", intensity=0.1),
    ]  # fmt: skip
    box, ground = box_and_ground(lights, size=(64, 48))
    kw = {knob.name: value}
    if knob.method is not None:
        kw["method"] = knob.method
    box2, ground2 = reshadow_pair(box, ground, **kw)
    for before, after in ((box, box2), (ground, ground2)):
        assert np.isfinite(after.rgba).all()
        assert (after.rgba[..., :3] <= before.rgba[..., :3] + 1e-6).all()
    dark = ground2.rgba[..., 0] < ground.rgba[..., 0] - 1e-3
    if kw.get("strength") != 0.0:
        assert dark.sum() > 10
