"""Tests of reshadow.shadows.backends (the three backends) and of the engine's
caster building and receiver sampling that feed them."""

from __future__ import annotations

import numpy as np
import pytest

from reshadow.camera import Camera
from reshadow.image import DepthImage
from reshadow.shadows import antialias, engine, geometry
from reshadow.shadows.backends import METHODS, fraction, get_method
from reshadow.shadows.backends.screenspace import DepthCaster
from reshadow.shadows.geometry import downsample_depth
from reshadow.shadows.lights import Light
from reshadow.shadows.settings import resolve
from reshadow.surface import Mesh, reconstruct

pytest.importorskip("embreex")

#: Least IoU of each backend's shadow with the exact one on the square over
#: a plane at 96x72: the shadow map at the receiver's resolution matches to
#: the pixel; screen-space marching (thin surfaces, bilinear depth) loses a
#: pixel-wide rim.
IOU_MIN = {"shadowmap": 0.97, "screenspace": 0.9}


def plane_depth(cam, y):
    """Planar depth of the world plane at height y seen by `cam` (inf: sky)."""
    o, d = cam.rays()
    w = cam.to_world(o + d) - cam.to_world(o)
    eye = cam.to_world(np.zeros(3))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (y - eye[1]) / w[..., 1]
    t[~(t > 0)] = np.inf
    return t * d[..., 2]


@pytest.fixture
def square_scene():
    """A 1.2-unit square at y = 1 over the plane y = 0, one point light."""
    cam = Camera.look_at((0, 3, 6), (0, 0, 0), fov=50, width=96, height=72)
    zr = plane_depth(cam, 0.0)
    zs = plane_depth(cam, 1.0)
    wp = cam.world_points(zs)
    inside = (np.abs(wp[..., 0]) < 0.6) & (np.abs(wp[..., 2]) < 0.6)
    zc = np.where(inside, zs, np.inf)
    light = Light("point", position=(1.0, 5.0, 1.0)).transformed(cam.world_to_camera)
    return cam, zr, zc, light


def build_caster(method, z, cam, **knobs):
    """The backend's caster object of depth `z` (no segmentation)."""
    s = resolve(method=method, segment=False, **knobs)
    return geometry.build_caster(DepthImage(None, z, cam), s).obj


def layer_fraction(z, cam, caster, lights, **knobs):
    """Blocked fractions (L, M, N) of the receiver depth `z` (ray cast)."""
    s = resolve(samples=1, **knobs)
    c = geometry.Caster("caster", s.method, caster, False)
    return engine.blocked_fractions(DepthImage(None, z, cam), c, lights, s)


def iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


def exact(cam, zr, zc, lights, **kw):
    caster = build_caster("raycast", zc, cam, back="none")
    return METHODS["raycast"].fraction(cam.points(zr), caster, lights, **kw)


def test_registry_names_the_three_backends():
    assert list(METHODS) == ["raycast", "shadowmap", "screenspace"]
    assert {m: METHODS[m].CASTER for m in METHODS} == {
        "raycast": "mesh",
        "shadowmap": "mesh",
        "screenspace": "depth",
    }
    # Every backend knob declared for a method is a keyword of its backend
    import inspect

    from reshadow.shadows.knobs import KNOBS

    for k in KNOBS:
        if k.method is not None:
            params = inspect.signature(METHODS[k.method].fraction).parameters
            assert params[k.name].kind == inspect.Parameter.KEYWORD_ONLY, k.name
    with pytest.raises(ValueError, match="`method` must be one of"):
        get_method("rasterize")


def test_raycast_is_shadow_fraction(square_scene):
    from reshadow.shadows.caster import shadow_fraction

    cam, zr, zc, light = square_scene
    mesh = reconstruct(zc, cam)
    pts = cam.points(zr)
    np.testing.assert_array_equal(
        fraction(pts, mesh, [light]), shadow_fraction(pts, mesh, [light])
    )


@pytest.mark.parametrize("method", ["shadowmap", "screenspace"])
def test_backend_agrees_with_raycast(square_scene, method):
    cam, zr, zc, light = square_scene
    ref = exact(cam, zr, zc, [light]) > 0.5
    assert ref.sum() > 100
    caster = build_caster(method, zc, cam, back="none")
    kw = {"thickness": 0.02} if method == "screenspace" else {}
    got = METHODS[method].fraction(cam.points(zr), caster, [light], **kw) > 0.5
    assert iou(ref, got) >= IOU_MIN[method]


