"""Tests of the composite plan: culling is real (work counters) and exact."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from reshadow._instrument import counting
from reshadow.jobs import (
    LayerInput,
    build_plan,
    can_shadow,
    caster_bounds,
    execute,
    receiver_bounds,
)
from reshadow.shadows.geometry import has_depth_jumps
from reshadow.shadows.lights import Light
from reshadow.testing import load_scene
from reshadow.testing.render import render

pytest.importorskip("embreex")

W, H = 48, 36

BALL_OVER_PLANE = {
    "ambient": 0.2,
    "camera": {"eye": [0, 4, 9], "target": [0, 0.6, 0], "fov": 45,
               "width": W, "height": H},
    "lights": [{"type": "point", "position": [2.5, 7, 5], "intensity": 0.8}],
    "objects": [
        {"name": "ball", "type": "sphere", "center": [0, 1.4, 0], "radius": 1.0,
         "color": [0.85, 0.3, 0.2]},
        {"name": "plane", "type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0],
         "size": [8, 8], "color": [0.8, 0.8, 0.8]},
    ],
}  # fmt: skip


def _scene(**changes):
    d = copy.deepcopy(BALL_OVER_PLANE)
    d.update(changes)
    return load_scene(d)


def _layers(scene, names=None, flags=None):
    flags = flags or {}
    names = names or scene.layers
    return [
        LayerInput(n, render(scene, layers=n, supersample=1), **flags.get(n, {}))
        for n in names
    ]


def _far_scene():
    """The ball far to the right of the plane, the light on the left."""
    d = copy.deepcopy(BALL_OVER_PLANE)
    d["objects"][0]["center"] = [5.5, 1.0, 0.0]
    d["objects"][0]["radius"] = 0.6
    d["objects"][1]["size"] = [4, 4]
    d["lights"][0]["position"] = [-4.0, 6.0, 0.0]
    d["camera"]["target"] = [2.0, 0.5, 0.0]
    d["camera"]["fov"] = 60
    return load_scene(d)


def _same(a, b):
    """Bit-for-bit equality of two plan results (composite and layers)."""
    assert np.array_equal(a.image.rgba, b.image.rgba)
    assert np.array_equal(a.image.z, b.image.z)
    assert a.layers.keys() == b.layers.keys()
    for k in a.layers:
        la, lb = a.layers[k], b.layers[k]
        assert np.array_equal(la.rgba, lb.rgba)
        assert la.channels.keys() == lb.channels.keys()
        for c in la.channels:
            assert np.array_equal(la.channels[c], lb.channels[c], equal_nan=True)


def _run(layers, **kw):
    with counting() as c:
        plan = build_plan(layers, **kw)
        res = execute(plan)
    return plan, res, dict(c)


# --------------------------------------------------------------------------
# bounding volumes


def test_can_shadow_point_light_cases():
    light = Light("point", position=(0.0, 10.0, 0.0))
    floor = np.array([[-1, 0, -1], [1, 0, 1]], float)
    between = np.array([[-0.2, 4, -0.2], [0.2, 5, 0.2]])
    beside = np.array([[3, 4, -0.2], [4, 5, 0.2]])
    above = np.array([[-0.2, 11, -0.2], [0.2, 12, 0.2]])
    below = np.array([[-0.2, -3, -0.2], [0.2, -2, 0.2]])
    assert can_shadow(between, floor, light)
    assert not can_shadow(beside, floor, light)
    assert not can_shadow(above, floor, light)
    assert not can_shadow(below, floor, light)
    assert not can_shadow(None, floor, light)


def test_can_shadow_directional_light_sweeps_to_infinity():
    sun = Light("directional", direction=(0.0, -1.0, 0.0))
    floor = np.array([[-1, 0, -1], [1, 0, 1]], float)
    high = np.array([[-0.5, 1e4, -0.5], [0.5, 1e4 + 1, 0.5]])
    aside = np.array([[2, 1, -0.5], [3, 2, 0.5]])
    assert can_shadow(high, floor, sun)
    assert not can_shadow(aside, floor, sun)
    slant = Light("directional", direction=(-1.0, -1.0, 0.0))  # from +x
    assert can_shadow(aside, floor, slant)


def test_can_shadow_area_light_reaches_further_than_its_centre():
    floor = np.array([[-1, 0, -1], [1, 0, 1]], float)
    box = np.array([[1.6, 5, -0.2], [1.8, 5.2, 0.2]])
    point = Light("point", position=(0.0, 10.0, 0.0))
    sphere = Light("sphere", position=(0.0, 10.0, 0.0), radius=3.0)
    assert not can_shadow(box, floor, point)
    assert can_shadow(box, floor, sphere)


def _segment_hits_box(p, q, box):
    """Slab test of the segment p -> q against an axis-aligned box."""
    d = q - p
    t0, t1 = 0.0, 1.0
    for k in range(3):
        if abs(d[k]) < 1e-15:
            if p[k] < box[0, k] or p[k] > box[1, k]:
                return False
            continue
        a, b = (box[0, k] - p[k]) / d[k], (box[1, k] - p[k]) / d[k]
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    return t0 <= t1


def test_can_shadow_is_conservative(rng):
    # Whenever a sampled segment from the receiver box to the light meets the
    # caster box, the test must say "can shadow"
    misses = 0
    for _ in range(150):
        rc = rng.uniform(-3, 3, 3)
        rbox = np.stack([rc - rng.uniform(0.1, 2, 3), rc + rng.uniform(0.1, 2, 3)])
        cc = rng.uniform(-4, 4, 3)
        cbox = np.stack([cc - rng.uniform(0.1, 1, 3), cc + rng.uniform(0.1, 1, 3)])
        light = Light("point", position=tuple(rng.uniform(-6, 6, 3)))
        if can_shadow(cbox, rbox, light):
            continue
        misses += 1
        pts = rbox[0] + rng.uniform(0, 1, (300, 3)) * (rbox[1] - rbox[0])
        lp = np.asarray(light.position)
        assert not any(_segment_hits_box(p, lp, cbox) for p in pts)
    assert misses > 10  # the test exercised the "cannot" side


def _backs():
    from reshadow import surface

    return getattr(surface, "BACKS", ("none", "mirror"))


@pytest.mark.parametrize("back", _backs())
@pytest.mark.parametrize("sampling", ["center", "corner"])
@pytest.mark.parametrize("layer", ["ball", "box"])
def test_caster_bounds_hold_the_reconstruction(back, sampling, layer):
    from reshadow.surface import reconstruct

    box = {"name": "box", "type": "box", "center": [0.5, 1.0, 0.5], "size": 1.2,
           "rotation": [10, 30, 0]}  # fmt: skip
    scene = _scene(objects=[*BALL_OVER_PLANE["objects"], box])
    img = render(scene, layers=layer, supersample=1, sampling=sampling)
    box = caster_bounds(img, back=back)
    for extrapolate in (False, True):
        mesh = reconstruct(img.z, img.camera, back=back, extrapolate=extrapolate)
        v = mesh.vertices[np.unique(mesh.faces)]
        tol = 1e-9 * np.abs(box).max()
        assert np.all(v >= box[0] - tol) and np.all(v <= box[1] + tol)


def test_receiver_bounds_are_the_points_box():
    img = render(_scene(), layers="plane", supersample=1)
    p = img.camera.points(img.z)
    p = p[np.isfinite(p).all(-1)]
    np.testing.assert_allclose(
        receiver_bounds(img), np.stack([p.min(0), p.max(0)]), rtol=1e-9, atol=1e-9
    )


def test_has_depth_jumps():
    from segmentation import segment_for_reshadow

    scene = _scene()
    ball = render(scene, layers="ball", supersample=1, width=96)
    both = render(scene, supersample=1, width=96)
    assert not has_depth_jumps(ball)
    assert segment_for_reshadow(ball).max() == 1
    assert has_depth_jumps(both)
    assert segment_for_reshadow(both).max() > 1


# --------------------------------------------------------------------------
# culling: the work is really skipped, the output is the same


def test_no_lights_casts_no_rays_and_builds_nothing():
    layers = _layers(_scene(lights=[]))
    plan, res, work = _run(layers)
    assert plan.step("shadows").skipped
    assert "no lights" in plan.step("shadows").reason
    assert work.get("rays", 0) == 0
    assert work.get("bvh_builds", 0) == 0
    assert work.get("triangles", 0) == 0
    plan_all, res_all, work_all = _run(layers, plan="all")
    assert work_all.get("bvh_builds", 0) > 0  # plan=all still builds
    assert work_all.get("rays", 0) == 0
    _same(res, res_all)


def test_caster_out_of_reach_builds_no_acceleration_structure():
    layers = _layers(_far_scene(), flags={"plane": {"cast": False}})
    plan, res, work = _run(layers)
    step = plan.step("shadow ball -> plane")
    assert step.skipped and "shadow volume" in step.reason
    assert plan.step("reconstruct ball").skipped
    assert work.get("bvh_builds", 0) == 0
    assert work.get("triangles", 0) == 0
    assert work.get("rays", 0) == 0
    plan_all, res_all, work_all = _run(layers, plan="all")
    assert work_all["bvh_builds"] == 1 and work_all["rays"] > 0
    _same(res, res_all)


def test_caster_in_reach_is_traced_and_darkens():
    layers = _layers(_scene(), flags={"plane": {"cast": False}})
    plan, res, work = _run(layers)
    assert not plan.step("shadow ball -> plane").skipped
    assert work["rays"] > 0 and work["bvh_builds"] == 1
    before = layers[1].image.rgba[..., :3].sum()
    assert res.layers["plane"].rgba[..., :3].sum() < before
    assert res.layers["plane"].channels["shadow"].max() > 0.5


def _two_balls():
    d = copy.deepcopy(BALL_OVER_PLANE)
    d["lights"] = [{"type": "point", "position": [-12.0, 1.0, 0.0]}]
    d["objects"] = [
        {"name": "left", "type": "sphere", "center": [-1.6, 1.0, 0.0], "radius": 0.8},
        {"name": "right", "type": "sphere", "center": [1.6, 1.0, 0.0], "radius": 0.8},
    ]
    d["camera"]["target"] = [0.0, 1.0, 0.0]
    return load_scene(d)


def test_one_direction_only_is_not_mutual():
    layers = _layers(_two_balls())
    plan, res, work = _run(layers, shadows={"segment": False})
    assert not plan.step("shadow left -> right").skipped
    assert plan.step("shadow right -> left").skipped
    mutual = plan.step("mutual left <-> right")
    assert mutual.skipped and "only left -> right" in mutual.reason
    assert work["bvh_builds"] == 1
    _, res_all, work_all = _run(layers, plan="all", shadows={"segment": False})
    assert work_all["bvh_builds"] == 2
    _same(res, res_all)


@pytest.mark.parametrize("shadows", [None, {"quality": "draft"}, {"filter": "box"}])
def test_plan_equals_reshadow_pair(shadows):
    # Jobs and the library run one engine with one settings object
    from reshadow.shadows import reshadow_pair

    layers = _layers(_two_balls())
    _, res, _ = _run(layers, shadows=shadows)
    a2, b2 = reshadow_pair(layers[0].image, layers[1].image, **(shadows or {}))
    assert np.array_equal(res.layers["left"].rgba, a2.rgba)
    assert np.array_equal(res.layers["right"].rgba, b2.rgba)
    assert np.array_equal(res.layers["right"].channels["shadow"], b2.channels["shadow"])


def test_no_depth_jumps_no_segmentation():
    scene = _scene().with_camera(width=96)
    layers = _layers(scene, flags={"plane": {"cast": False}})
    plan, res, work = _run(layers)
    assert plan.step("segment ball").skipped
    assert work.get("segmentation_pixels", 0) == 0
    _, res_all, work_all = _run(layers, plan="all")
    assert work_all["segmentation_pixels"] > 0
    _same(res, res_all)


def test_caster_with_depth_jumps_is_segmented():
    scene = _scene()
    both = LayerInput("both", render(scene, supersample=1))
    floor = {**BALL_OVER_PLANE, "objects": [], "lights": BALL_OVER_PLANE["lights"]}
    empty = render(load_scene({**floor, "objects": [BALL_OVER_PLANE["objects"][1]]}),
                   supersample=1)  # fmt: skip
    plan, _, work = _run([both, LayerInput("floor", empty, cast=False)])
    assert not plan.step("segment both").skipped
    assert work["segmentation_pixels"] > 0


def test_flags_and_mutual_false():
    layers = _layers(_scene(), flags={"ball": {"receive": False}})
    plan = build_plan(layers)
    assert plan.step("receive ball").skipped
    assert ("plane", "ball") not in plan.shades
    plan = build_plan(_layers(_two_balls()), shadows={"mutual": False})
    assert plan.step("shadow right -> left").skipped
    assert "mutual = false" in plan.step("shadow right -> left").reason
    plan = build_plan(layers, shadows=False)
    assert plan.step("shadows").skipped and not plan.shades


def test_effects_not_asked_for_are_not_run():
    layers = _layers(_scene(lights=[]))
    plan, res, work = _run(layers)
    for name in ("fog", "dof", "glow"):
        assert plan.step(name).skipped and plan.step(name).reason == "not asked for"
    assert work.get("pixels_filtered", 0) == 0
    plan, res_fog, work = _run(layers, effects={"fog": {"density": 0.1}})
    assert not plan.step("fog").skipped and work["pixels_filtered"] == W * H
    assert not np.array_equal(res_fog.image.rgba, res.image.rgba)


def test_effects_that_cannot_change_a_pixel_are_skipped_exactly():
    layers = _layers(_scene(lights=[]))
    effects = {
        "fog": {"density": 0.0},
        "glow": {"intensity": 0.0},
        "dof": {"focal_length": 0.001, "fstop": 16.0, "focus": 9.0},
    }
    plan, res, work = _run(layers, effects=effects)
    assert all(plan.step(n).skipped for n in ("fog", "glow", "dof"))
    assert work.get("pixels_filtered", 0) == 0
    _, res_all, work_all = _run(layers, effects=effects, plan="all")
    assert work_all["pixels_filtered"] > 0
    _same(res, res_all)


def test_every_skip_is_exact_with_effects_and_mutual():
    layers = _layers(_two_balls())
    effects = {
        "fog": {"density": 0.05},
        "dof": {"focal_length": 0.05, "fstop": 1.0, "focus": 9.0},
        "glow": {"layer": "left", "radius_px": 2.0},
    }
    _, res, _ = _run(layers, effects=effects)
    _, res_all, _ = _run(layers, effects=effects, plan="all")
    _same(res, res_all)


def test_plan_lines_give_every_reason():
    plan = build_plan(_layers(_far_scene(), flags={"plane": {"cast": False}}))
    text = str(plan)
    assert text.startswith("plan (auto):")
    for step in plan.steps:
        assert step.reason in text
    assert "skip  shadow ball -> plane" in text


def test_build_plan_rejects_bad_input():
    layers = _layers(_scene(lights=[]))
    with pytest.raises(ValueError, match="unknown effect 'blur'"):
        build_plan(layers, effects={"blur": {}})
    with pytest.raises(ValueError, match="`plan` must be one of"):
        build_plan(layers, plan="some")
    with pytest.raises(ValueError, match="layer names must be unique"):
        build_plan([layers[0], layers[0]])
    small = render(_scene(lights=[]), layers="ball", width=24, supersample=1)
    with pytest.raises(ValueError, match="not the same view|differ"):
        build_plan([layers[0], LayerInput("small", small)])


@pytest.mark.parametrize(
    "shadows", [{"quality": "draft"}, {"quality": "final"}, {"back": "mirror"}]
)
def test_culling_is_exact_under_every_preset(shadows):
    # The bounds hold what each preset builds (downsampled casters reach
    # past their pixels' rectangle), so culling never changes a pixel
    layers = _layers(_two_balls())
    _, res, _ = _run(layers, shadows=shadows)
    _, res_all, _ = _run(layers, plan="all", shadows=shadows)
    _same(res, res_all)


def test_a_dome_is_never_culled():
    # The sky reaches a receiver from every direction above it: no box
    # keeps a caster from hiding part of it (a dome has no position)
    from reshadow.jobs.bounds import can_shadow
    from reshadow.shadows.lights import Light

    floor = np.array([[-1, 0, -1], [1, 0, 1]], float)
    far = np.array([[5, 2, 5], [6, 3, 6]], float)
    assert not can_shadow(far, floor, Light("point", position=(0.0, 10.0, 0.0)))
    assert can_shadow(far, floor, Light("dome", intensity=1.0))
