"""Tests of reshadow.shadows.caster: shadow rays against a reconstructed caster."""

from __future__ import annotations

import numpy as np
import pytest

from reshadow import _instrument
from reshadow.camera import Camera
from reshadow.shadows.caster import (
    ShadowCaster,
    grid_normals,
    shadow_fraction,
    shadow_map,
)
from reshadow.shadows.lights import Light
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


# --- awkward lights (thesis: results must stay finite and documented) -----------


def ball_depth(camera, centre=(0.0, 1.0, 0.0), radius=0.6):
    """Planar depth of a world-space ball seen by `camera` (inf: missed)."""
    o, d = camera.rays()
    eye = camera.to_world(np.zeros(3))
    w = camera.to_world(o + d) - eye
    oc = eye - np.asarray(centre)
    b = w @ oc
    disc = b * b - (oc @ oc - radius**2)
    with np.errstate(invalid="ignore"):
        t = -b - np.sqrt(disc)
    return np.where(disc > 0, t * d[..., 2], np.inf)


def test_light_inside_closed_caster_shadows_everything(camera, plane_depth):
    # Documented in reshadow_pair: a light enclosed by a closed (mirrored)
    # caster is blocked from every receiver point; inside the caster's
    # bounding box but outside the ball it lights most of the plane
    ball = reconstruct(ball_depth(camera), camera, back="mirror")
    pts = camera.points(plane_depth)
    inside = Light("point", position=(0.0, 1.0, 0.0)).transformed(
        camera.world_to_camera
    )
    f = shadow_fraction(pts, ball, [inside])
    ok = np.isfinite(plane_depth)
    assert np.isfinite(f[ok]).all() and (f[ok] == 1).all()
    lo, hi = ball.bounds
    corner = lo + 0.02 * (hi - lo)  # in the box, outside the ball
    f = shadow_fraction(pts, ball, [Light("point", position=tuple(corner))])
    assert np.isfinite(f[ok]).all() and 0 < f[ok].mean() < 0.5


def test_light_exactly_at_a_vertex(camera, plane_depth):
    # A light at a caster vertex lights what it would light from just off
    # the caster on its own side (shadow rays stop short of the light). At
    # the lowest vertex of a closed ball, facing the plane: every plane point
    # is lit; at the top vertex, every ray must first pass through the ball
    ball = reconstruct(ball_depth(camera), camera, back="mirror")
    wy = camera.to_world(ball.vertices)[:, 1]
    pts = camera.points(plane_depth)
    ok = np.isfinite(plane_depth)
    world = camera.world_points(plane_depth)
    near = ok & (np.hypot(world[..., 0], world[..., 2]) < 3.0)
    bottom = Light("point", position=tuple(ball.vertices[np.argmin(wy)]))
    top = Light("point", position=tuple(ball.vertices[np.argmax(wy)]))
    f = shadow_fraction(pts, ball, [bottom, top], per_light=True)
    assert np.isfinite(f[:, ok]).all()
    assert (f[0][ok] == 0).all()
    assert near.sum() > 50 and (f[1][near] == 1).all()
    # At a vertex of a flat caster, in its plane: no ray crosses it
    v, fc = square()
    sq = Mesh(camera.to_camera(v), fc)
    at = Light("point", position=tuple(sq.vertices[0]))
    assert np.nanmax(shadow_fraction(pts, sq, [at])) == 0