@pytest.mark.parametrize(
    "light",
    [
        Light("directional", direction=(-0.2, -1.0, -0.1)),
        # Over the square's middle, closer than its half-width: the square
        # spans more than FRUSTUM_MAX_DEG from the light (cube map)
        Light("point", position=(0.0, 1.3, 0.0)),
    ],
    ids=["directional", "cube-map"],
)
def test_shadowmap_light_views_agree_with_raycast(square_scene, light):
    cam, zr, zc, _ = square_scene
    lt = light.transformed(cam.world_to_camera)
    ref = exact(cam, zr, zc, [lt]) > 0.5
    mesh = build_caster("shadowmap", zc, cam, back="none")
    got = fraction(cam.points(zr), mesh, [lt], method="shadowmap") > 0.5
    assert ref.sum() > 100
    assert iou(ref, got) >= IOU_MIN["shadowmap"]


def test_shadowmap_area_light_matches_raycast_fractions(square_scene):
    cam, zr, zc, _ = square_scene
    lt = Light("sphere", position=(1.0, 5.0, 1.0), radius=0.6)
    lt = lt.transformed(cam.world_to_camera)
    ref = exact(cam, zr, zc, [lt], samples=16)
    mesh = build_caster("shadowmap", zc, cam, back="none")
    got = fraction(cam.points(zr), mesh, [lt], method="shadowmap", samples=16)
    soft = (ref > 0) & (ref < 1)
    assert soft.sum() > 50  # a penumbra to compare
    # Same light samples: only texel-edge pixels may differ (one sample)
    assert np.nanmean(np.abs(ref - got)) < 0.01


def test_shadowmap_bias_removes_acne_on_a_lone_plane():
    # The plane is its own caster, lit at 60 degrees from its normal: the
    # raw map's texels disagree with the receiver by up to half a texel's
    # slope, so about half of the plane self-shadows without bias
    cam = Camera.look_at((0, 3, 6), (0, 0, 0), fov=50, width=64, height=48)
    z = plane_depth(cam, 0.0)
    mesh = reconstruct(z, cam)
    light = Light("point", position=(8.0, 4.0, 0.0)).transformed(cam.world_to_camera)
    pts = cam.points(z)
    raw = fraction(pts, mesh, [light], method="shadowmap", bias=0.0)
    fixed = fraction(pts, mesh, [light], method="shadowmap")
    valid = np.isfinite(z)
    assert np.mean(raw[valid] > 0) > 0.05
    assert np.nanmax(fixed) == 0.0
    fixed_pcf = fraction(pts, mesh, [light], method="shadowmap", pcf=2)
    assert np.nanmax(fixed_pcf) == 0.0


def test_screenspace_finds_a_contact_shadow():
    # A box standing on the plane: receiver pixels beside its foot, on the
    # side away from the light, are in its shadow
    cam = Camera.look_at((0, 3, 6), (0, 0.5, 0), fov=50, width=96, height=72)
    from reshadow.testing import load_scene
    from reshadow.testing.render import render

    scene = load_scene(
        {
            "camera": dict(
                eye=[0, 3, 6], target=[0, 0.5, 0], fov=50, width=96, height=72
            ),  # fmt: skip
            "lights": [dict(type="point", position=[-4.0, 5.0, 1.0])],
            "objects": [
                dict(name="box", type="box", center=[0, 0.5, 0], size=1.0),
                dict(name="floor", type="plane", point=[0, 0, 0], normal=[0, 1, 0]),
            ],
        }
    )
    box = render(scene, layers=["box"], supersample=1)
    floor = render(scene, layers=["floor"], supersample=1)
    full = render(scene, supersample=1)
    cam = box.camera
    lights = box.camera_lights()
    got = fraction(
        cam.points(floor.z), DepthCaster(box.z, cam), lights, method="screenspace"
    )
    truth = (full.channels["shadow"] > 0.5) & (full.channels["id"] == 2)
    found = (got > 0.5) & truth
    assert truth.sum() > 50
    assert found.sum() >= 0.8 * truth.sum()


