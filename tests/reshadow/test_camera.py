"""Camera geometry: rays, points for both depth modes and samplings, same view."""

import math

import numpy as np
import pytest
from _tolerances import rtol

from reshadow.camera import (
    Camera,
    ViewMismatchError,
    require_same_view,
    subsample_offsets,
)


def _sphere_hit(o, d, c, r):
    oc = o - c
    b = np.sum(oc * d, -1)
    disc = b * b - (np.sum(oc * oc, -1) - r * r)
    t = -b - np.sqrt(np.where(disc >= 0, disc, np.nan))
    return np.where(disc >= 0, t, np.inf)


@pytest.mark.parametrize("sampling", ["center", "corner"])
@pytest.mark.parametrize("depth", ["planar", "ray"])
def test_points_round_trip_on_sphere(sampling, depth):
    cam = Camera.look_at(
        (1.0, 2.0, 9.0),
        (0, 0, 0),
        fov=35,
        width=40,
        height=30,
        sampling=sampling,
        depth=depth,
    )
    o, d = cam.rays()
    centre_w = np.array([0.3, -0.2, 0.5])
    centre = cam.to_camera(centre_w)
    t = _sphere_hit(o, d, centre, 1.5)
    hit = np.isfinite(t)
    assert hit.sum() > 100
    p = o + np.where(hit, t, 0)[..., None] * d
    z = np.where(hit, cam.depth_of(p), np.inf)
    back = cam.world_points(z)
    dist = np.linalg.norm(back[hit] - centre_w, axis=-1)
    np.testing.assert_allclose(dist, 1.5, rtol=rtol(np.float32))
    assert np.isnan(back[~hit]).all()
    # Every point projects back onto its own pixel's sample position
    ndc = cam.project(cam.points(z))[hit]
    np.testing.assert_allclose(ndc, cam.pixel_ndc()[hit], atol=1e-9)


def test_pixel_ndc_follows_sampling():
    c = Camera.look_at((0, 0, 5), (0, 0, 0), width=4, height=2)
    k = Camera.look_at((0, 0, 5), (0, 0, 0), width=4, height=2, sampling="corner")
    np.testing.assert_allclose(c.pixel_ndc()[0, 0], [0.125, 0.25])
    np.testing.assert_allclose(k.pixel_ndc()[1, 3], [0.75, 0.5])


def test_planar_depth_is_camera_z(camera, plane_depth):
    pts = camera.points(plane_depth)
    ok = np.isfinite(plane_depth)
    np.testing.assert_allclose(pts[ok][:, 2], plane_depth[ok], rtol=1e-6)
    world = camera.to_world(pts[ok])
    np.testing.assert_allclose(world[:, 1], 0.0, atol=1e-5)


def test_field_of_view_and_principal_point():
    cam = Camera.look_at((0, 0, 5), (0, 0, 0), fov=60, width=64, height=32)
    h, v = cam.field_of_view()
    assert h == pytest.approx(60)
    assert v == pytest.approx(
        math.degrees(2 * math.atan(math.tan(math.radians(30)) / 2))
    )
    assert cam.principal_point() == pytest.approx((0.5, 0.5))


def test_same_view_up_to_common_factor_and_world_frame():
    cam = Camera.look_at((0, 1, 6), (0, 0, 0), fov=40, width=16, height=12)
    scaled = Camera(cam.world_to_camera, cam.world_to_ndc * -3.5, 16, 12)
    assert cam.view_differences(scaled) == []
    # Another world frame, same projection from camera space
    shift = np.eye(4)
    shift[3, :3] = (10, -4, 2)
    moved = Camera(
        np.linalg.inv(shift) @ cam.world_to_camera,
        np.linalg.inv(shift) @ cam.world_to_ndc,
        16,
        12,
    )
    require_same_view(cam, moved)


def test_view_mismatch_says_what_differs():
    a = Camera.look_at((0, 1, 6), (0, 0, 0), fov=40, width=16, height=12)
    b = Camera.look_at((0, 1, 6), (0, 0, 0), fov=45, width=16, height=12)
    with pytest.raises(ViewMismatchError, match="horizontal field of view 40 vs 45"):
        require_same_view(a, b, ("a.exr", "b.exr"))
    c = a.with_size(32, 24)
    with pytest.raises(ViewMismatchError, match="size 16x12 vs 32x24"):
        require_same_view(a, c)