def test_light_behind_the_camera():
    # Square (z = 5) in front of a wall (z = 10), light on the axis behind the
    # eye (z = -2): the shadow is the square scaled by 12/7 about the axis
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=60, width=48, height=48)
    z = np.full((48, 48), 10.0)
    pts = cam.points(z)
    half = 0.6
    v = np.array(
        [[-half, -half, 5], [half, -half, 5], [half, half, 5], [-half, half, 5]]
    )
    sq = Mesh(v, [[0, 1, 2], [0, 2, 3]])
    light = Light("point", position=(0.0, 0.0, -2.0))
    f = shadow_fraction(pts, sq, [light])
    assert np.isfinite(f).all()
    s = half * 12 / 7
    ax, ay = np.abs(pts[..., 0]), np.abs(pts[..., 1])
    assert (f[(ax < s - 0.05) & (ay < s - 0.05)] == 1).all()
    assert (f[(ax > s + 0.05) | (ay > s + 0.05)] == 0).all()
    # A directional light from behind the camera: the square's own outline
    d = Light("directional", direction=(0.0, 0.0, 1.0))
    f = shadow_fraction(pts, sq, [d])
    assert (f[(ax < half - 0.05) & (ay < half - 0.05)] == 1).all()
    assert (f[(ax > half + 0.05) | (ay > half + 0.05)] == 0).all()


def test_directional_light_parallel_to_the_receiver(camera, plane_depth):
    # Light travelling along the ground plane: the plane never shadows
    # itself, and a wall standing on it casts an endless strip
    graze = Light("directional", direction=(1.0, 0.0, 0.0)).transformed(
        camera.world_to_camera
    )
    pts = camera.points(plane_depth)
    ok = np.isfinite(plane_depth)
    own = shadow_fraction(pts, reconstruct(plane_depth, camera), [graze])
    assert np.isfinite(own[ok]).all() and np.nanmax(own) == 0
    wall = np.array([[0, 0, -0.5], [0, 0, 0.5], [0, 1, 0.5], [0, 1, -0.5]], float)
    wall = Mesh(camera.to_camera(wall), [[0, 1, 2], [0, 2, 3]])
    f = shadow_fraction(pts, wall, [graze])
    world = camera.world_points(plane_depth)
    behind = ok & (world[..., 0] > 0.1) & (np.abs(world[..., 2]) < 0.45)
    beside = ok & (np.abs(world[..., 2]) > 0.55)
    assert behind.any() and (f[behind] == 1).all()
    assert (f[beside] == 0).all() and (f[ok & (world[..., 0] < -0.1)] == 0).all()


def test_eight_lights_at_once(camera, plane_depth):
    v, fc = square()
    caster = ShadowCaster(Mesh(camera.to_camera(v), fc))
    rng = np.random.RandomState(8)
    world = [
        Light("point", position=(x, y, z), intensity=float(i + 1))
        for i, (x, y, z) in enumerate(
            np.c_[rng.uniform(-3, 3, 8), rng.uniform(3, 6, 8), rng.uniform(-3, 3, 8)]
        )
    ]
    lights = [lt.transformed(camera.world_to_camera) for lt in world]
    pts = camera.points(plane_depth)
    per = shadow_fraction(pts, caster, lights, per_light=True)
    assert per.shape == (8, *plane_depth.shape)
    ok = np.isfinite(plane_depth)
    for k, lt in enumerate(lights):
        np.testing.assert_array_equal(per[k], shadow_fraction(pts, caster, [lt]))
        assert per[k][ok].max() == 1  # each light has its own shadow
    total = shadow_fraction(pts, caster, lights)
    w = np.arange(1, 9) / 36.0
    np.testing.assert_allclose(total[ok], np.tensordot(w, per, 1)[ok], atol=1e-6)
    assert np.isfinite(total[ok]).all() and total[ok].max() <= 1