def test_screenspace_misses_an_offscreen_caster(square_scene):
    # Documented failure: the caster is out of the frame, so its depth image
    # is empty; the exact backend, given the caster's mesh, shadows the plane
    cam, zr, _, _ = square_scene
    v = np.array([[-3.0, 2.0, 4.0], [3.0, 2.0, 4.0], [3.0, 2.0, 9.0], [-3.0, 2.0, 9.0]])
    mesh = Mesh(cam.to_camera(v), np.array([[0, 1, 2], [0, 2, 3]]))
    uv = cam.project(mesh.vertices)
    assert not ((uv >= 0) & (uv <= 1)).all(-1).any()  # truly off-screen
    light = Light("point", position=(0.0, 3.0, 7.0)).transformed(cam.world_to_camera)
    pts = cam.points(zr)
    exact_f = fraction(pts, mesh, [light], method="raycast")
    empty = DepthCaster(np.full(zr.shape, np.inf), cam)
    ss = fraction(pts, empty, [light], method="screenspace")
    assert np.nanmean(exact_f > 0.5) > 0.2
    assert np.nanmax(ss) == 0.0


def test_nan_points_stay_nan_and_no_lights_give_zeros(square_scene):
    cam, zr, zc, light = square_scene
    zr = zr.copy()
    zr[:10] = np.inf  # sky: no receiver
    pts = cam.points(zr)
    for m in METHODS:
        caster = build_caster(m, zc, cam)
        got = METHODS[m].fraction(pts, caster, [light], per_light=True)
        assert got.shape == (1, *zr.shape) and got.dtype == np.float32
        assert np.array_equal(np.isnan(got[0]), np.isnan(pts).any(-1))
        none = METHODS[m].fraction(pts, caster, [])
        assert np.nanmax(none) == 0.0


@pytest.mark.parametrize(
    ("method", "kw", "match"),
    [
        ("shadowmap", dict(resolution=1), "`resolution` must be"),
        ("shadowmap", dict(bias=-1.0), "`bias` must be"),
        ("shadowmap", dict(pcf=-1), "`pcf` must be"),
        ("shadowmap", dict(samples=0), "`samples` must be"),
        ("screenspace", dict(steps=0), "`steps` must be"),
        ("screenspace", dict(thickness=-1.0), "`thickness` must be"),
        ("screenspace", dict(edge_threshold=-1.0), "`edge_threshold` must be"),
    ],
)
def test_knob_validation(square_scene, method, kw, match):
    cam, zr, zc, light = square_scene
    caster = build_caster(method, zc, cam)
    with pytest.raises(ValueError, match=match):
        METHODS[method].fraction(cam.points(zr), caster, [light], **kw)


def test_points_shape_is_checked(square_scene):
    cam, _, zc, light = square_scene
    for m in ("shadowmap", "screenspace"):
        caster = build_caster(m, zc, cam)
        with pytest.raises(ValueError, match="`points` must be a non-empty array"):
            METHODS[m].fraction(np.zeros((4, 3)), caster, [light])
    with pytest.raises(TypeError, match="`caster` must be a Mesh"):
        METHODS["shadowmap"].fraction(np.zeros((2, 2, 3)), (zc, cam), [light])


