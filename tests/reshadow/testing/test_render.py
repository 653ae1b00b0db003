"""Tests for reshadow.testing.render: the reference renderer's ground truth."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from _tolerances import atol, rtol

from reshadow.shadows.lights import light_shares
from reshadow.testing import load_scene
from reshadow.testing.render import render, render_layers
from reshadow.testing.scene import EXAMPLE_SCENES

F32 = np.float32
BALL = EXAMPLE_SCENES / "ball_over_plane.toml"
CENTRE, RADIUS = np.array([0.0, 1.4, 0.0]), 1.0

SCENE = {
    "ambient": 0.2,
    "camera": {
        "eye": [0, 4, 9],
        "target": [0, 0.6, 0],
        "fov": 45,
        "width": 40,
        "height": 30,
    },
    "lights": [{"type": "point", "position": [2.5, 7, 5], "intensity": 0.8}],
    "objects": [
        {
            "name": "ball",
            "type": "sphere",
            "center": CENTRE.tolist(),
            "radius": RADIUS,
            "color": [0.8, 0.3, 0.2],
        },
        {
            "name": "plane",
            "type": "plane",
            "point": [0, 0, 0],
            "normal": [0, 1, 0],
            "size": [8, 8],
            "color": [0.8, 0.8, 0.8],
        },
    ],
}


def _scene(**top):
    d = copy.deepcopy(SCENE)
    d.update(top)
    return d


def _world(img):
    """World points of a rendered image (NaN where no depth)."""
    with np.errstate(invalid="ignore"):
        return img.camera.world_points(img.z)


# --- geometry --------------------------------------------------------------


@pytest.mark.parametrize("sampling", ["center", "corner"])
@pytest.mark.parametrize("depth", ["planar", "ray"])
def test_world_points_on_analytic_surfaces(sampling, depth):
    img = render(SCENE, supersample=1, sampling=sampling, depth=depth)
    assert (img.camera.sampling, img.camera.depth) == (sampling, depth)
    p = _world(img)
    ids = img.channels["id"]
    ball, plane = p[ids == 1], p[ids == 2]
    assert len(ball) > 50 and len(plane) > 200
    tol = rtol(F32)
    r = np.linalg.norm(ball - CENTRE, axis=-1)
    np.testing.assert_allclose(r, RADIUS, rtol=tol)
    scale = np.linalg.norm(plane, axis=-1)
    assert np.all(np.abs(plane[:, 1]) <= tol * scale)
    # Every pixel with depth is one of the two objects, and none other
    assert np.array_equal(np.isfinite(img.z), ids > 0)


def test_depth_conventions_agree():
    planar = render(SCENE, supersample=1, depth="planar")
    ray = render(SCENE, supersample=1, depth="ray")
    hit = np.isfinite(planar.z)
    assert np.array_equal(hit, np.isfinite(ray.z))
    assert np.all(ray.z[hit] > planar.z[hit])  # the ray is longer off-axis
    a, b = _world(planar)[hit], _world(ray)[hit]
    scale = np.linalg.norm(a, axis=-1, keepdims=True)
    assert np.all(np.abs(a - b) <= rtol(F32) * scale)


def test_mesh_through_embree_matches_analytic():
    pytest.importorskip("embreex")
    box = {
        "name": "box",
        "type": "box",
        "center": [0.3, 1.0, 0.2],
        "size": [1.5, 2.0, 1.0],
        "rotation": [10, 30, 0],
        "color": [0.9, 0.7, 0.2],
    }
    plane = SCENE["objects"][1]
    analytic = load_scene(_scene(objects=[box, plane]))
    mesh = analytic.objects[0].to_trimesh()
    as_mesh = {
        "name": "box",
        "type": "mesh",
        "vertices": mesh.vertices.tolist(),
        "faces": mesh.faces.tolist(),
        "color": box["color"],
    }
    a = render(analytic, supersample=1)
    b = render(_scene(objects=[as_mesh, plane]), supersample=1)
    same = a.channels["id"] == b.channels["id"]
    # Only pixels whose ray grazes a box edge may differ (float32 in Embree)
    assert np.count_nonzero(~same) <= 2
    hit = same & np.isfinite(a.z)
    np.testing.assert_allclose(b.z[hit], a.z[hit], rtol=rtol(F32))
    lit = same & (a.channels["shadow"] == b.channels["shadow"])
    assert np.count_nonzero(lit) >= same.sum() - 4
    np.testing.assert_allclose(b.rgba[lit], a.rgba[lit], atol=1e-5)


def test_mesh_caster_shadows_like_the_sphere():
    pytest.importorskip("embreex")
    scene = load_scene(SCENE)
    sphere = scene.objects[0].to_trimesh(subdivisions=5)
    as_mesh = {
        "name": "ball",
        "type": "mesh",
        "vertices": sphere.vertices.tolist(),
        "faces": sphere.faces.tolist(),
    }
    a = render(scene, supersample=1)
    b = render(_scene(objects=[as_mesh, SCENE["objects"][1]]), supersample=1)
    floor = (a.channels["id"] == 2) & (b.channels["id"] == 2)
    differ = a.channels["shadow"][floor] != b.channels["shadow"][floor]
    assert a.channels["shadow"][floor].max() == 1.0
    assert np.count_nonzero(differ) <= 0.02 * floor.sum()


# --- layers, ids -----------------------------------------------------------


def test_layer_rendering_has_no_shadow_from_other_layers():
    full = render(BALL, width=48, supersample=1)
    plane = render(BALL, layers=["plane"], width=48, supersample=1)
    ball = render(BALL, layers="ball", width=48, supersample=1)
    floor = full.channels["id"] == 2
    assert full.channels["shadow"][floor].max() == 1.0
    assert plane.channels["shadow"].max() == 0.0
    assert set(np.unique(plane.channels["id"])) == {0.0, 2.0}
    assert set(np.unique(ball.channels["id"])) == {0.0, 1.0}
    # Where the ball neither hides nor shadows the plane, the renders agree
    clear = (plane.channels["id"] == 2) & (full.channels["id"] == 2)
    clear &= full.channels["shadow"] == 0
    clear &= full.rgba[..., 3] == 1
    assert clear.sum() > 100
    np.testing.assert_array_equal(plane.rgba[clear], full.rgba[clear])
    np.testing.assert_array_equal(plane.z[clear], full.z[clear])
    # The ball is lit the same alone: the plane casts nothing on it
    np.testing.assert_array_equal(
        ball.rgba, render(BALL, layers=["ball"], width=48, supersample=1).rgba
    )
    on_ball = (ball.channels["id"] == 1) & (full.channels["id"] == 1)
    on_ball &= full.rgba[..., 3] == 1
    np.testing.assert_array_equal(ball.rgba[on_ball], full.rgba[on_ball])


def test_render_layers():
    images = render_layers(BALL, width=32, supersample=1)
    assert list(images) == ["ball", "plane"]
    assert images["plane"].channels["shadow"].max() == 0.0


def test_unknown_layer():
    with pytest.raises(ValueError, match="no layer 'sky'"):
        render(BALL, layers=["sky"], width=16)


def test_ids_majority():
    img = render(SCENE, supersample=3)
    ids = img.channels["id"]
    assert set(np.unique(ids)) == {0.0, 1.0, 2.0}
    assert np.array_equal(ids > 0, img.rgba[..., 3] > 0)


# --- antialiasing, depth rules, alpha --------------------------------------


def test_depth_rules_on_antialiased_edge():
    kw = dict(supersample=4)
    zmin = render(SCENE, depth_rule="min", **kw)
    zmean = render(SCENE, depth_rule="mean", **kw)
    zmax = render(SCENE, depth_rule="max", **kw)
    zs = render(SCENE, depth_rule="sample", **kw)
    a = zmin.rgba[..., 3]
    edge = (a > 0) & (a < 1)
    full = a == 1
    assert edge.sum() > 10
    assert np.all(zmin.z[edge] <= zmean.z[edge])
    assert np.all(zmean.z[edge] <= zmax.z[edge])
    # On the ball's silhouette over the plane, the sub-sample depths differ
    inner = (zmin.channels["id"] == 1) & full
    sil = full & (np.where(full, zmax.z, 0) - np.where(full, zmin.z, 0) > 0.5)
    assert sil.sum() > 5 and inner.sum() > 50
    # The lower-left sub-sample lies between the extremes, or missed
    ok = np.isfinite(zs.z[edge])
    assert np.all(zs.z[edge][ok] >= zmin.z[edge][ok])
    assert np.all(zs.z[edge][ok] <= zmax.z[edge][ok])
    assert not np.all(ok)  # some edge pixels' lower-left sample misses
    # Colour, alpha, shadow and ids do not depend on the depth rule
    for other in (zmean, zmax, zs):
        np.testing.assert_array_equal(other.rgba, zmin.rgba)
        np.testing.assert_array_equal(other.channels["id"], zmin.channels["id"])
    assert np.all(np.isinf(zmin.z[a == 0])) and np.all(np.isinf(zmax.z[a == 0]))


def test_depth_rules_agree_without_supersampling():
    images = [
        render(SCENE, supersample=1, depth_rule=r)
        for r in ("min", "max", "mean", "sample")
    ]
    for img in images[1:]:
        np.testing.assert_array_equal(img.z, images[0].z)


def _edge_scene(width):
    """A flat square covering x < 0 seen head on: its edge is at NDC u = 0.5."""
    return {
        "ambient": 1.0,
        "shading": "flat",
        "camera": {
            "eye": [0, 0, 5],
            "target": [0, 0, 0],
            "fov": 30,
            "width": width,
            "height": 5,
        },
        "objects": [
            {
                "name": "sq",
                "type": "quad",
                "corner": [-10, -10, 0],
                "u": [10, 0, 0],
                "v": [0, 20, 0],
                "color": [0.6, 0.4, 0.2],
            }
        ],
    }


def test_alpha_of_half_covered_pixel():
    # Odd width: u = 0.5 is the middle of column 7, which is half covered
    img = render(_edge_scene(15), supersample=4)
    a = img.rgba[..., 3]
    np.testing.assert_array_equal(a[:, :7], 1.0)
    np.testing.assert_allclose(a[:, 7], 0.5, atol=atol(F32))
    np.testing.assert_array_equal(a[:, 8:], 0.0)
    # Premultiplied colour: half the flat colour in the half-covered column
    colour = np.broadcast_to([0.6, 0.4, 0.2], (5, 3))
    np.testing.assert_allclose(img.rgba[:, 7, :3], 0.5 * colour, rtol=rtol(F32))
    np.testing.assert_allclose(img.rgba[:, 0, :3], colour, rtol=rtol(F32))
    # Even width: the edge falls between two columns, no partial pixel
    a = render(_edge_scene(16), supersample=4).rgba[..., 3]
    assert set(np.unique(a)) == {0.0, 1.0}


def test_alpha_without_supersampling_is_binary():
    a = render(SCENE, supersample=1).rgba[..., 3]
    assert set(np.unique(a)) <= {0.0, 1.0}


# --- shading and shadows -----------------------------------------------------


def test_full_shadow_keeps_ambient_only():
    img = render(SCENE, supersample=1)
    sh, ids = img.channels["shadow"], img.channels["id"]
    umbra = (sh == 1) & (ids == 2) & (img.rgba[..., 3] == 1)
    lit = (sh == 0) & (ids == 2) & (img.rgba[..., 3] == 1)
    assert umbra.sum() > 10 and lit.sum() > 100
    np.testing.assert_allclose(img.rgba[umbra][:, :3], 0.2 * 0.8, rtol=rtol(F32))
    assert np.all(img.rgba[lit][:, :3] > 0.2 * 0.8 + 0.05)
    assert sh.min() >= 0 and sh.max() <= 1
    assert np.all(sh[img.rgba[..., 3] == 0] == 0)


def test_lambert_values():
    # A plane facing a point light straight above: N.L = 1 under the light
    d = _scene(
        objects=[SCENE["objects"][1]],
        lights=[{"type": "point", "position": [0, 5, 0], "intensity": 0.5}],
        camera={
            "eye": [0, 8, 0.001],
            "target": [0, 0, 0],
            "fov": 10,
            "width": 9,
            "height": 9,
        },
    )
    img = render(d, supersample=1)
    centre = img.rgba[4, 4, :3]
    np.testing.assert_allclose(centre, 0.8 * (0.2 + 0.5), rtol=1e-4)
    assert np.all(img.rgba[..., 0] <= centre[0] + 1e-7)
    # A directional light straight down lights every pixel the same
    d["lights"] = [{"type": "directional", "direction": [0, -1, 0], "intensity": 0.5}]
    img = render(d, supersample=1)
    np.testing.assert_allclose(img.rgba[..., :3], 0.8 * 0.7, rtol=rtol(F32))
    # ...and from below, not at all (the lit side faces away from the camera)
    d["lights"] = [{"type": "directional", "direction": [0, 1, 0], "intensity": 0.5}]
    img = render(d, supersample=1)
    np.testing.assert_allclose(img.rgba[..., :3], 0.8 * 0.2, rtol=rtol(F32))
    np.testing.assert_array_equal(img.channels["shadow"], 1.0)


def test_flat_shading_halves_in_shadow():
    # ambient equal to the light's colour * intensity: a shadow halves
    d = _scene(shading="flat", ambient=0.4)
    d["lights"][0]["intensity"] = 0.4
    img = render(d, supersample=1)
    ids, sh = img.channels["id"], img.channels["shadow"]
    floor_lit = (ids == 2) & (sh == 0)
    floor_dark = (ids == 2) & (sh == 1)
    assert floor_lit.sum() > 100 and floor_dark.sum() > 10
    np.testing.assert_allclose(img.rgba[floor_lit][:, :3], 0.8 * 0.8, rtol=rtol(F32))
    np.testing.assert_allclose(img.rgba[floor_dark][:, :3], 0.8 * 0.4, rtol=rtol(F32))
    # The override gives the same image as the scene setting
    d["shading"] = "lambert"
    np.testing.assert_array_equal(
        render(d, supersample=1, shading="flat").rgba, img.rgba
    )


def test_attached_shadow_on_sphere():
    img = render(SCENE, supersample=1, layers=["ball"])
    sh = img.channels["shadow"][img.channels["id"] == 1]
    # The side turned from the light is shadowed by the ball itself
    assert sh.max() == 1.0 and sh.min() == 0.0


def test_soft_shadow_is_fractional():
    d = _scene(
        lights=[
            {"type": "sphere", "position": [2, 6, 3], "radius": 0.8, "intensity": 0.8}
        ]
    )
    soft = render(d, supersample=1, light_samples=24, layers=None)
    hard = render(d, supersample=1, light_samples=1)
    floor = soft.channels["id"] == 2
    s = soft.channels["shadow"][floor]
    assert np.count_nonzero((s > 0) & (s < 1)) > 20
    assert s.max() == 1.0  # an umbra remains under the ball
    h = hard.channels["shadow"][floor]
    assert set(np.unique(h)) <= {0.0, 1.0}
    # Penumbra values are multiples of 1/24
    k = s * 24
    np.testing.assert_allclose(k, np.round(k), atol=1e-4)


def test_two_lights_shadow_shares():
    scene = load_scene(EXAMPLE_SCENES / "two_lights.toml")
    img = render(scene, width=64, supersample=1, layers=None)
    floor = img.channels["id"] == 2
    values = np.unique(img.channels["shadow"][floor])
    shares = light_shares(scene.lights)
    expected = {0.0, shares[0], shares[1], 1.0}
    for v in values:
        assert min(abs(v - e) for e in expected) < 1e-6, v
    for share in shares:
        assert np.any(np.abs(values - share) < 1e-6)


def test_determinism():
    a = render(
        EXAMPLE_SCENES / "soft_light.toml", width=40, supersample=2, light_samples=8
    )
    b = render(
        EXAMPLE_SCENES / "soft_light.toml", width=40, supersample=2, light_samples=8
    )
    np.testing.assert_array_equal(a.rgba, b.rgba)
    np.testing.assert_array_equal(a.z, b.z)
    for k in a.channels:
        np.testing.assert_array_equal(a.channels[k], b.channels[k])


# --- options, frames, output -------------------------------------------------


def test_size_overrides():
    img = render(BALL, width=64, supersample=1)
    assert img.shape == (48, 64)
    assert img.camera.shape == (48, 64)
    assert render(BALL, width=20, height=10, supersample=1).shape == (10, 20)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"supersample": 0}, "`supersample`"),
        ({"depth_rule": "median"}, "`depth_rule` must be one of"),
        ({"sampling": "edge"}, "`sampling` must be one of"),
        ({"depth": "z"}, "`depth` must be one of"),
        ({"shading": "phong"}, "`shading` must be one of"),
        ({"light_samples": 0}, "`light_samples` must be an integer >= 1"),
        ({"frame": 1.5}, "`frame` must be an integer"),
    ],
)
def test_bad_options(kw, match):
    with pytest.raises(ValueError, match=match):
        render(SCENE, **kw)


def test_animation_frames_render():
    scene = EXAMPLE_SCENES / "rotating_square.toml"
    f0 = render(scene, width=48, supersample=1, frame=0)
    f3 = render(scene, width=48, supersample=1, frame=3)
    f24 = render(scene, width=48, supersample=1, frame=24)
    assert not np.array_equal(f0.channels["id"], f3.channels["id"])
    same = f0.channels["id"] == f24.channels["id"]
    assert np.count_nonzero(~same) <= 2  # a full turn, up to rounding at edges
    at = render(load_scene(scene).at_frame(3), width=48, supersample=1)
    np.testing.assert_array_equal(at.rgba, f3.rgba)


def test_output_is_a_contract_image(tmp_path):
    from reshadow.io import read_depth_image, write_depth_image

    img = render(BALL, width=32, supersample=2)
    assert img.rgba.dtype == np.float32 and img.z.dtype == np.float32
    assert img.rgba.shape == (24, 32, 4) and img.z.shape == (24, 32)
    assert set(img.channels) == {"shadow", "id"}
    scene = load_scene(BALL)
    assert img.lights == scene.lights  # world space, as in the scene file
    assert np.all(img.rgba[..., :3] <= img.rgba[..., 3:4] + 1e-6)  # premultiplied
    path = tmp_path / "ball.exr"
    write_depth_image(img, path)
    back = read_depth_image(path)
    assert back.camera.view_differences(img.camera) == []
    assert back.lights == img.lights
    np.testing.assert_array_equal(back.z, img.z)
    np.testing.assert_array_equal(back.channels["shadow"], img.channels["shadow"])


@pytest.mark.parametrize(
    "path", sorted(EXAMPLE_SCENES.glob("*.toml")), ids=lambda p: p.stem
)
def test_examples_render(path):
    img = render(path, width=32, supersample=1, light_samples=4)
    scene = load_scene(path)
    ids = set(np.unique(img.channels["id"]).astype(int))
    # Every object is seen somewhere, and there is background
    assert ids == set(range(len(scene.objects) + 1)), ids
    assert np.all(np.isfinite(img.rgba))


@pytest.mark.parametrize(
    "corner, u, v, finite",
    [
        ([-10, -10, 0], [10, 0, 0], [0, 20, 0], True),  # left half: covered
        ([0, -10, 0], [10, 0, 0], [0, 20, 0], False),  # right half: missed
        ([-10, -10, 0], [20, 0, 0], [0, 10, 0], True),  # lower half: covered
        ([-10, 0, 0], [20, 0, 0], [0, 10, 0], False),  # upper half: missed
    ],
)
def test_sample_rule_takes_the_lower_left_subsample(corner, u, v, finite):
    d = _edge_scene(15)
    d["camera"]["height"] = 15
    d["objects"][0].update(corner=corner, u=u, v=v)
    img = render(d, supersample=4, depth_rule="sample")
    assert img.rgba[7, 7, 3] == pytest.approx(0.5)
    assert np.isfinite(img.z[7, 7]) == finite
    zmin = render(d, supersample=4, depth_rule="min").z[7, 7]
    assert np.isfinite(zmin)