def test_degenerate_z_column_still_gives_rays():
    cam = Camera.look_at((0, 0, 5), (0, 0, 0), fov=50, width=8, height=8)
    c2n = cam.camera_to_ndc.copy()
    c2n[:, 2] = 0.0  # the discarded z column left empty: a singular matrix
    flat = Camera(cam.world_to_camera, cam.world_to_camera @ c2n, 8, 8)
    np.testing.assert_allclose(flat.rays()[1], cam.rays()[1], atol=1e-12)


def test_orthographic_camera_points():
    w2n = np.zeros((4, 4))
    w2n[0, 0], w2n[1, 1], w2n[3, 0], w2n[3, 1], w2n[3, 3] = 0.1, -0.1, 0.5, 0.5, 1
    w2n[2, 2] = 1
    cam = Camera(np.eye(4), w2n, 10, 10)
    assert not cam.is_perspective
    p = cam.points(np.full((10, 10), 3.0))
    np.testing.assert_allclose(p[..., 2], 3.0)
    np.testing.assert_allclose(p[0, 0, :2], [-4.5, 4.5])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(world_to_camera=np.zeros((4, 4))), "singular"),
        (dict(width=0), "size"),
        (dict(sampling="edge"), "sampling"),
        (dict(world_to_ndc=np.ones(9)), "4x4"),
    ],
)
def test_bad_camera(kwargs, match):
    args = dict(world_to_camera=np.eye(4), world_to_ndc=np.eye(4), width=4, height=4)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        Camera(**args)


def test_points_shape_mismatch(camera):
    with pytest.raises(ValueError, match="expected"):
        camera.points(np.ones((3, 3)))


def test_replaced_camera_does_not_reuse_cached_rays():
    from dataclasses import replace

    cam = Camera.look_at((0, 0, 5), (0, 0, 0), width=4, height=4)
    before = cam.rays()[1].copy()
    corner = replace(cam, sampling="corner")
    assert not np.allclose(corner.rays()[1], before)
    np.testing.assert_array_equal(cam.rays()[1], before)
    with pytest.raises(ValueError):
        cam.rays()[1][0, 0, 0] = 1.0  # shared, so read-only


def _ortho(w, h):
    w2n = np.zeros((4, 4))
    w2n[0, 0], w2n[1, 1], w2n[3, 0], w2n[3, 1], w2n[3, 3] = 0.1, -0.1, 0.5, 0.5, 1
    w2n[2, 2] = 1
    return Camera(np.eye(4), w2n, w, h)


@pytest.mark.parametrize("kind", ["pinhole", "shifted", "orthographic"])
def test_compiled_rays_match_numpy(kind, monkeypatch):
    # Above COMPILED_RAYS_MIN rays ndc_rays runs compiled: same rays as the
    # numpy passes, to a rounding
    import reshadow.camera as camera_mod

    w, h = 320, 240
    if kind == "orthographic":
        cam = _ortho(w, h)
    else:
        cam = Camera.look_at((1, 2, 5), (0, 0, 0), fov=50, width=w, height=h)
        if kind == "shifted":
            # float32 round-off of a header: the eye a hair off the origin
            c2n = cam.camera_to_ndc.astype(np.float32).astype(np.float64)
            cam = Camera(np.eye(4), c2n, w, h)
    ndc = cam.pixel_ndc((0.25, -0.25))
    assert ndc[..., 0].size >= camera_mod.COMPILED_RAYS_MIN
    o, d = cam.ndc_rays(ndc)
    monkeypatch.setattr(camera_mod, "COMPILED_RAYS_MIN", 10**12)
    o_np, d_np = cam.ndc_rays(ndc)
    np.testing.assert_allclose(d, d_np, rtol=0, atol=4e-16)
    np.testing.assert_allclose(o, o_np, rtol=1e-12, atol=1e-15)
    if kind != "pinhole":
        assert np.abs(o).max() > 0


@pytest.mark.parametrize("kind", ["pinhole", "shifted", "orthographic", "corner"])
@pytest.mark.parametrize("offsets", [None, (0.25, -1 / 6)])
def test_pixel_rays_are_the_rays_of_the_pixels_ndc_bit_for_bit(kind, offsets):
    # The compiled pass makes each pixel's NDC as pixel_ndc does: the rays
    # of ndc_rays(pixel_ndc()) bit for bit, without the NDC arrays
    import reshadow.camera as camera_mod

    w, h = 300, 230
    if kind == "orthographic":
        cam = _ortho(w, h)
    else:
        sampling = "corner" if kind == "corner" else "center"
        cam = Camera.look_at((1, 2, 5), (0, 0, 0), fov=50, width=w, height=h,
                             sampling=sampling)  # fmt: skip
        if kind == "shifted":
            c2n = cam.camera_to_ndc.astype(np.float32).astype(np.float64)
            cam = Camera(np.eye(4), c2n, w, h)
    assert w * h >= camera_mod.COMPILED_RAYS_MIN
    o, d = cam._pixel_rays(offsets)
    o_ref, d_ref = cam.ndc_rays(cam.pixel_ndc(offsets))
    np.testing.assert_array_equal(d, d_ref)
    np.testing.assert_array_equal(o, o_ref)
    assert o.shape == d.shape == (h, w, 3)