@pytest.mark.parametrize("holes", [False, True])
@pytest.mark.parametrize(
    "light",
    [Light("point", position=(0.5, 0.0, 0.0)),
     Light("sphere", position=(0.5, 0.0, 0.0), radius=0.3)],
    ids=["point", "sphere"],
)  # fmt: skip
def test_receivers_cast_in_slices_match_the_indexed_path(holes, light):
    # A receiver without holes is cast in slices, one with holes through the
    # points with depth read by index (an area light's weights through
    # gathered copies): the same fractions, NaN exactly where a coordinate
    # is not finite (one more point without depth forces the indexed path)
    h, w = 260, 260
    yy, xx = np.mgrid[0:h, 0:w]
    pts = np.stack([(xx - w / 2) / 40.0, (yy - h / 2) / 40.0, np.full((h, w), 6.0)], -1)
    if holes:
        pts[10:20, 30:40] = np.nan
        pts[50, :, 1] = np.inf
    square = Mesh(
        np.array([[-1, -1, 4], [1, -1, 4], [1, 1, 4], [-1, 1, 4]], float),
        np.array([[0, 1, 2], [0, 2, 3]], np.int32),
    )
    nrm = np.broadcast_to([0.0, 0.0, -1.0], pts.shape)
    off = np.full((h, w), 1e-3)
    for normals, offset in ((None, None), (nrm, off)):
        got = shadow_fraction(pts, square, [light], samples=8, normals=normals,
                              offset=offset)  # fmt: skip
        extra = np.concatenate([pts.reshape(-1, 3), [[np.nan, 0.0, 6.0]]])
        gathered = shadow_fraction(
            extra, square, [light], samples=8,
            normals=None if normals is None else np.concatenate(
                [nrm.reshape(-1, 3), [[0.0, 0.0, -1.0]]]),
            offset=None if offset is None else np.append(off.ravel(), 1e-3),
        )  # fmt: skip
        np.testing.assert_array_equal(got.ravel(), gathered[:-1])
        assert np.isnan(gathered[-1])
        assert np.isnan(got).sum() == (10 * 10 + w if holes else 0)
        assert 0.1 < np.nanmean(got) < 0.9


def test_shadow_rays_by_index_are_those_of_the_gathered_points():
    from reshadow.surface._kernels import shadow_rays

    rng = np.random.default_rng(4)
    p = rng.normal(size=(500, 3))
    nrm = rng.normal(size=(500, 3))
    off = rng.uniform(0, 1e-2, 500)
    at = rng.integers(0, 500, 200)
    args = (np.zeros(3), np.array([1.0, 5.0, 2.0]), np.full(3, np.nan))
    out = [tuple(np.empty(s, np.float32) for s in ((200, 3), (200, 3), (200,)))
           for _ in range(2)]  # fmt: skip
    shadow_rays(p, *args, nrm, off, 1e-4, 1e-6, 0.01, *out[0], idx=at)
    shadow_rays(p[at], *args, nrm[at], off[at], 1e-4, 1e-6, 0.01, *out[1])
    for a, b in zip(*out, strict=True):
        np.testing.assert_array_equal(a, b)
    # No index: no ray (not every point), the outputs left as they are
    o, d, t = (np.full(s, 7.0, np.float32) for s in ((200, 3), (200, 3), (200,)))
    shadow_rays(p, *args, nrm, off, 1e-4, 1e-6, 0.01, o[:0], d[:0], t[:0],
                idx=np.zeros(0, np.int64))  # fmt: skip
    with pytest.raises(IndexError, match="idx"):
        shadow_rays(p, *args, nrm, off, 1e-4, 1e-6, 0.01, *out[0],
                    idx=np.array([0, 500] + [1] * 198))  # fmt: skip


# --- area lights: each sample counts by its irradiance ------------------------

#: A jittered grid of 16 x 16 samples against the exact integral of a light's
#: irradiance over half of it: one sample per cell, each cell's weight off by
#: its within-cell variation (measured 1.3e-3 on the scene below)
AREA_SAMPLING_ATOL = 1e-2


def _corner_form_factor(x, y):
    """Form factor from a point to a parallel rectangle x by y (in units of
    the distance) with a corner straight above it (Howell's catalogue, B-3)."""
    a, b = np.hypot(1.0, x), np.hypot(1.0, y)
    return (x / a * np.arctan(y / a) + y / b * np.arctan(x / b)) / (2 * np.pi)