@pytest.mark.parametrize("factor", [2, 3, 4])
def test_downsample_keeps_the_projection(factor):
    # The block image's points of a plane lie on the same plane
    cam = Camera.look_at((0, 3, 6), (0, 0, 0), fov=50, width=50, height=38)
    z = plane_depth(cam, 0.0)
    zs, cs, _ = downsample_depth(z, cam, factor)
    assert cs.shape == (-(-38 // factor), -(-50 // factor))
    wp = cs.world_points(zs)
    # Blocks inside the image (those over its edge average the pixels they
    # have, off their centre)
    wp = wp[: 38 // factor, : 50 // factor]
    ok = np.isfinite(wp).all(-1)
    assert ok.sum() > 0.5 * ok.size
    # The harmonic mean of a plane's planar depths is its depth at the block
    # centre: on the plane to the float32 rounding of the stored depth
    # (depths up to ~22 units: 22 * 2**-24 ~ 1.3e-6 per ULP)
    assert np.abs(wp[ok, 1]).max() < 1e-5
    # A block pixel's ray passes through the centre of its original pixels
    ndc_big = cam.pixel_ndc()[:factor, :factor].reshape(-1, 2).mean(0)
    _, d_big = cam.ndc_rays(ndc_big)
    np.testing.assert_allclose(cs.rays()[1][0, 0], d_big, atol=1e-12)


def test_downsample_majority_coverage_and_labels(step_depth):
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=16, height=16)
    z = np.full((16, 16), np.inf, np.float32)
    z[:, :5] = 3.0  # blocks of 2: columns 0-3 full, column block 2 (4, 5) half
    labels = np.where(np.isfinite(z), 7, 0)
    zs, _, ls = downsample_depth(z, cam, 2, labels=labels)
    assert np.isfinite(zs[:, :3]).all() and not np.isfinite(zs[:, 3:]).any()
    assert (ls[:, :3] == 7).all()
    with pytest.raises(ValueError, match="`factor` must be"):
        downsample_depth(z, cam, 0)


def _downsample_numpy(z, f, labels):
    """downsample_depth's rule in numpy: block copies, argmin, masked sums."""
    z = np.where(np.isnan(z), np.inf, z).astype(np.float32)
    h, w = z.shape
    hh, ww = -(-h // f), -(-w // f)
    pad = np.full((hh * f, ww * f), np.inf, np.float32)
    pad[:h, :w] = z
    blocks = pad.reshape(hh, f, ww, f).transpose(0, 2, 1, 3).reshape(hh, ww, f * f)
    fin = np.isfinite(blocks)
    arg = np.argmin(blocks, axis=-1)
    lp = np.zeros((hh * f, ww * f), np.int64)
    lp[:h, :w] = labels
    lb = lp.reshape(hh, f, ww, f).transpose(0, 2, 1, 3).reshape(hh, ww, f * f)
    lab = np.take_along_axis(lb, arg[..., None], -1)[..., 0]
    same = fin & (lb == lab[..., None])
    with np.errstate(invalid="ignore", divide="ignore"):
        inv = np.where(same, 1.0 / np.where(same, blocks, 1.0), 0.0).sum(-1)
        out = (same.sum(-1) / inv).astype(np.float32)
    out[~(2 * fin.sum(-1) >= f * f)] = np.inf
    return out, lab


@pytest.mark.parametrize("factor", [2, 3, 4])
def test_compiled_downsample_matches_numpy(factor):
    # Random depths with holes, NaN, ties and labels, on a size that leaves
    # partial blocks at the right and bottom edges
    rng = np.random.default_rng(factor)
    z = np.round(rng.uniform(1, 5, (37, 53)), 1).astype(np.float32)
    z[rng.random(z.shape) < 0.3] = np.inf
    z[rng.random(z.shape) < 0.05] = np.nan
    labels = rng.integers(0, 3, z.shape)
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=53, height=37)
    want, want_lab = _downsample_numpy(z, factor, labels)
    got, _, lab = downsample_depth(z, cam, factor, labels=labels)
    np.testing.assert_array_equal(lab, want_lab)
    np.testing.assert_array_equal(np.isinf(got), np.isinf(want))
    fin = np.isfinite(want)
    assert fin.sum() > 0.3 * fin.size
    # the same sums in another order: float32 rounding apart (2 ULP)
    ulp = np.abs(got[fin].view(np.int32) - want[fin].view(np.int32))
    assert ulp.max() <= 2
    no_lab, _, none = downsample_depth(z, cam, factor)
    assert none is None
    want0, _ = _downsample_numpy(z, factor, np.zeros(z.shape, np.int64))
    np.testing.assert_array_equal(np.isinf(no_lab), np.isinf(want0))


def _two_spheres_scene(width=80, height=60):
    """A plane receiving the shadows of two balls, point light (the grid)."""
    cam = Camera.look_at((0, 3, 6), (0, 0, 0), fov=50, width=width, height=height)
    zr = plane_depth(cam, 0.0)
    zs = plane_depth(cam, 1.0)
    wp = cam.world_points(zs)
    inside = (np.hypot(wp[..., 0] + 0.8, wp[..., 2]) < 0.8) | (
        np.hypot(wp[..., 0] - 1.0, wp[..., 2] - 0.3) < 0.5
    )
    zc = np.where(inside, zs, np.inf)
    return cam, zr, zc


def _card_and_hole_receiver(hole):
    """The two spheres' caster and light over a receiver with a nearer card
    (depth edges) and a hole of depth `hole`."""
    cam, zr, zc = _two_spheres_scene()
    light = Light("point", position=(1.0, 5.0, 1.0)).transformed(cam.world_to_camera)
    caster = build_caster("raycast", zc, cam, back="none")
    z = zr.copy()
    z[20:30, 30:50] = 0.8 * z[20:30, 30:50]
    z[40:44, 5:15] = hole
    return cam, z, caster, light


@pytest.mark.parametrize("step", [2, 3, 5])
def test_receiver_density_matches_every_pixel(step):
    # Hard shadows: every pixel gets the value of the full ray cast (the
    # sampled and the re-cast ones exactly, the mixed ones because their
    # samples all agree), with a depth edge in the receiver grid too
    cam, z, caster, light = _card_and_hole_receiver(np.inf)
    pts = cam.points(z)
    raycast = METHODS["raycast"]
    full = raycast.fraction(pts, caster, [light], per_light=True)
    sparse = raycast.fraction(
        pts, caster, [light], per_light=True, receiver_density=step
    )
    assert 0.05 < np.nanmean(full) < 0.5
    np.testing.assert_array_equal(sparse, full)


@pytest.mark.parametrize("step", [1, 2, 4])
def test_fraction_of_depth_matches_the_point_grid(step):
    # From the depth image, points and normals are made only where rays
    # start: the same fractions as from the whole grid of points
    cam, z, caster, light = _card_and_hole_receiver(np.nan)
    raycast = METHODS["raycast"]
    want = raycast.fraction(cam.points(z), caster, [light], per_light=True)
    got = raycast.fraction_of_depth(
        z, cam, caster, [light], per_light=True, receiver_density=step
    )
    np.testing.assert_array_equal(got, want)


def test_normals_of_depth_are_the_grid_normals():
    from reshadow.shadows.caster import grid_normals
    from reshadow.surface._kernels import grid_normals_of_depth

    cam, zr, zc = _two_spheres_scene(37, 29)
    z = np.where(np.isfinite(zc), zc, zr)  # depth edges around the balls
    z[3:6, 0:4] = np.inf  # a hole at the image's border
    want = grid_normals(cam.points(z)).reshape(-1, 3)
    rows, cols = (g.ravel() for g in np.indices(z.shape))
    got = np.empty((rows.size, 3))
    grid_normals_of_depth(z, cam.ray_source(), True, rows, cols, got)
    assert np.isfinite(want).all(-1).mean() > 0.8
    np.testing.assert_array_equal(got, want)


def test_receiver_density_casts_fewer_rays_and_interpolates_penumbrae():
    from reshadow._instrument import counting

    cam, zr, zc = _two_spheres_scene(120, 90)
    light = Light("sphere", position=(1.0, 5.0, 1.0), radius=0.6).transformed(
        cam.world_to_camera
    )
    caster = build_caster("raycast", zc, cam, back="none")
    pts = cam.points(zr)
    raycast = METHODS["raycast"]
    with counting() as c:
        full = raycast.fraction(pts, caster, [light], samples=16, receiver_density=1)
    n_full = c["shadow_queries"]
    with counting() as c:
        sparse = raycast.fraction(pts, caster, [light], samples=16, receiver_density=3)
    assert 0 < c["shadow_queries"] < 0.5 * n_full
    # penumbra mixes: within a sample step of the exact fraction
    assert np.abs(sparse - full).max() <= 0.25
    assert np.abs(sparse - full).mean() < 0.01
    # sample pixels are exact
    np.testing.assert_array_equal(sparse[::3, ::3], full[::3, ::3])


def test_receiver_density_checks_its_input(square_scene):
    cam, zr, zc, light = square_scene
    caster = build_caster("raycast", zc, cam, back="none")
    raycast = METHODS["raycast"]
    with pytest.raises(ValueError, match="`receiver_density` must be an integer"):
        raycast.fraction(cam.points(zr), caster, [light], receiver_density=0)
    with pytest.raises(ValueError, match="`normals` must be one of"):
        raycast.fraction(
            cam.points(zr), caster, [light], receiver_density=2, normals="grid"
        )
    with pytest.raises(ValueError, match="needs a non-empty grid"):
        raycast.fraction(
            cam.points(zr).reshape(-1, 3), caster, [light], receiver_density=2
        )


def test_supersampled_receivers_soften_the_edge(square_scene):
    cam, zr, zc, light = square_scene
    caster = build_caster("raycast", zc, cam, back="none")
    one = layer_fraction(zr, cam, caster, [light])[0]
    four = layer_fraction(zr, cam, caster, [light], supersample=2)[0]
    partial = (four > 0) & (four < 1)
    assert partial.sum() > 20  # fractional coverage along the edge
    # Same shadow inside: the 1-ray map agrees with the 4-ray one where the
    # latter is whole
    whole = np.isfinite(four) & ~partial
    assert np.array_equal(one[whole] > 0.5, four[whole] > 0.5)


def test_decimated_caster_keeps_the_shadow(square_scene):
    pytest.importorskip("fast_simplification")
    cam, zr, zc, light = square_scene
    ref = exact(cam, zr, zc, [light]) > 0.5
    dec = build_caster("raycast", zc, cam, back="none", decimate=0.9)
    assert len(dec.mesh.faces) < 0.2 * len(reconstruct(zc, cam).faces)
    got = fraction(cam.points(zr), dec, [light]) > 0.5
    assert iou(ref, got) > 0.9


@pytest.fixture
def pair():
    from reshadow.testing import load_scene
    from reshadow.testing.render import render
    from reshadow.testing.scene import EXAMPLE_SCENES

    scene = load_scene(EXAMPLE_SCENES / "ball_over_plane.toml")
    kw = dict(width=48, height=36, supersample=1)
    return tuple(render(scene, layers=[n], **kw) for n in ("ball", "plane"))


@pytest.mark.parametrize("method", ["shadowmap", "screenspace"])
def test_other_methods_shadow_the_plane(pair, method):
    from reshadow.shadows import reshadow_pair

    a, b = pair
    _, b_ref = reshadow_pair(a, b, filter="none")
    _, b2 = reshadow_pair(a, b, method=method, filter="none")
    ref = b_ref.channels["shadow"] > 0.5
    got = b2.channels["shadow"] > 0.5
    assert ref.sum() > 20
    assert iou(ref, got) > 0.8


def test_jitter_lands_on_the_tangent_plane():
    # Receiver sub-samples on each pixel's tangent plane, checked against
    # the plane itself and a direct numpy evaluation of the same rule
    from reshadow.shadows.caster import grid_normals

    w, h = 320, 240
    cam = Camera.look_at((0, 3, 8), (0, 0, 0), fov=45, width=w, height=h)
    o, d = cam.rays()
    # a tilted plane n0 . p = 5 filling the view, with a hole
    n0 = np.array([0.0, 0.8, 0.6])
    z = o[..., 2] + (5.0 - o @ n0) / (d @ n0) * d[..., 2]
    z[100:120, 150:170] = np.nan
    centre = cam.points(z)
    nrm = grid_normals(centre)
    off = (0.25, -0.25)
    got = antialias.subpixel_points(cam, z, centre, nrm, off)
    # the rule in numpy: the sub-sample ray meets the tangent plane at q,
    # kept within JITTER_MAX_FOOTPRINT of the pixel's own footprint
    oj, dj = cam.rays(offsets=off)
    flat = cam.points(z, offsets=off)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (nrm * (centre - oj)).sum(-1) / (nrm * dj).sum(-1)
        q = oj + t[..., None] * dj
        reach = antialias.JITTER_MAX_FOOTPRINT * np.linalg.norm(flat - centre, axis=-1)
        ok = np.linalg.norm(q - centre, axis=-1) <= reach
    want = np.where(ok[..., None], q, flat)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert np.array_equal(np.isnan(got), np.isnan(want))
    # the jitter moved the points along the plane (but where the normals
    # are undefined, next to the hole)
    good = np.isfinite(got).all(-1)
    on = np.abs(got[good] @ n0 - 5.0) < 1e-6 * np.linalg.norm(got[good], axis=-1)
    assert on.mean() > 0.95
    assert np.abs(got[good] - centre[good]).max() > 1e-3


def test_light_steps_make_area_lights_sparse_by_default():
    from reshadow.shadows.backends.raycast import area_step, light_steps

    point = Light("point", position=(0.0, 5.0, 0.0))
    sphere = Light("sphere", position=(0.0, 5.0, 0.0), radius=0.5)
    hd = (1080, 1920)
    assert light_steps([point, sphere], 16, None, hd) == [1, area_step(hd)]
    assert light_steps([point, sphere], 1, None, hd) == [1, 1]
    assert light_steps([point, sphere], 16, 3, hd) == [3, 3]
    assert area_step((240, 320)) == 2 and area_step(hd) == 4
    assert area_step((4320, 7680)) == 4


def _strip_under_a_light_at_the_eye(width=41, height=33):
    """A plane facing the camera, a strip three pixels wide (columns 9-11)
    before it, and a small sphere light at the eye: the strip's shadow
    falls on columns 9-11, between the samples of a lattice of step 4."""
    cam = Camera.look_at((0, 0, 6), (0, 0, 0), fov=40, width=width, height=height)
    zr = np.full((height, width), 6.0)
    zc = np.full((height, width), np.inf)
    zc[:, 9:12] = 4.0
    light = Light("sphere", position=(0.0, 0.0, 6.0), radius=0.02).transformed(
        cam.world_to_camera
    )
    return cam, zr, build_caster("raycast", zc, cam, back="none"), light


def test_area_lights_guard_sees_a_shadow_between_samples(monkeypatch):
    from reshadow.shadows.backends import raycast

    cam, zr, caster, light = _strip_under_a_light_at_the_eye()
    dense = raycast.fraction_of_depth(
        zr, cam, caster, [light], samples=16, receiver_density=1
    )
    # (the strip's ends, in the first and last rows, hide part of the light)
    assert (dense[1:-1, 10] > 0.9).all() and not dense[:, [8, 12]].any()
    monkeypatch.setattr(raycast, "area_step", lambda shape: 4)
    sparse = raycast.fraction_of_depth(zr, cam, caster, [light], samples=16)
    # The strip's ends, whose centre rays graze its edge, are not guarded
    np.testing.assert_array_equal(sparse[1:-1, 10], dense[1:-1, 10])
    # The case is a hard one: without the guard every sample misses it
    # (a step given, as the draft preset gives it, casts no guard rays)
    blind = raycast.fraction_of_depth(
        zr, cam, caster, [light], samples=16, receiver_density=4
    )
    assert not blind[:, 10].any()


def test_a_point_light_beside_an_area_light_is_cast_at_every_pixel():
    from reshadow.shadows.backends import raycast

    cam, zr, zc = _two_spheres_scene(120, 90)
    w2c = cam.world_to_camera
    point = Light("point", position=(1.0, 5.0, 1.0)).transformed(w2c)
    sphere = Light("sphere", position=(-1.0, 5.0, 1.0), radius=0.6).transformed(w2c)
    caster = build_caster("raycast", zc, cam, back="none")
    both = raycast.fraction_of_depth(
        zr, cam, caster, [point, sphere], samples=16, per_light=True
    )
    alone = [
        raycast.fraction_of_depth(zr, cam, caster, [lt], samples=16, per_light=True)
        for lt in (point, sphere)
    ]
    dense = raycast.fraction_of_depth(
        zr, cam, caster, [point], samples=16, per_light=True, receiver_density=1
    )
    np.testing.assert_array_equal(both[0], dense[0])
    np.testing.assert_array_equal(both[1], alone[1][0])
    assert 0.05 < np.nanmean(both[1]) < 0.5
    # the same from the grid of points
    pts = raycast.fraction(cam.points(zr), caster, [point, sphere], samples=16,
                           per_light=True)  # fmt: skip
    np.testing.assert_array_equal(pts, both)


def test_a_rect_lights_centre_is_its_middle():
    rect = Light("rect", position=(1.0, 2.0, 3.0), u=(2.0, 0.0, 0.0), v=(0.0, 0.0, 4.0))
    np.testing.assert_array_equal(rect.centre, [2.0, 2.0, 5.0])
    sphere = Light("sphere", position=(1.0, 2.0, 3.0), radius=1.0)
    np.testing.assert_array_equal(sphere.centre, [1.0, 2.0, 3.0])


def test_a_grid_without_depth_under_an_area_light_is_all_nan():
    # Regression: the guard cast rays from none of its points and raised
    from reshadow.shadows.backends import raycast

    cam, zr, caster, light = _strip_under_a_light_at_the_eye(8, 6)
    none = np.full((6, 8, 3), np.nan)
    got = raycast.fraction(none, caster, [light], samples=8, per_light=True)
    assert got.shape == (1, 6, 8) and np.isnan(got).all()
    z = np.full((6, 8), np.inf)
    got = raycast.fraction_of_depth(z, cam, caster, [light], samples=8)
    assert np.isnan(got).all()
