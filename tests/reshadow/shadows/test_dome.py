"""Tests of reshadow.shadows.dome: the sky the other layer hides."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from _box_scene import box_and_ground

from reshadow import _instrument
from reshadow.shadows import reshadow_pair
from reshadow.shadows.caster import ShadowCaster
from reshadow.shadows.dome import dome_occlusion
from reshadow.shadows.lights import Light
from reshadow.surface import Mesh

pytest.importorskip("embreex")

#: Cosine-weighted visibility from `SAMPLES` stratified directions (a
#: Fibonacci disc, turned at random per point) against a quadrant's exact
#: share of the hemisphere: measured within 1.2e-2 on the scenes below
SAMPLES = 256
SKY_ATOL = 2e-2

UP = np.array([0.0, 1.0, 0.0])


def wall(axis: int, size: float = 1e3) -> ShadowCaster:
    """A big square wall through the origin, perpendicular to `axis` (0: x,
    2: z), on the side y > 0."""
    s = size
    if axis == 0:
        v = [[0, 0, -s], [0, s, -s], [0, s, s], [0, 0, s]]
    else:
        v = [[-s, 0, 0], [s, 0, 0], [s, s, 0], [-s, s, 0]]
    return ShadowCaster(Mesh(np.array(v, float), np.array([[0, 1, 2], [0, 2, 3]])))


def cube(half: float) -> Mesh:
    """A closed cube about the origin, 12 triangles."""
    v = np.array([[x, y, z] for x in (-half, half) for y in (-half, half)
                  for z in (-half, half)])  # fmt: skip
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4),
             (1, 5, 7, 3)]  # fmt: skip
    f = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    return Mesh(v, np.array(f))


def grid(points):
    p = np.asarray(points, float).reshape(1, -1, 3)
    return p, np.broadcast_to(UP, p.shape)


def test_a_wall_hides_half_the_sky_at_any_distance():
    # An endless wall beside a point hides every direction towards it
    # (half of the cosine-weighted hemisphere, by symmetry about the normal)
    p, n = grid([[d, 0.0, 0.0] for d in (1e-3, 0.1, 1.0, 5.0)])
    blocked, visible = dome_occlusion(p, n, wall(0), None, samples=SAMPLES)
    np.testing.assert_allclose(blocked, 0.5, atol=SKY_ATOL)
    np.testing.assert_array_equal(visible, 1.0)


def test_only_the_sky_the_receiver_saw_counts():
    # The receiver's own wall hides x < 0 (V_own = 1/2); the other wall
    # hides z < 0, of which only the quadrant x > 0 was still seen: a half
    # of the sky the receiver saw
    p, n = grid([[0.5, 0.0, 0.5], [2.0, 0.0, 1.0]])
    blocked, visible = dome_occlusion(p, n, wall(2), wall(0), samples=SAMPLES)
    np.testing.assert_allclose(visible, 0.5, atol=SKY_ATOL)
    np.testing.assert_allclose(blocked, 0.5, atol=SKY_ATOL)
    # All of its sky hidden by its own geometry: nothing left to lose
    closed = ShadowCaster(cube(10.0))
    b, v = dome_occlusion(p, n, wall(2), closed, samples=16)
    np.testing.assert_array_equal(v, 0.0)
    np.testing.assert_array_equal(b, 0.0)


def test_no_depth_or_no_normal():
    p = np.array([[[np.nan] * 3, [1.0, 0.0, 1.0]]])
    n = np.array([[UP, [np.nan] * 3]])
    blocked, visible = dome_occlusion(p, n, wall(0), None, samples=8)
    assert np.isnan(blocked[0, 0]) and np.isnan(visible[0, 0])
    assert blocked[0, 1] == 0.0 and visible[0, 1] == 1.0
    with pytest.raises(ValueError, match="`samples` must be"):
        dome_occlusion(p, n, wall(0), None, samples=0)
    with pytest.raises(ValueError, match="`normals` must have shape"):
        dome_occlusion(p, n[:, :1], wall(0), None, samples=4)


# --- a box on the ground, lit by a dome ---------------------------------------


def box_on_ground(lights, half=0.5, height=1.0):
    """(box, ground): a box standing on the ground y = 0, two images."""
    return box_and_ground(lights, half=half, height=height)


def test_contact_darkening_near_a_box_and_none_far_away(caplog):
    dome = Light("dome", intensity=0.4, name="sky")
    box, ground = box_on_ground([dome])
    with caplog.at_level(logging.INFO, logger="reshadow.shadows"):
        box2, ground2 = reshadow_pair(box, ground, filter="none", samples=64)
    assert "every light gives its intensity" in caplog.text
    for before, after in ((box, box2), (ground, ground2)):
        assert np.isfinite(after.rgba).all()
        assert (after.rgba[..., :3] <= before.rgba[..., :3]).all()
    # Darkening of the ground by its distance from the box's footprint
    p = ground.camera.to_world(ground.points())
    dist = np.hypot(np.maximum(np.abs(p[..., 0]) - 0.5, 0),
                    np.maximum(np.abs(p[..., 2]) - 0.5, 0))  # fmt: skip
    dark = 1.0 - ground2.rgba[..., 0] / ground.rgba[..., 0]
    seen = ground.has_depth & ~box.has_depth  # ground the box does not hide
    near = seen & (dist > 0) & (dist < 0.4)
    far = seen & (dist > 3.0)
    assert near.sum() >= 5 and far.sum() >= 50
    assert dark[near].mean() > 0.1
    assert dark[far].max() < 0.03
    assert dark[near].mean() > 5 * dark[seen & (dist > 1.0)].mean()


def test_the_dome_is_sampled_only_when_its_share_is_known():
    # Its rays: samples per pixel against the box and the ground's own
    # reconstruction; none when a light gives no intensity (the thesis'
    # strength, where a dome has no share)
    box, ground = box_on_ground([Light("dome", intensity=0.4)])
    with _instrument.counting() as c:
        _, ground2 = reshadow_pair(box, ground, mutual=False, samples=8,
                                   sky_density=1)  # fmt: skip
    # every ground pixel sees the box above its plane: 8 rays to it; the
    # ground's own rays only where one of those hit (the pixels darkened:
    # a flat ground hides none of its own sky)
    hit = int((ground2.rgba[..., 0] < ground.rgba[..., 0]).sum())
    assert 0 < hit < ground.has_depth.sum() / 4
    assert c["shadow_queries"] == 8 * int(ground.has_depth.sum()) + 8 * hit
    lights = [Light("dome", intensity=0.4), Light("point", position=(0, 5, 0))]
    box, ground = box_on_ground(lights)
    with _instrument.counting() as c:
        _, thesis = reshadow_pair(box, ground, mutual=False, samples=8, antialias=1)
    assert c["shadow_queries"] == int(ground.has_depth.sum())  # the point's


def test_no_ray_goes_to_a_caster_below_the_tangent_plane():
    # A wall wholly under a point's horizon hides none of its sky: the
    # point casts it no ray; one just above the horizon gets them all
    below = wall(2)  # z = 0, 0 <= y <= 1e3: the second point is above its top
    p = np.array([[[0.0, 2.0, 1.0], [0.0, 1e3 + 1.0, 1.0]]])
    n = np.broadcast_to(UP, p.shape).copy()
    n[0, 0] = [0.0, 0.0, -1.0]  # facing the wall: the wall is above its plane
    with _instrument.counting() as c:
        b, v = dome_occlusion(p, n, below, None, samples=8)
    assert c["shadow_queries"] == 8  # the first point's only
    assert b[0, 1] == 0.0 and v[0, 1] == 1.0
    assert b[0, 0] > 0.3


def test_a_sparse_sky_is_the_dense_one_from_fewer_rays():
    # From every 4th pixel and the edges between: the same darkening within
    # the rays' own noise, and far fewer rays
    dome = Light("dome", intensity=0.4)
    box, ground = box_on_ground([dome])
    out, rays = {}, {}
    for n in (1, 4):
        with _instrument.counting() as c:
            _, out[n] = reshadow_pair(box, ground, mutual=False, samples=64,
                                      sky_density=n)  # fmt: skip
        rays[n] = c["shadow_queries"]
    dark = {n: 1.0 - out[n].rgba[..., 0] / ground.rgba[..., 0] for n in out}
    seen = ground.has_depth & ~box.has_depth
    assert dark[1][seen].max() > 0.1
    assert np.abs(dark[4] - dark[1])[seen].mean() < 0.01
    assert rays[4] < 0.75 * rays[1]  # at 48 x 36 the edges are much of it


class _AllHit:
    """A caster whose every ray hits (the whole sky hidden)."""

    is_empty = False
    origin = np.zeros(3)
    bounds = np.array([[-1e3, -1e3, -1e3], [1e3, 1e3, 1e3]])

    def scene_occluded(self, o, d, t):
        return np.ones(len(o), bool)


def _facing_grid(h, w):
    """Points (h, w, 3) of a small plane at z = 5 facing the camera, normals."""
    pts = np.zeros((h, w, 3))
    pts[..., 0] = np.arange(w) * 0.01
    pts[..., 1] = np.arange(h)[:, None] * 0.01
    pts[..., 2] = 5.0
    nrm = np.zeros((h, w, 3))
    nrm[..., 2] = -1.0
    return pts, nrm


def test_a_sparse_sky_casts_every_pixel_it_is_needed_at():
    # A sample pixel that was not needed reads V_own = 1 without casting: a
    # needed pixel between two such samples must cast its own rays
    h = w = 8
    pts, nrm = _facing_grid(h, w)
    needed = np.zeros((h, w), bool)
    needed[1, 1] = True
    for n in (1, 4):
        _, v = dome_occlusion(pts, nrm, None, _AllHit(), samples=4, needed=needed,
                              density=n)  # fmt: skip
        assert v[1, 1] == 0.0  # its own geometry hides all of its sky


class _CountingAllHit(_AllHit):
    """_AllHit that counts the rays cast at it."""

    def __init__(self):
        self.rays = 0

    def scene_occluded(self, o, d, t):
        self.rays += len(o)
        return super().scene_occluded(o, d, t)


def test_needed_pixels_among_needed_samples_take_their_mix():
    # Needed everywhere: the samples' own rays are cast and the pixels
    # between take their mix (no ray of their own where the mix is smooth);
    # a needed pixel beside an unneeded sample casts (previous test)
    h = w = 9
    pts, nrm = _facing_grid(h, w)
    needed = np.ones((h, w), bool)
    rays = {}
    for n in (1, 4):
        own = _CountingAllHit()
        _, v = dome_occlusion(pts, nrm, None, own, samples=4, needed=needed,
                              density=n)  # fmt: skip
        assert (v == 0.0).all()  # the samples' V_own, not an uncast 1
        rays[n] = own.rays
    # the 3 x 3 samples of a 9 x 9 image, not its 81 pixels
    assert rays[4] == 9 * 4 and rays[1] == h * w * 4
    # one unneeded sample: the needed pixels of its four cells (rows and
    # columns 0..7 of 17) take no mix from it. They try the lattice of step
    # 2: its 16 new samples in rows and columns 0..8; there the pixels whose
    # cells have it as a corner (rows and columns 2..5) still take no mix,
    # and cast their own rays: 12 (3 of the 15 are samples already cast)
    h = w = 17
    pts, nrm = _facing_grid(h, w)
    needed = np.ones((h, w), bool)
    needed[4, 4] = False
    own = _CountingAllHit()
    _, v = dome_occlusion(pts, nrm, None, own, samples=4, needed=needed, density=4)
    assert (v[needed] == 0.0).all()
    assert own.rays == (24 + 16 + 12) * 4


def test_the_sky_step_follows_the_image_size():
    # sky_density=None: every 4th pixel for small images, every 8th from
    # 1080p; reshadow_pair casts what the step gives, and an explicit
    # sky_density wins
    from reshadow.shadows.dome import sky_step

    sizes = ((240, 320), (540, 960), (720, 1280), (1080, 1920), (2160, 3840),
             (1920, 1080))  # fmt: skip
    assert [sky_step(s) for s in sizes] == [4, 4, 5, 8, 8, 8]
    dome = Light("dome", intensity=0.4)
    box, ground = box_on_ground([dome])
    rays = {}
    for n in (None, 4, 8):
        with _instrument.counting() as c:
            reshadow_pair(box, ground, mutual=False, samples=8, sky_density=n)
        rays[n] = c["shadow_queries"]
    assert rays[None] == rays[sky_step(ground.shape)] and rays[4] != rays[8]


@pytest.mark.parametrize("shape", [(37, 53), (9, 1), (1, 9), (3, 3)])
@pytest.mark.parametrize("step", [1, 2, 4, 8])
def test_cells_all_is_each_pixels_four_samples(shape, step):
    # Pixel by pixel: the samples of its cell (rows k, k + 1 of the sample
    # rows with k = min(y // step, rows - 2), columns alike) all hold
    from reshadow.shadows.dome import _cells_all
    from reshadow.shadows.sparse import lattice as _samples

    rng = np.random.default_rng(step)
    mask = rng.random(shape) < 0.8
    ys, xs = _samples(shape[0], step), _samples(shape[1], step)
    got = _cells_all(mask, ys, xs, step)

    def pair(i, samples):
        if len(samples) < 2:
            return samples[0], samples[0]
        k = min(i // step, len(samples) - 2)
        return samples[k], samples[k + 1]

    for y in range(shape[0]):
        for x in range(shape[1]):
            (a, b), (c, d) = pair(y, ys), pair(x, xs)
            want = mask[a, c] and mask[a, d] and mask[b, c] and mask[b, d]
            assert got[y, x] == want, (y, x)


def test_sky_rays_in_any_order_answer_as_one_direction_after_another():
    # The sky's rays are cast point tile by point tile, every direction of a
    # point together, in batches: each ray's answer is the one it gets when
    # every point's j-th direction is cast together, j after j
    from reshadow.shadows import dome as dome_mod
    from reshadow.shadows.radiometry import hemisphere_directions

    rng = np.random.default_rng(5)
    box = cube(1.5)
    # In front of the camera, the points round it: a spread of view
    # directions, and rays that hit it and rays that miss
    c = ShadowCaster(Mesh(box.vertices + [0.0, 0.0, 8.0], box.faces))
    p = rng.uniform(-3.0, 3.0, (3000, 3)) + [0.0, 0.0, 8.0]
    inside = (np.abs(p - [0.0, 0.0, 8.0]) < 1.6).all(1)
    p = p[~inside]
    nrm = rng.normal(size=p.shape)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    dirs = hemisphere_directions(nrm, 8, seed=2)
    local = p - c.origin
    eps = dome_mod.RAY_OFFSET_REL * np.abs(local).max(-1) + dome_mod.RAY_OFFSET_ABS
    o = (local + eps[:, None] * nrm).astype(np.float32)
    want = np.stack(
        [c.scene_occluded(o, dirs[j].astype(np.float32), np.inf) for j in range(8)]
    )
    assert 0.05 < want.mean() < 0.95
    for batch in (dome_mod.SKY_BATCH_RAYS, 8 * 7):  # one query; several
        old = dome_mod.SKY_BATCH_RAYS
        dome_mod.SKY_BATCH_RAYS = batch
        try:
            got = dome_mod._hits(c, p, nrm, dirs, None)
        finally:
            dome_mod.SKY_BATCH_RAYS = old
        np.testing.assert_array_equal(got, want)


def test_coherent_order_is_a_permutation_that_keeps_tiles_together():
    from reshadow.shadows.dome import ORDER_TILES, coherent_order

    rng = np.random.default_rng(6)
    # A grid of view directions, shuffled: the order gives each tile's
    # points one run, tiles row by row, and keeps a tile's points in the
    # order given
    g = 2 * ORDER_TILES
    u, v = np.meshgrid(np.arange(g) + 0.5, np.arange(g) + 0.5)
    p = np.stack([u.ravel(), v.ravel(), np.full(g * g, float(g))], -1)
    p = p[rng.permutation(len(p))]
    order = coherent_order(p)
    np.testing.assert_array_equal(np.sort(order), np.arange(len(p)))
    tile = np.floor(p[order, 1] / 2) * ORDER_TILES + np.floor(p[order, 0] / 2)
    assert np.all(np.diff(tile) >= 0)
    runs = np.split(order, np.flatnonzero(np.diff(tile)) + 1)
    assert len(runs) == ORDER_TILES**2
    assert all(np.all(np.diff(r) > 0) for r in runs)
    # Points without a finite direction, and a single point
    q = p[:5].copy()
    q[1, 2] = 0.0
    assert sorted(coherent_order(q)) == list(range(5))
    assert coherent_order(p[:1]).tolist() == [0]
    # A view direction too large to scale (a point all but on the eye's
    # plane): still a permutation, and no warning (tests run with warnings
    # as errors)
    q[2] = [1e300, -1e300, 1e-300]
    assert sorted(coherent_order(q)) == list(range(5))


def _ray_depth(img):
    """`img` with its camera's depth along each pixel's ray."""
    from dataclasses import replace

    _, d = img.camera.rays()
    return replace(img, z=(img.z / d[..., 2]).astype(np.float32),
                   camera=replace(img.camera, depth="ray"))  # fmt: skip


@pytest.mark.parametrize("depth", ["planar", "ray"])
def test_a_sparse_sky_from_its_own_pixels_is_the_whole_frames(monkeypatch, depth):
    # With a dome alone no pass makes every pixel's points and normals: the
    # sparse sky makes those it reads (Frame.at), the same composite as
    # from the whole frame. Regression: a ray depth is not the points'
    # camera-space z, on which the sky's depth edges are found (the whole
    # frame's then)
    from reshadow.shadows import casters

    box, ground = box_on_ground([Light("dome", intensity=0.4)])
    if depth == "ray":
        box, ground = _ray_depth(box), _ray_depth(ground)
    calls = []
    at = casters.Frame.at
    monkeypatch.setattr(casters.Frame, "at", lambda self, r, c: calls.append(1)
                        or at(self, r, c))  # fmt: skip
    lazy = reshadow_pair(box, ground, samples=16, sky_density=4)
    assert bool(calls) == (depth == "planar")
    monkeypatch.setattr(casters.Frame, "made", property(lambda self: True))
    whole = reshadow_pair(box, ground, samples=16, sky_density=4)
    for a, b in zip(lazy, whole, strict=True):
        np.testing.assert_array_equal(a.rgba, b.rgba)
    assert (whole[1].rgba[..., 0] < ground.rgba[..., 0]).any()