def test_area_light_blocked_fraction_is_its_blocked_irradiance():
    # A 2 x 2 rect light 1 above the ground, emitting down; the receiver at
    # (1, 0, 0), under its edge, faces up. A half-plane at height 0.5 hides
    # exactly the light's half x > 0 from it (the ray to (x, 1, z) crosses
    # the half-plane's height at (1 + x) / 2): that half gives the receiver
    # F(1, 1) / F(2, 1) of the light, not the half of the samples
    light = Light("rect", position=(-1.0, 1.0, -1.0), u=(0.0, 0.0, 2.0),
                  v=(2.0, 0.0, 0.0), intensity=4.0)  # fmt: skip
    v = np.array([[0.5, 0.5, -9.0], [9.0, 0.5, -9.0], [9.0, 0.5, 9.0],
                  [0.5, 0.5, 9.0]])  # fmt: skip
    half = Mesh(v, np.array([[0, 1, 2], [0, 2, 3]]))
    p = np.array([[[1.0, 0.0, 0.0]]])
    up = np.array([[[0.0, 1.0, 0.0]]])
    got = shadow_fraction(p, half, [light], samples=256, normals=up)[0, 0]
    exact = _corner_form_factor(1.0, 1.0) / _corner_form_factor(2.0, 1.0)
    assert abs(exact - 0.5) > 0.1  # the plain mean of the samples is wrong
    assert got == pytest.approx(exact, abs=AREA_SAMPLING_ATOL)


def test_area_light_behind_the_surface_takes_the_plain_mean():
    # No sample lights the point (the light is under the surface): no
    # weights to weigh by, the samples' plain mean, finite
    light = Light("sphere", position=(0.0, -2.0, 0.0), radius=0.5)
    v, f = square(half=5.0, y=-1.0)
    p = np.array([[[0.0, 0.0, 0.0]]])
    up = np.array([[[0.0, 1.0, 0.0]]])
    got = shadow_fraction(p, Mesh(v, f), [light], samples=16, normals=up)
    assert got[0, 0] == 1.0


# ---------------------------------------------------------------------------
# deferred casters: the mesh is built when a ray may meet it


def _ball_over_ground(w=48, h=36):
    cam = Camera.look_at((0, 3, 9), (0, 1, 0), fov=45, width=w, height=h)
    o, d = cam.rays()
    wd = cam.to_world(o + d) - cam.to_world(o)
    eye = cam.to_world(np.zeros(3))
    # A unit sphere at (0, 2.5, 0), its bottom 1.5 over the ground: the
    # nearer root along each pixel ray
    c = np.array([0.0, 2.5, 0.0])
    b = ((eye - c) * wd).sum(-1)
    q = b * b - (wd * wd).sum(-1) * (((eye - c) ** 2).sum() - 1.0)
    with np.errstate(invalid="ignore"):
        t = (-b - np.sqrt(q)) / (wd * wd).sum(-1)
    ball = np.where(q > 0, t * d[..., 2], np.inf)
    return cam, ball, ground(cam)


def _deferred(z, cam, back="auto"):
    from reshadow.shadows.geometry import _proxy

    proxy, _ = _proxy(z, cam, None, None, back)
    return ShadowCaster(lambda: reconstruct(z, cam, back=back), camera=cam, proxy=proxy)


