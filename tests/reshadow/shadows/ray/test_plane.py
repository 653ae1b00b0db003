"""A caster that is one plane answers as the heightfield of its mesh does.

Every case is a depth image of one plane (a floor seen at a grazing angle
up to its horizon, a tilted plane, planes with holes, cut by the frame, in
two labelled regions, seen by an orthographic camera), and the same rays
go through :class:`~reshadow.shadows.ray._plane.PlaneScene` and through the
heightfield of the whole reconstruction. They must agree but for ties:
rays that cross a triangle of the mesh within ``TIE_BARY`` of its edges, or
meet the plane within ``TIE_T_REL`` of either end of the segment (float32
rounding of the mesh's vertices decides those).
"""

from __future__ import annotations

import numpy as np
import pytest
from _triangles import crossings

from reshadow._constants import PLANE_TOL_REL, RAY_OFFSET_ABS, RAY_OFFSET_REL
from reshadow.camera import Camera
from reshadow.shadows.caster import ShadowCaster
from reshadow.shadows.ray import available_backends
from reshadow.shadows.ray._plane import PlaneScene, inside_pixels
from reshadow.shadows.reach import plane_reach
from reshadow.surface import reconstruct

#: Barycentric distance to a triangle's edges within which a ray is a tie.
TIE_BARY = 1e-4

#: Relative distance (of the segment's length) from either end within
#: which a ray that meets the plane is a tie.
TIE_T_REL = 1e-5

W, H = 40, 30

CASES = [
    "grazing_floor", "tilted", "holes", "cut", "labels", "orthographic", "ray_depth",
]  # fmt: skip


def _ortho():
    w2n = np.zeros((4, 4))
    w2n[0, 0], w2n[1, 1], w2n[3, 0], w2n[3, 1], w2n[3, 3] = 0.1, -0.1, 0.5, 0.5, 1
    w2n[2, 2] = 1
    return Camera(np.eye(4), w2n, W, H)


