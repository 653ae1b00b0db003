"""Tests of reshadow.shadow: shadow rays against a reconstructed caster."""

from __future__ import annotations

import numpy as np
import pytest

from reshadow import _instrument
from reshadow.camera import Camera
from reshadow.lights import Light
from reshadow.shadow import ShadowCaster, grid_normals, shadow_fraction, shadow_map
from reshadow.surface import Mesh, reconstruct

pytest.importorskip("embreex")


def ground(camera, height=0.0):
    """Planar depth of the world plane y = height seen by `camera`."""
    o, d = camera.rays()
    w = camera.to_world(o + d) - camera.to_world(o)
    eye = camera.to_world(np.zeros(3))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (height - eye[1]) / w[..., 1]
    t[~(t > 0)] = np.inf
    return t * d[..., 2]


def square(half=0.5, y=1.0):
    v = np.array(
        [[-half, y, -half], [half, y, -half], [half, y, half], [-half, y, half]]
    )
    return v, np.array([[0, 1, 2], [0, 2, 3]])


@pytest.mark.parametrize("far", [0.0, 1e4, 1e5, 1e6])
def test_lone_plane_never_self_shadowed(far):
    eye = np.array([far, far + 2.0, far + 8.0])
    cam = Camera.look_at(eye, eye + [0, -2.0, -8.0], fov=50, width=48, height=36)
    z = ground(cam, far)
    lights = [
        Light("point", position=(far + 1, far + 3, far - 2)),
        Light("point", position=(far + 30, far + 0.3, far - 5)),  # grazing
        Light("directional", direction=(0.3, -0.05, -0.2)),
    ]
    lights = [l.transformed(cam.world_to_camera) for l in lights]
    f = shadow_fraction(cam.points(z), reconstruct(z, cam), lights, per_light=True)
    assert np.nanmax(f) == 0.0


@pytest.mark.parametrize("far", [0.0, 1e5])
def test_plane_far_in_camera_space(far):
    # A narrow view of a tilted plane 1e5 units away: camera-space |x| ~ 1e5
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=0.005, width=32, height=32)
    d = 10.0 + far
    z = np.full((32, 32), d) + np.linspace(0, 1e-3 * d, 32)[:, None]
    pts = cam.points(z)
    light = Light("point", position=(0.0, 0.0, d / 2))
    assert np.nanmax(shadow_fraction(pts, reconstruct(z, cam), [light])) == 0.0


def test_square_casts_its_shadow(camera, plane_depth):
    v, f = square()
    caster = Mesh(camera.to_camera(v), f)
    light = Light("point", position=(0.0, 4.0, 0.0)).transformed(camera.world_to_camera)
    frac = shadow_fraction(camera.points(plane_depth), caster, [light])
    # Analytic: the square (y = 1) seen from (0, 4, 0) covers |x|, |z| < 2/3 on y = 0
    world = camera.world_points(plane_depth)
    inside = (np.abs(world[..., 0]) < 0.6) & (np.abs(world[..., 2]) < 0.6)
    outside = (np.abs(world[..., 0]) > 0.75) | (np.abs(world[..., 2]) > 0.75)
    assert (frac[inside] == 1).all() and inside.any()
    assert (frac[outside & np.isfinite(plane_depth)] == 0).all()
    assert np.isnan(frac[~np.isfinite(plane_depth)]).all()
    m = shadow_map(camera.points(plane_depth), caster, [light])
    assert np.allclose(m[inside], 0.0)


def test_directional_and_per_light(camera, plane_depth):
    v, f = square()
    caster = ShadowCaster(Mesh(camera.to_camera(v), f))
    lights = [
        Light("directional", direction=(0, -1, 0), intensity=3),
        Light("point", position=(40.0, 1.5, 0.0), intensity=1),
    ]
    lights = [l.transformed(camera.world_to_camera) for l in lights]
    pts = camera.points(plane_depth)
    per = shadow_fraction(pts, caster, lights, per_light=True)
    assert per.shape == (2, *plane_depth.shape)
    world = camera.world_points(plane_depth)
    under = (np.abs(world[..., 0]) < 0.45) & (np.abs(world[..., 2]) < 0.45)
    assert (per[0][under] == 1).all() and (per[1][under] == 0).all()
    total = shadow_fraction(pts, caster, lights)
    assert np.allclose(total[under], 0.75)


def test_area_light_soft(camera, plane_depth):
    v, f = square()
    caster = ShadowCaster(Mesh(camera.to_camera(v), f))
    light = Light("sphere", position=(0.0, 3.0, 0.0), radius=1.0)
    light = light.transformed(camera.world_to_camera)
    pts = camera.points(plane_depth)
    with _instrument.counting() as c:
        frac = shadow_fraction(pts, caster, [light], samples=16)
    assert c["shadow_points"] == np.isfinite(plane_depth).sum()
    vals = frac[np.isfinite(frac)]
    assert ((vals > 0) & (vals < 1)).any() and vals.max() <= 1


def test_edge_cases():
    pts = np.full((2, 2, 3), np.nan)
    pts[0, 0] = (0, 0, 5)
    pts[0, 1] = (0, 3, 5)
    v, f = square(half=5, y=2)
    caster = Mesh(v, f)
    # Light at a receiver point: lit; NaN points stay NaN
    light = Light("point", position=(0.0, 3.0, 5.0))
    out = shadow_fraction(pts, caster, [light], normals=None)
    assert out[0, 0] == 1 and out[0, 1] == 0 and np.isnan(out[1]).all()
    # Light inside the caster's bounding box: finite
    inside = Light("point", position=(0.0, 2.0, 0.0))
    assert np.isfinite(shadow_fraction(pts[:1, :1], caster, [inside])).all()
    # No lights: zeros
    assert shadow_fraction(pts[:1, :1], caster, []).tolist() == [[0.0]]
    assert shadow_fraction(pts, Mesh.empty(), [light])[0, 0] == 0


def test_grid_normals_face_camera(camera, plane_depth):
    n = grid_normals(camera.points(plane_depth))
    ok = np.isfinite(n).all(-1)
    up = n[ok] @ camera.world_to_camera[1, :3]
    assert np.allclose(up, 1.0, atol=1e-6)


def test_validation():
    with pytest.raises(ValueError, match="`points` must be"):
        shadow_fraction(np.zeros((3, 2)), Mesh.empty(), [])
    with pytest.raises(ValueError, match="`samples` must be"):
        shadow_fraction(np.zeros((2, 2, 3)), Mesh.empty(), [], samples=0)
    with pytest.raises(ValueError, match="`engine` must be one of"):
        shadow_fraction(np.zeros((2, 2, 3)), Mesh.empty(), [], engine="x")