@pytest.mark.parametrize("which", ["ball", "ground"])
def test_a_deferred_caster_answers_every_ray_as_its_built_scene(which):
    cam, ball, floor = _ball_over_ground()
    z = ball if which == "ball" else floor
    caster = _deferred(z, cam)
    rng = np.random.default_rng(3)
    pts = cam.points(np.where(np.isfinite(ball), ball, floor))
    pts = pts[np.isfinite(pts).all(-1)]
    o = pts[rng.integers(0, len(pts), 5000)] + rng.normal(0, 0.02, (5000, 3))
    d = rng.normal(size=(5000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t = rng.uniform(0.1, 10.0, 5000)
    first = caster.occluded(o, d, t)  # through the proxy, then built
    assert caster.backend == "heightfield"
    full = caster._scene.occluded(o - caster.origin, d, t)
    np.testing.assert_array_equal(first, full)
    assert full.any() and not full.all()


def test_a_caster_no_ray_reaches_is_never_built():
    # Shadow rays from the ball up to a light above it pass nowhere near the
    # ground under it: the ground's surface is never reconstructed (a ball
    # resting on it would have rays start within the proxy's few pixels of
    # the ground, which then may hit: the proxy is conservative)
    cam, ball, floor = _ball_over_ground()
    caster = _deferred(floor, cam)
    up = (np.array([0.0, 8.0, 0.0, 1.0]) @ cam.world_to_camera)[:3]
    light = Light("point", position=tuple(float(x) for x in up))
    with _instrument.counting() as work:
        frac = shadow_fraction(cam.points(ball), caster, [light])
    assert work.get("deferred_caster_rays", 0) > 0
    assert work.get("deferred_caster_builds", 0) == 0
    assert np.nanmax(frac) == 0.0
    # The ball itself does shadow the ground: built on the first batch
    ballc = _deferred(ball, cam)
    with _instrument.counting() as work:
        frac = shadow_fraction(cam.points(floor), ballc, [light])
    assert work["deferred_caster_builds"] == 1 and np.nanmax(frac) == 1.0


def test_a_built_deferred_caster_keeps_no_mesh_beside_its_scene():
    # The heightfield scene holds the vertices: the mesh's float64 copy is
    # not kept, and `mesh` makes the same surface again
    import gc
    import weakref

    cam, ball, _ = _ball_over_ground()
    made = []

    def make():
        made.append(reconstruct(ball, cam, back="auto"))
        return made[-1]

    from reshadow.shadows.geometry import _proxy

    caster = ShadowCaster(
        make, camera=cam, proxy=_proxy(ball, cam, None, None, "auto")[0]
    )
    assert not caster.is_empty
    caster._realize()
    assert caster.backend == "heightfield"
    first = weakref.ref(made.pop().vertices)
    gc.collect()
    assert first() is None  # nothing holds the built mesh's vertices
    again = caster.mesh
    want = reconstruct(ball, cam, back="auto")
    np.testing.assert_array_equal(again.vertices, want.vertices)
    np.testing.assert_array_equal(again.faces, want.faces)
    assert not caster.is_empty and caster.bounds is not None


def test_a_deferred_caster_needs_its_proxy():
    cam, ball, _ = _ball_over_ground()
    with pytest.raises(TypeError, match="proxy"):
        ShadowCaster(lambda: reconstruct(ball, cam), camera=cam)


def test_a_deferred_caster_with_no_surface_hides_no_sky():
    # Isolated pixels: every triangle degenerate, so the built mesh is empty
    # though the proxy is not; a dome's occlusion asks for the caster's box
    from reshadow.shadows.dome import dome_occlusion

    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=50, width=32, height=32)
    z = np.full((32, 32), np.inf)
    z[::2, ::2] = 5.0
    assert reconstruct(z, cam).is_empty
    caster = _deferred(z, cam, back="none")
    p = np.array([[[0.0, 0.0, 4.0]]])
    n = np.array([[[0.0, 0.0, -1.0]]])
    blocked, seen = dome_occlusion(p, n, caster, None, samples=4)
    assert blocked[0, 0] == 0.0 and seen[0, 0] == 1.0
    assert caster.is_empty and caster.bounds is None


def test_a_deferred_build_that_fails_fails_at_every_query():
    # The first ray that may meet the caster builds it; a build that raises
    # raises again at the next query, never leaving a caster read as empty
    from reshadow.shadows.geometry import _proxy

    cam, ball, floor = _ball_over_ground()
    calls = []

    def make():
        calls.append(1)
        raise RuntimeError("segmentation failed")

    caster = ShadowCaster(
        make, camera=cam, proxy=_proxy(ball, cam, None, None, "auto")[0]
    )
    # From in front of the ball's surface into it (the eye is the origin)
    p = cam.points(ball)
    p = p[np.isfinite(p).all(-1)][:500]
    for _ in range(2):
        with pytest.raises(RuntimeError, match="segmentation failed"):
            caster.occluded(0.9 * p, p, np.ones(len(p)))
    assert len(calls) == 2 and not caster.is_empty


def test_a_deferred_caster_asked_by_threads_at_once_is_built_once():
    # The two receivers of a pair query one caster from two threads: the
    # first builds it, the others wait and read the same scene
    import threading

    cam, ball, floor = _ball_over_ground()
    caster = _deferred(ball, cam)
    rng = np.random.default_rng(5)
    p = cam.points(floor)
    p = p[np.isfinite(p).all(-1)][::7]
    d = rng.normal(size=p.shape) + [0.0, 3.0, 0.0]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    go = threading.Barrier(4)
    got = [None] * 4

    def ask(i):
        go.wait(timeout=30)
        got[i] = caster.occluded(p, d, np.full(len(p), 20.0))

    with _instrument.counting() as work:
        runs = [threading.Thread(target=ask, args=(i,)) for i in range(4)]
        for r in runs:
            r.start()
        for r in runs:
            r.join()
    assert work["deferred_caster_builds"] == 1
    want = _deferred(ball, cam).occluded(p, d, np.full(len(p), 20.0))
    assert want.any() and not want.all()
    for g in got:
        np.testing.assert_array_equal(g, want)


@pytest.mark.parametrize("every", [50, 4, 2])
def test_depth_normals_at_some_pixels_are_the_grid_normals(every):
    # Few normals make their neighbours' rays as they read them; many make
    # every pixel's point once and hand the grid back: the same normals
    import reshadow.camera as camera_mod
    from reshadow.shadows.caster import depth_normals_at, grid_normals

    w, h = 300, 230
    assert w * h >= camera_mod.COMPILED_RAYS_MIN
    cam = Camera.look_at((1, 2, 5), (0, 0, 0), fov=50, width=w, height=h)
    rng = np.random.default_rng(2)
    yy, xx = np.mgrid[0:h, 0:w]
    z = 4.0 + 0.01 * xx + 0.3 * np.sin(yy / 9.0)
    z[rng.random(z.shape) < 0.05] = np.inf
    z[:40, :40] = 2.0  # a depth edge
    rows, cols = (g.ravel() for g in np.indices(z.shape))
    rows, cols = rows[::every], cols[::every]
    camera_mod._SHARED_RAYS.clear()
    got, grid = depth_normals_at(z, cam, rows, cols)
    assert (grid is None) == (3 * rows.size < z.size)
    want = grid_normals(cam.points(z))[rows, cols]
    np.testing.assert_array_equal(got, want)
    assert np.isfinite(want).all(-1).mean() > 0.8
    if grid is not None:
        np.testing.assert_array_equal(grid, cam.points(z))
        again, kept = depth_normals_at(z, cam, rows[:5], cols[:5], points=grid)
        assert kept is grid
        np.testing.assert_array_equal(again, want[:5])
    # Each pixel's own point in the same pass: points_at's, bit for bit,
    # pixels without depth included; the same normals
    from reshadow._camera_kernels import points_at

    camera_mod._SHARED_RAYS.clear()
    own = np.empty((rows.size, 3))
    both, _ = depth_normals_at(z, cam, rows, cols, own=own)
    np.testing.assert_array_equal(both, want)
    alone = np.empty((rows.size, 3))
    points_at(z, cam.ray_source(), cam.depth == "planar", rows, cols, alone)
    np.testing.assert_array_equal(own, alone)
    assert not np.isfinite(own).all()