def _plane_depth(cam, normal, offset):
    """Depth (cam's convention) of the plane normal . x = offset, NaN
    where a pixel's ray does not meet it in front."""
    o, d = cam.rays()
    n = np.asarray(normal, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (offset - o @ n) / (d @ n)
    p = o + d * t[..., None]
    z = p[..., 2] if cam.depth == "planar" else t
    return np.where((t > 0) & (p[..., 2] > 0), z, np.nan)


def _case(case):
    """(depth, camera, labels) of one hard case."""
    persp = Camera.look_at((0, 0, 0), (0, -0.25, 1), fov=60, width=W, height=H)
    if case == "grazing_floor":
        return _plane_depth(persp, [0, 1, 0], -1.0), persp, None
    flat = Camera.look_at((0, 0, 0), (0, 0, 1), fov=50, width=W, height=H)
    tilted = _plane_depth(flat, [0.15, 0.5, 1.0], 5.0)
    if case == "tilted":
        return tilted, flat, None
    if case == "holes":
        z = tilted.copy()
        yy, xx = np.mgrid[0:H, 0:W]
        z[(yy - 12) ** 2 + (xx - 14) ** 2 < 30] = np.nan
        z[20, 30] = np.nan  # a lone pixel
        z[5:7, 25:27] = np.nan
        return z, flat, None
    if case == "cut":
        # A plate filling part of the frame, its far edge a diagonal
        z = _plane_depth(persp, [0, 1, 0], -1.0)
        yy, xx = np.mgrid[0:H, 0:W]
        return np.where(xx + 2 * yy > 40, z, np.nan), persp, None
    if case == "labels":
        lab = np.where(np.arange(W)[None, :] < 17, 1, 2).repeat(H, 0).astype(np.int32)
        return tilted, flat, lab
    if case == "ray_depth":
        # Depth along each pixel's ray, not the view axis
        cam = Camera.look_at((0, 0, 0), (0, -0.25, 1), fov=60, width=W, height=H,
                             depth="ray")  # fmt: skip
        return _plane_depth(cam, [0.1, 1, 0.05], -1.0), cam, None
    if case == "orthographic":
        cam = _ortho()
        yy, xx = np.mgrid[0:H, 0:W]
        z = 5.0 + 0.03 * xx - 0.02 * yy
        z[10:14, 10:20] = np.nan
        return z, cam, None
    raise AssertionError(case)


def _scenes(case):
    z, cam, lab = _case(case)
    reach, box = plane_reach(z, cam, PLANE_TOL_REL)
    mesh = reconstruct(z, cam, labels=lab)
    ref = ShadowCaster(mesh, engine="heightfield", camera=cam)
    # The box of the points is the mesh's (its vertices are the points and
    # means of them)
    assert np.allclose(box, mesh.bounds, rtol=0, atol=1e-12)
    scene = PlaneScene(
        z, cam, normal=reach.normal, extent=(reach.low, reach.high), bounds=box,
        mesh=lambda lab, mask=None: reconstruct(z, cam, labels=lab, mask=mask),
        labels=lab,
    )  # fmt: skip
    return z, cam, mesh, ref, scene


def _rays(mesh, cam, rng):
    """{name: (origins, directions, tmax)} in camera space."""
    lo, hi = mesh.bounds
    ext = np.linalg.norm(hi - lo)
    mid = 0.5 * (lo + hi)
    n = 3000
    out = {}
    o = rng.uniform(lo - (hi - lo), hi + (hi - lo), (n, 3))
    d = rng.normal(size=(n, 3))
    out["random"] = (o, d, rng.uniform(0, 3, n) * ext)
    out["random_inf"] = (o, d, np.full(n, np.inf))
    # At the mesh's vertices: its outline, its holes', the frame's edge
    v = mesh.vertices[rng.choice(len(mesh.vertices), n)]
    o = v + rng.normal(size=(n, 3)) * ext
    target = v + rng.normal(size=(n, 3)) * 1e-3 * ext
    out["at_vertices"] = (o, target - o, np.full(n, 2.0))
    # Shadow rays from points off the plane (both sides) to lights,
    # grazing ones included, and from the eye through every pixel centre
    p = mesh.vertices[rng.choice(len(mesh.vertices), n)]
    p = p + rng.normal(size=(n, 3)) * 0.2 * ext
    for name, light in {
        "light_above": mid + [0.0, 3.0 * ext, 0.0],
        "light_grazing": mid + [6.0 * ext, 0.01 * ext, 0.0],
        "light_behind_camera": np.array([1.0, 2.0, -2.0 * abs(mid[2]) - 1.0]),
    }.items():
        out[name] = (p, light - p, np.full(n, 1.0 - 1e-4))
    eo, ed = cam.rays()
    out["eye"] = (eo.reshape(-1, 3) - 1e-3 * ed.reshape(-1, 3), ed.reshape(-1, 3),
                  np.full(eo.size // 3, np.inf))  # fmt: skip
    # Leaving the frame sideways, nearly parallel to the plane
    d = rng.normal(size=(n, 3)) * [1.0, 0.02, 1.0]
    out["sideways"] = (mid + rng.normal(size=(n, 3)) * 0.3 * ext, d,
                       np.full(n, 5.0 * ext))  # fmt: skip
    return out


def _unit(o, d, t):
    """The same segments with unit directions (their lengths scaled)."""
    norm = np.linalg.norm(d, axis=1)
    return o, d / norm[:, None], t * norm


def _tie(v, faces, o, d, tmax) -> bool:
    """Whether one ray (float64, local frame) is a tie on the mesh."""
    t, margin = crossings(v, faces, o, d)
    ok = (t > 0) & (t < tmax)
    span = tmax if np.isfinite(tmax) else 1.0
    near_end = (np.abs(t) < TIE_T_REL * span) | (np.abs(t - tmax) < TIE_T_REL * span)
    edge = ok & (np.abs(margin) <= TIE_BARY)
    return bool(edge.any() or (near_end & (margin >= 0)).any())


@pytest.mark.parametrize("case", CASES)
def test_the_plane_answers_as_the_heightfield_of_its_mesh(case, rng):
    z, cam, mesh, ref, scene = _scenes(case)
    v = (mesh.vertices - scene.origin).astype(np.float32).astype(np.float64)
    hits = total = 0
    for name, (o, d, t) in _rays(mesh, cam, rng).items():
        o, d, t = _unit(o, d, t)
        a = ref.occluded(o, d, t)
        b = scene.occluded(o - scene.origin, d, t)
        hits += int(a.sum())
        total += len(a)
        for i in np.flatnonzero(a != b):
            oi = (o[i] - scene.origin).astype(np.float32).astype(np.float64)
            di = d[i].astype(np.float32).astype(np.float64)
            assert _tie(v, mesh.faces, oi, di, float(np.float32(t[i]))), (name, i)
    # Neither all hits nor all misses: the rays test something
    assert 100 < hits < total - 100


@pytest.mark.skipif("embree_direct" not in available_backends(), reason="needs Embree")
def test_an_outline_no_heightfield_holds_goes_to_a_bvh(rng, monkeypatch):
    from reshadow.shadows.ray import _heightfield

    z, cam, mesh, ref, scene = _scenes("holes")
    v = (mesh.vertices - scene.origin).astype(np.float32).astype(np.float64)
    monkeypatch.setattr(_heightfield, "build", lambda *a, **k: None)
    o, d, t = _unit(*_rays(mesh, cam, rng)["at_vertices"])
    a = ref.occluded(o, d, t)
    b = scene.occluded(o - scene.origin, d, t)
    assert type(scene._made[1]).__name__ == "_Shifted"
    assert 100 < a.sum() < len(a) - 100
    for i in np.flatnonzero(a != b):
        oi = (o[i] - scene.origin).astype(np.float32).astype(np.float64)
        di = d[i].astype(np.float32).astype(np.float64)
        assert _tie(v, mesh.faces, oi, di, float(np.float32(t[i]))), i


@pytest.mark.parametrize("case", CASES)
def test_every_point_over_an_inside_pixel_is_on_the_mesh(case, rng):
    # The covering the plane test rests on: rays from the eye through random
    # points of every inside pixel's square all meet the reconstruction
    z, cam, mesh, ref, scene = _scenes(case)
    _, _, lab = _case(case)
    inside = inside_pixels(np.isfinite(z), lab)
    assert inside.sum() > 0.3 * np.isfinite(z).sum()
    r, c = np.nonzero(inside)
    r = np.repeat(r, 8)
    c = np.repeat(c, 8)
    # Up to the square's edges: the corners' mean lands a hair off them
    uv = rng.uniform(0.0, 1.0, (len(r), 2))
    uv[::8] = [0.0, 0.0]
    uv[1::8] = [1 - 1e-9, 1 - 1e-9]
    ndc = np.stack([(c + uv[:, 0]) / W, (r + uv[:, 1]) / H], axis=-1)
    o, d = cam.ndc_rays(ndc)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    # Along each pixel ray, from just before the plane (where the camera's
    # ray meets it, either way along it) to it
    nrm = scene._normal
    s = (scene._offset + nrm @ scene.origin - o @ nrm) / (d @ nrm)
    d *= np.sign(s)[:, None]
    o = o + d * (np.abs(s) - 1e-2)[:, None]
    assert ref.occluded(o, d, np.full(len(o), np.inf)).all()


def test_inside_pixels_have_a_whole_neighbourhood_of_one_label():
    valid = np.ones((5, 6), bool)
    valid[2, 4] = False
    lab = np.ones((5, 6), np.int32)
    lab[:, :2] = 2
    got = inside_pixels(valid, lab)
    want = np.zeros((5, 6), bool)
    want[1:4, 1:5] = True
    want[1:4, 3:6] = False  # round the hole at (2, 4)
    want[:, 1:3] = False  # along the labels' seam (columns 1 and 2)
    assert np.array_equal(got, want)


def test_a_plane_needs_its_points_within_the_tolerance():
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=50, width=W, height=H)
    z = _plane_depth(cam, [0.1, 0.3, 1.0], 4.0)
    reach, box = plane_reach(z, cam, PLANE_TOL_REL)
    n = np.array([0.1, 0.3, 1.0]) / np.linalg.norm([0.1, 0.3, 1.0])
    assert abs(abs(reach.normal @ n) - 1) < 1e-9
    assert reach.high - reach.low <= PLANE_TOL_REL * 0.5 * (box[1] - box[0]).max()
    # One pixel off it, in the strided subset or not
    for r, c in ((0, 0), (17, 23)):
        bumped = z.copy()
        bumped[r, c] *= 1 + 20 * PLANE_TOL_REL
        assert plane_reach(bumped, cam, PLANE_TOL_REL) is None
    assert plane_reach(np.full(z.shape, np.nan), cam, PLANE_TOL_REL) is None
    # 1000 units away, a degree across: float32 depth puts its points
    # further off their plane than a millionth of its extent
    far = Camera.look_at((0, 0, 0), (0, 0, 1), fov=1.0, width=W, height=H)
    z = _plane_depth(far, [0.0, 0.3, 1.0], 1000.0).astype(np.float32)
    assert plane_reach(z, far, PLANE_TOL_REL) is None


def test_a_receiver_on_the_plane_is_not_shadowed_by_it(rng):
    # A plate facing the camera 50 units away: its box's centre is on it,
    # so its own points near that centre are pushed off it by little more
    # than RAY_OFFSET_ABS, less than float32 depth (and a renderer's
    # rounding, `noise`) puts them off the fitted plane: some start behind
    # it. Their sky rays, on their normal's side, are hidden by neither the
    # plane (they start in its band, on the surface) nor its mesh
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=60, width=160, height=120)
    z = _plane_depth(cam, [0.0, 0.02, 1.0], 50.0)
    noise = 5e-8  # relative: a renderer's rounding of its depth
    z = (z * (1 + noise * rng.normal(size=z.shape))).astype(np.float32)
    reach, box = plane_reach(z, cam, PLANE_TOL_REL)
    mesh = reconstruct(z, cam)
    ref = ShadowCaster(mesh, engine="heightfield", camera=cam)
    scene = PlaneScene(
        z, cam, normal=reach.normal, extent=(reach.low, reach.high), bounds=box,
        mesh=lambda lab, mask=None: reconstruct(z, cam, labels=lab, mask=mask),
    )  # fmt: skip
    p = cam.points(z.astype(np.float64)).reshape(-1, 3)
    p = p[np.isfinite(p).all(1)]
    nrm = reach.normal * -np.sign(reach.normal @ p.mean(0))  # towards the eye
    local = p - scene.origin
    eps = RAY_OFFSET_REL * np.abs(local).max(1) + RAY_OFFSET_ABS
    o = local + eps[:, None] * nrm
    d = rng.normal(size=p.shape)
    d *= np.sign(d @ nrm)[:, None]  # the normal's side
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    behind = (o @ scene._normal - scene._offset) * (nrm @ scene._normal) < 0
    assert behind.sum() > 0
    assert not scene.occluded(o, d, None).any()
    assert not ref.occluded(o + scene.origin, d, np.full(len(o), np.inf)).any()
    # The same rays turned into the plane meet it as its mesh does (but
    # those that pass the plate's edge) where they start off its band; in
    # the band they start on the surface (ties)
    off = np.abs(o @ scene._normal - scene._offset) > 2 * scene._band
    assert off.sum() > 100
    inward = scene.occluded(o[off], -d[off], None)
    assert inward.mean() > 0.5
    np.testing.assert_array_equal(
        inward, ref.occluded(o[off] + scene.origin, -d[off], np.full(off.sum(), np.inf))
    )