def _camera_of_kind(kind, w, h, depth="planar"):
    """A pinhole, one whose matrix went through float32 (offset rays), an
    orthographic camera or a corner-sampled pinhole, w x h."""
    if kind == "orthographic":
        return Camera(np.eye(4), _ortho(w, h).world_to_ndc, w, h, depth=depth)
    sampling = "corner" if kind == "corner" else "center"
    cam = Camera.look_at((1, 2, 5), (0, 0, 0), fov=50, width=w, height=h,
                         sampling=sampling, depth=depth)  # fmt: skip
    if kind == "shifted":
        c2n = cam.camera_to_ndc.astype(np.float32).astype(np.float64)
        cam = Camera(np.eye(4), c2n, w, h, depth=depth)
    return cam


def _sentinel_depth(h, w, seed):
    """Random depths with no-depth pixels, +inf and NaN among them."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(2.0, 9.0, (h, w))
    z[rng.random((h, w)) < 0.1] = np.inf
    z[0, :3] = np.nan
    return z


@pytest.mark.parametrize("kind", ["pinhole", "shifted", "orthographic", "corner"])
@pytest.mark.parametrize("offsets", [None, (0.25, -1 / 6)])
@pytest.mark.parametrize("depth", ["planar", "ray"])
def test_points_without_rays_are_those_on_the_rays_bit_for_bit(kind, offsets, depth):
    # A camera whose rays were not made computes each pixel's ray as it
    # goes, and keeps none: the points on rays() bit for bit
    import reshadow.camera as camera_mod

    w, h = 300, 230
    cam = _camera_of_kind(kind, w, h, depth)
    z = _sentinel_depth(h, w, 3)
    assert w * h >= camera_mod.COMPILED_RAYS_MIN
    camera_mod._SHARED_RAYS.clear()
    p = cam.points(z, offsets=offsets)
    assert "rays" not in cam._cache and not camera_mod._SHARED_RAYS
    o, d = cam.rays(offsets)
    t = z if cam.depth == "ray" else (z - o[..., 2]) / d[..., 2]
    with np.errstate(invalid="ignore"):
        ref = o + t[..., None] * d
    ref[~np.isfinite(z)] = np.nan
    np.testing.assert_array_equal(p, ref)
    # With the rays made, the points read them: the same values
    np.testing.assert_array_equal(cam.points(z, offsets=offsets), p)


@pytest.mark.parametrize("kind", ["pinhole", "shifted", "orthographic", "corner"])
@pytest.mark.parametrize("depth", ["planar", "ray"])
def test_kernels_give_the_same_answers_from_a_cameras_ray_terms(kind, depth):
    # ray_source() before the rays are made is the camera's terms: each
    # kernel makes a pixel's ray as it reads it, the same values bit for bit
    import reshadow.camera as camera_mod
    from reshadow._camera_kernels import extent_along, points_at
    from reshadow.surface._kernels import grid_normals_of_depth

    w, h = 300, 230
    cam = _camera_of_kind(kind, w, h, depth)
    z = _sentinel_depth(h, w, 5)
    rows, cols = (g.ravel() for g in np.indices(z.shape))
    planar = depth == "planar"
    axis = np.array([0.3, -0.5, 0.8])

    def answers(rays):
        p, nrm = np.empty((rows.size, 3)), np.empty((rows.size, 3))
        points_at(z, rays, planar, rows, cols, p)
        grid_normals_of_depth(z, rays, planar, rows, cols, nrm)
        return p, nrm, extent_along(z, rays, planar, axis, 9.5)

    assert w * h >= camera_mod.COMPILED_RAYS_MIN
    camera_mod._SHARED_RAYS.clear()
    terms = cam.ray_source()
    assert len(terms) == 11 and "rays" not in cam._cache
    got = answers(terms)
    o, d = cam.rays()
    arrays = cam.ray_source()
    assert len(arrays) == 2 and np.shares_memory(arrays[1], d)
    want = answers(arrays)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    assert got[2] == want[2]
    with np.errstate(invalid="ignore"):
        t = z if not planar else (z - o[..., 2]) / d[..., 2]
        ref = (o + t[..., None] * d).reshape(-1, 3)
    ref[~np.isfinite(z).ravel()] = np.nan
    np.testing.assert_array_equal(want[0], ref)
    assert np.isfinite(want[1]).all(-1).mean() > 0.5


def test_a_camera_read_often_makes_its_rays():
    # Its passes make their rays from its terms until they have made
    # RAY_TERMS_PASSES times its pixels' rays; then the arrays are made for
    # every later pass, Camera.points' included
    import reshadow.camera as camera_mod

    w, h = 300, 230
    passes = camera_mod.RAY_TERMS_PASSES
    z = np.full((h, w), 4.0)
    terms_points = _camera_of_kind("pinhole", w, h).points(z)
    for first in ("ray_source", "points"):
        cam = _camera_of_kind("pinhole", w, h)
        camera_mod._SHARED_RAYS.clear()
        assert len(cam.ray_source(reads=w * h // 2)) == 11  # half a pass
        for _ in range(passes - 1):
            if first == "points":
                cam.points(z)
            else:
                assert len(cam.ray_source()) == 11
        assert "rays" not in cam._cache
        # half a pass and passes - 1 made: the next pass makes the arrays
        if first == "points":
            p = cam.points(z)
            assert "rays" in cam._cache
            np.testing.assert_array_equal(p, terms_points)
        else:
            src = cam.ray_source()
            assert len(src) == 2 and np.shares_memory(src[1], cam.rays()[1])
        assert len(cam.ray_source()) == 2


def test_a_small_cameras_ray_source_is_its_rays():
    # Below COMPILED_RAYS_MIN rays() are numpy's: the kernels read those
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=7, height=5)
    o, d = cam.ray_source()
    np.testing.assert_array_equal(d, cam.ndc_rays(cam.pixel_ndc())[1].reshape(-1, 3))


def test_ray_terms_of_another_size_are_refused():
    import reshadow.camera as camera_mod
    from reshadow._camera_kernels import points_at

    w, h = 300, 230
    assert w * h >= camera_mod.COMPILED_RAYS_MIN
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=w, height=h)
    camera_mod._SHARED_RAYS.clear()
    with pytest.raises(ValueError, match=r"points_at: the rays' camera is 300 x 230"):
        points_at(np.ones((h, w + 1)), cam.ray_source(), True, np.array([0]),
                  np.array([0]), np.empty((1, 3)))  # fmt: skip


def test_subsample_offsets():
    np.testing.assert_array_equal(subsample_offsets(1), [[0.0, 0.0]])
    off = subsample_offsets(4)
    assert off.shape == (16, 2)
    assert off.min() == -0.375 and off.max() == 0.375
    # Stratified: one offset in each cell of the 4 x 4 grid
    cells = {(int((x + 0.5) * 4), int((y + 0.5) * 4)) for x, y in off}
    assert len(cells) == 16
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="`supersample` must be an integer >= 1"):
            subsample_offsets(bad)


@pytest.mark.parametrize(
    "w2n",
    [np.zeros((4, 4)), np.outer(np.ones(4), [1.0, 1.0, 0.0, 1.0])],
    ids=["zero", "rank-1"],
)
def test_world_to_ndc_that_maps_no_pixel_is_singular(w2n):
    with pytest.raises(ValueError, match="`worldToNDC` is singular"):
        Camera(np.eye(4), w2n, 4, 4)


def test_orthographic_world_to_ndc_is_not_singular():
    # x, y scaled into [0, 1], w = 1 for every depth: no perspective divide
    w2n = np.array([[0.1, 0, 0, 0], [0, -0.1, 0, 0], [0, 0, 0, 0], [0.5, 0.5, 0, 1.0]])
    assert not Camera(np.eye(4), w2n, 4, 4).is_perspective


def test_equal_cameras_share_their_pixel_rays_while_one_lives():
    import gc

    from reshadow import camera as camera_module

    a = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=7, height=5)
    b = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=7, height=5)
    c = Camera.look_at((0, 0, 0), (0, 0, 1), fov=41, width=7, height=5)
    oa, da = a.rays()
    ob, db = b.rays()
    assert ob is oa and db is da  # computed once for the view
    oc, _ = c.rays()
    assert oc is not oa and not np.array_equal(c.rays()[1], da)
    assert not oa.flags.writeable
    # the same rays as a camera computing its own
    o, d = a.ndc_rays(a.pixel_ndc())
    np.testing.assert_array_equal(oa, o)
    np.testing.assert_array_equal(da, d)
    n = len(camera_module._SHARED_RAYS)
    del a, b, oa, da, ob, db
    gc.collect()
    assert len(camera_module._SHARED_RAYS) == n - 1  # gone with its cameras
