"""reshadow.shadows.reach: a plane between a caster and a receiver's rays."""

from __future__ import annotations

import numpy as np
import pytest
from _box_scene import box_and_ground

from reshadow.shadows import reach, reshadow_pair
from reshadow.shadows.engine import blocked_fractions
from reshadow.shadows.geometry import build_caster
from reshadow.shadows.lights import Light
from reshadow.shadows.reach import cannot_shadow, caster_reach, depth_reach
from reshadow.shadows.settings import resolve


def _box_over_ground(lift, *, tilt=0.0, lights=()):
    """(box, ground): a unit box whose bottom is `lift` over the ground."""
    return box_and_ground(lights, lift=lift, tilt=tilt, size=(40, 30))


def _in_camera(image, *lights):
    return [lt.transformed(image.camera.world_to_camera) for lt in lights]


@pytest.mark.parametrize("zdeep", [False, True])
def test_a_ground_cannot_shadow_a_box_over_it_from_lights_above(zdeep):
    box, ground = _box_over_ground(0.3)
    z = ground.z.astype(np.float64)
    deep = float(np.nanmax(z[np.isfinite(z)])) * 2 if zdeep else None
    reach = depth_reach(z, ground.camera, zdeep=deep)

    def test(*lights):
        return cannot_shadow(reach, box.z, box.camera, _in_camera(box, *lights))

    assert test(Light("point", position=(1.0, 5.0, 0.0)))
    assert test(Light("directional", direction=(0.3, -1.0, 0.2)))
    assert test(Light("sphere", position=(0.0, 4.0, 1.0), radius=0.5))
    assert test(Light("rect", position=(0.0, 4.0, 0.0), u=(1, 0, 0), v=(0, 0, 1)))
    # A light under the ground, a sun from below, a sphere through it
    assert not test(Light("point", position=(1.0, -1.0, 0.0)))
    assert not test(Light("directional", direction=(0.0, 1.0, 0.2)))
    assert not test(Light("sphere", position=(3.0, 0.2, 0.0), radius=0.5))
    # Two lights: one below is enough to cast
    assert not test(
        Light("point", position=(0, 5, 0)), Light("point", position=(0, -2, 0))
    )


def test_a_box_on_the_ground_is_not_out_of_reach():
    box, ground = _box_over_ground(0.0)
    reach = depth_reach(ground.z, ground.camera)
    light = _in_camera(box, Light("point", position=(1.0, 5.0, 0.0)))
    assert not cannot_shadow(reach, box.z, box.camera, light)


def test_the_reach_of_a_mesh_is_its_vertices():
    rng = np.random.default_rng(2)
    v = rng.normal(size=(500, 3)) * [3.0, 0.01, 2.0]  # flat in y
    r = caster_reach(v)
    assert abs(abs(r.normal[1]) - 1.0) < 1e-3
    along = v @ r.normal
    assert r.low == along.min() and r.high == along.max()
    assert caster_reach(np.full((4, 3), np.nan)) is None


def test_an_empty_receiver_is_out_of_reach_and_no_lights_too():
    box, ground = _box_over_ground(0.3)
    reach = depth_reach(ground.z, ground.camera)
    light = _in_camera(box, Light("point", position=(1.0, 5.0, 0.0)))
    empty = np.full(box.z.shape, np.inf)
    assert cannot_shadow(reach, empty, box.camera, light)
    assert cannot_shadow(reach, box.z, box.camera, [])


@pytest.mark.parametrize("deferred", [False, True])
def test_out_of_reach_is_never_wrong(monkeypatch, deferred):
    # Wherever the test says no ray can meet the caster, the exact rays meet
    # nothing; it says so for some of the scenes. Deferred: the reach of the
    # pixels and their back's limit, before the mesh is built
    from reshadow import _constants

    if deferred:
        monkeypatch.setattr(_constants, "DEFER_MIN_PIXELS", 1)
    rng = np.random.default_rng(4)
    said = []
    for k in range(24):
        quality, back = ("draft", "default")[k % 2], ("auto", "none")[k % 3 > 0]
        s = resolve(quality=quality, back=back)
        lift = float(rng.choice([0.0, 0.01, 0.05, 0.3, 1.0]))
        tilt = float(rng.uniform(-0.3, 0.3))
        pos = rng.uniform(-3, 3, 3) + [0.0, float(rng.choice([-1.0, 0.5, 4.0])), 0.0]
        kind = rng.choice(["point", "directional", "sphere", "rect"])
        if kind == "directional":
            light = Light("directional", direction=rng.normal(size=3))
        elif kind == "sphere":
            light = Light("sphere", position=pos, radius=float(rng.uniform(0.1, 1)))
        elif kind == "rect":
            light = Light("rect", position=pos, u=(1.0, 0.2, 0.0), v=(0.0, 0.3, 1.0))
        else:
            light = Light("point", position=pos)
        box, ground = _box_over_ground(lift, tilt=tilt)
        lights = _in_camera(box, light)
        caster = build_caster(ground, s)
        assert caster.reach is not None
        assert (caster.obj._mesh is None) == deferred  # not built yet
        out = cannot_shadow(caster.reach, box.z, box.camera, lights)
        said.append(out)
        if out:
            f = blocked_fractions(box, caster, lights, s)
            assert np.nan_to_num(f, nan=0.0).max() == 0.0
    assert any(said) and not all(said)


@pytest.mark.parametrize("mode", ["radiometry", "groups", "explicit", "thesis"])
def test_an_unreachable_receiver_is_shaded_as_its_rays_would_shade_it(
    monkeypatch, mode
):
    # The box over the ground casts no ray, and comes out bit for bit as
    # its rays (all unblocked) would leave it, whatever the darkening:
    # the shadow channel, light groups (a negative one clipped as the
    # shading clips it) and all
    from reshadow._instrument import counting

    kw = {"intensity": 30.0} if mode in ("radiometry", "groups") else {}
    light = Light("point", position=(1.0, 5.0, 0.5), name="key", **kw)
    box, ground = _box_over_ground(0.3, lights=[light])
    box.channels["shadow"] = np.full(box.shape, -0.0, np.float32)
    if mode == "groups":
        for c in "RGB":
            box.channels[f"key.{c}"] = box.rgba[..., 0] * 0.5
        box.channels["key.R"][0, 0] = -0.01
    knobs = {"strength": 0.7} if mode == "explicit" else {}
    if mode == "thesis":
        knobs = {"quality": "thesis"}
    with counting() as c:
        got_box, got_ground = reshadow_pair(box, ground, **knobs)
    culled = c["shadow_queries"]
    monkeypatch.setattr(reach, "out_of_reach", lambda *a: False)
    with counting() as c:
        want_box, want_ground = reshadow_pair(box, ground, **knobs)
    assert c["shadow_queries"] > culled  # the box's rays were not cast
    assert not np.array_equal(got_ground.rgba, ground.rgba)  # the box shadows
    assert sorted(got_box.channels) == sorted(want_box.channels)
    for k, v in want_box.channels.items():
        assert got_box.channels[k].tobytes() == v.tobytes(), k
    assert got_box.rgba.tobytes() == want_box.rgba.tobytes()
    assert got_ground.rgba.tobytes() == want_ground.rgba.tobytes()
