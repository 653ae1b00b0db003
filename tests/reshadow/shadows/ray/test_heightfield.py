"""The heightfield ray backend answers as Embree does, ray for ray.

Every case builds one caster mesh from a tiny render of
``ball_over_plane.toml`` (64 x 48) and casts the same rays through
``engine='heightfield'`` and ``engine='embree_direct'`` (both in the
:class:`~reshadow.shadows.caster.ShadowCaster`'s local frame). The answers
must be equal but for two kinds of rays, both checked one by one against a
plain float64 Moeller-Trumbore test of every triangle (:func:`_reference`):

* ties: rays that pass within ``TIE_BARY`` (barycentric) of an edge or a
  vertex of a triangle they cross, where the heightfield's exact float64
  watertight test and Embree's robust float32 one (with its sideways retry
  of rays that slipped through a vertex) may decide either way. The set
  ``eye`` is made of them on purpose: rays from the eye through the pixel
  centres pass exactly through the fan vertices, and where a vertex is on
  the mesh's border (a silhouette, a segment's or a hole's edge) its fan is
  open and the ray grazes it;
* ties at the origin: rays that meet a triangle within ``TIE_T_REL`` of
  where they start (a ray from behind a surface that starts on its
  completed back), closer than float32 can place the origin;
* Embree's float32 errors on sliver triangles (the thin triangles of a fan
  that spans a depth edge, area ~1e-7 of their squared edge): there float32
  cannot tell the triangle's side, and the float64 reference agrees with
  the heightfield.

No other difference is allowed, and outside ``eye`` all differences
together stay under ``DIFF_REL`` of the rays (measured: at most 7 of 1894
shadow rays, on the hole's slivers).
"""

from __future__ import annotations

import numpy as np
import pytest
from _triangles import crossings

from reshadow.camera import Camera
from reshadow.shadows.caster import ShadowCaster
from reshadow.shadows.ray import available_backends
from reshadow.surface import reconstruct

pytestmark = pytest.mark.skipif(
    "embree_direct" not in available_backends(), reason="needs Embree to compare"
)

#: Largest share of rays, outside the set ``eye``, whose answers may differ
#: (ties and Embree's sliver errors, module docstring).
DIFF_REL = 5e-3

#: A ray that crosses a triangle's plane within this barycentric distance of
#: its edges (or its vertices) is a tie: far above float32's relative 6e-8
#: at the reconstruction's triangles, which are a pixel across.
TIE_BARY = 1e-4

#: A ray that meets a triangle within this distance of its origin, relative
#: to the origin's largest coordinate, starts on it to float32's rounding
#: (relative 6e-8), where either answer is right: a tie too.
TIE_T_REL = 1e-6

#: Largest share of rays whose nearest triangle may differ in `intersect`.
TIES_REL = 1e-3

W, H = 64, 48


@pytest.fixture(scope="module")
def renders():
    from reshadow.testing import load_scene
    from reshadow.testing.render import render
    from reshadow.testing.scene import EXAMPLE_SCENES

    scene = load_scene(EXAMPLE_SCENES / "ball_over_plane.toml")
    ball = render(scene, layers=["ball"], width=W, height=H, supersample=1)
    full = render(scene, width=W, height=H, supersample=1)
    return ball, full


def _ortho(w, h):
    w2n = np.zeros((4, 4))
    w2n[0, 0], w2n[1, 1], w2n[3, 0], w2n[3, 1], w2n[3, 3] = 0.1, -0.1, 0.5, 0.5, 1
    w2n[2, 2] = 1
    return Camera(np.eye(4), w2n, w, h)


def _mesh(case, renders):
    """(mesh, camera it was reconstructed in) of one hard case."""
    from reshadow.shadows.geometry import downsample_depth

    ball, full = renders
    cam = ball.camera
    z = np.asarray(ball.z, np.float64)
    if case == "ball":
        return reconstruct(z, cam), cam
    if case in ("back_auto", "back_mirror"):
        return reconstruct(z, cam, back=case.split("_")[1]), cam
    if case == "hidden":
        return reconstruct(z, cam, back="auto", hidden="extend"), cam
    if case == "labels":
        # The whole frame, ball and plane as two segments, each completed
        zf = np.asarray(full.z, np.float64)
        lab = np.where(np.isfinite(z), 1, 2).astype(np.int32)
        return reconstruct(zf, cam, labels=lab, back="auto"), cam
    if case == "density4":
        zd, cd, _ = downsample_depth(np.asarray(full.z, np.float32), cam, 4)
        return reconstruct(zd, cd), cd
    if case == "hole":
        zf = np.asarray(full.z, np.float64).copy()
        zf[18:30, 20:40] = np.nan
        return reconstruct(zf, cam), cam
    if case == "orthographic":
        # A bumpy surface seen by an orthographic camera (z = depth)
        oc = _ortho(W, H)
        yy, xx = np.mgrid[0:H, 0:W]
        zo = 5.0 + np.sin(xx / 5.0) * np.cos(yy / 4.0)
        zo[20:28, 30:40] = 2.0  # a block standing out
        return reconstruct(zo, oc), oc
    raise AssertionError(case)


def _ray_sets(mesh, cam, full, rng):
    """{name: (origins, directions, tmax)} in camera space."""
    lo, hi = mesh.bounds
    ext = hi - lo
    mid = 0.5 * (lo + hi)
    out = {}
    n = 4000
    # Random segments, from inside the box and from far outside the frame
    o = rng.uniform(lo - ext, hi + ext, (n, 3))
    d = rng.normal(size=(n, 3))
    out["random"] = (o, d, rng.uniform(0, 3, n) * np.linalg.norm(ext))
    out["random_inf"] = (o, d, np.full(n, np.inf))
    o = rng.uniform(lo, hi, (n, 3))
    out["inside_box"] = (o, rng.normal(size=(n, 3)), np.full(n, np.inf))
    # Sideways: leave the frame and come back (long, nearly parallel to it)
    d = rng.normal(size=(n, 3)) * [1.0, 1.0, 0.05]
    o = mid + rng.uniform(-1, 1, (n, 3)) * ext * [3.0, 3.0, 0.5]
    out["sideways"] = (o, d, np.full(n, 10.0 * np.linalg.norm(ext)))
    # Shadow rays from the full render's surface points to lights
    p = full.camera.points(full.z).reshape(-1, 3)
    p = p[np.isfinite(p).all(1)]
    if len(p) > n:
        p = p[rng.choice(len(p), n, replace=False)]
    top = mid + [0.0, 4.0 * ext[1], 0.0]
    lights = {
        "light_above": top,
        # near the receiving plane's horizon: grazing rays over it
        "light_grazing": mid + [8.0 * ext[0], 0.02 * ext[1], 0.0],
        "light_behind_camera": np.array([1.0, 2.0, -3.0 * abs(mid[2]) - 1.0]),
    }
    for name, pos in lights.items():
        d = pos - p
        dist = np.linalg.norm(d, axis=1)
        d /= dist[:, None]
        # Off the surface towards the light, as the ray cast pushes them
        o = p + d * (1e-4 * np.abs(p).max(1, keepdims=True) + 1e-6)
        out[name] = (o, d, dist * (1 - 2e-4))
    # A dome's sky rays: unbounded, about each surface point's normal, from
    # just off the surface (the slabs' case: rays rising off a floor)
    from reshadow.shadows.caster import grid_normals
    from reshadow.shadows.radiometry import hemisphere_directions

    gp = full.camera.points(full.z)
    gn = grid_normals(gp).reshape(-1, 3)
    gp = gp.reshape(-1, 3)
    ok = np.isfinite(gp).all(1) & np.isfinite(gn).all(1)
    pick = rng.choice(np.flatnonzero(ok), min(n // 4, ok.sum()), replace=False)
    sd = hemisphere_directions(gn[pick], 4, seed=1)  # (4, n, 3)
    sp = gp[pick] + gn[pick] * 1e-4 * np.abs(gp[pick]).max(1)[:, None]
    sp = np.broadcast_to(sp, sd.shape).reshape(-1, 3)
    out["sky"] = (sp, sd.reshape(-1, 3), np.full(len(sp), np.inf))
    ld = np.array([0.3, 1.0, -0.4])
    o = p + ld / np.linalg.norm(ld) * 1e-4 * np.abs(p).max(1, keepdims=True)
    out["directional"] = (o, np.tile(ld, (len(p), 1)), np.full(len(p), np.inf))
    # Along silhouettes: rays from beside the mesh aimed just past and just
    # inside its outline vertices, in every direction across them
    v = mesh.vertices[rng.choice(len(mesh.vertices), n)]
    jitter = rng.normal(size=(n, 3)) * 1e-3 * np.linalg.norm(ext)
    o = v + rng.normal(size=(n, 3)) * np.linalg.norm(ext)
    out["at_vertices"] = (o, v + jitter - o, np.full(n, 2.0))
    # From just behind the render's visible surface, along its pixels'
    # rays: inside the ball where its back is completed (receivers a caster
    # hides: the case of the nodes' depth gaps)
    _, fd = full.camera.rays()
    fp = full.camera.points(full.z).reshape(-1, 3)
    ok = np.flatnonzero(np.isfinite(fp).all(1))
    pick = rng.choice(ok, min(n // 4, len(ok)), replace=False)
    step = 0.02 * np.abs(fp[pick]).max(1)[:, None]
    behind = fp[pick] + fd.reshape(-1, 3)[pick] * step
    out["behind_surface"] = (behind, rng.normal(size=behind.shape),
                             np.full(len(behind), np.inf))  # fmt: skip
    # From the eye (or the ortho ray's start) through every pixel centre:
    # exactly through the fan vertices (ties for Embree, module docstring)
    eo, ed = cam.rays()
    out["eye"] = (eo.reshape(-1, 3) - 1e-3 * ed.reshape(-1, 3), ed.reshape(-1, 3),
                  np.full(eo.size // 3, np.inf))  # fmt: skip
    return out


CASES = [
    "ball", "back_auto", "back_mirror", "hidden", "labels", "density4", "hole",
    "orthographic",
]  # fmt: skip


def _reference(v, f, o, d, tmax):
    """(hit, tie) of one ray by Moeller-Trumbore in float64 over every face.

    `tie`: the ray crosses some triangle's plane in (0, tmax) within
    ``TIE_BARY`` of the triangle's edges, or meets a triangle within
    ``TIE_T_REL`` of its origin.
    """
    t, margin = crossings(v, f, o, d)
    ok = (t > 0) & (t < tmax)
    hit = bool((ok & (margin >= 0)).any())
    tie = bool((ok & (np.abs(margin) <= TIE_BARY)).any()) or bool(
        (ok & (margin >= 0) & (t < TIE_T_REL * np.abs(o).max())).any()
    )
    return hit, tie


def _agreement(mesh, cam, rays):
    """{set: (differing, rays, hits, unexplained)} of occluded, and the casters.

    `unexplained`: differing rays that are no tie and where the float64
    reference sides with Embree.
    """
    hf = ShadowCaster(mesh, engine="heightfield", camera=cam)
    em = ShadowCaster(mesh, engine="embree_direct")
    assert hf.backend == "heightfield" and em.backend == "embree_direct"
    v = mesh.vertices.astype(np.float32).astype(np.float64) - hf.origin
    v = v.astype(np.float32).astype(np.float64)
    res = {}
    for name, (o, d, t) in rays.items():
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        a = hf.occluded(o, d, t)
        b = em.occluded(o, d, t)
        bad = 0
        for i in np.flatnonzero(a != b):
            oi = (o[i] - hf.origin).astype(np.float32).astype(np.float64)
            di = d[i].astype(np.float32).astype(np.float64)
            ti = float(np.float32(t[i]))
            hit, tie = _reference(v, mesh.faces, oi, di, ti)
            bad += not (tie or hit == a[i])
        res[name] = (int((a != b).sum()), len(a), int(a.sum()), bad)
    return res, hf, em


@pytest.mark.parametrize("case", CASES)
def test_occluded_agrees_with_embree(case, renders, rng):
    mesh, cam = _mesh(case, renders)
    assert not mesh.is_empty
    res, _, _ = _agreement(mesh, cam, _ray_sets(mesh, cam, renders[1], rng))
    assert all(r[3] == 0 for r in res.values()), res
    for name, r in res.items():
        if name != "eye":
            assert r[0] <= max(1, DIFF_REL * r[1]), (name, res)
    # Every set exercises both answers somewhere (no trivial agreement)
    total = sum(r[1] for r in res.values())
    assert sum(r[2] for r in res.values()) > 0.05 * total


@pytest.mark.parametrize("case", ["ball", "labels", "orthographic"])
def test_intersect_agrees_with_embree(case, renders, rng):
    mesh, cam = _mesh(case, renders)
    hf = ShadowCaster(mesh, engine="heightfield", camera=cam)
    em = ShadowCaster(mesh, engine="embree_direct")
    o, d, _ = _ray_sets(mesh, cam, renders[1], rng)["random"]
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    o = o - hf.origin
    t1, p1 = hf._scene.intersect(o, d)
    t0, p0 = em._scene.intersect(o, d)
    assert (p1 >= 0).sum() > 100
    assert (p1 != p0).sum() <= max(1, TIES_REL * len(o))
    same = (p1 == p0) & (p1 >= 0)
    # Embree's t is a float32 computation: its rounding, relative to the
    # extent of the ray's coordinates
    scale = np.abs(o[same]).max(1) + t0[same]
    assert np.all(np.abs(t1[same] - t0[same]) <= 1e-5 * scale)


@pytest.mark.parametrize("case", ["ball", "back_auto", "labels", "orthographic"])
def test_every_node_slab_holds_its_vertices(case, renders):
    # Each pyramid node's slab (normal n, [lo, hi]) holds n . x of every
    # vertex of every triangle listed in a leaf below it
    mesh, cam = _mesh(case, renders)
    scene = ShadowCaster(mesh, engine="heightfield", camera=cam)._scene
    scene._with_slabs()
    sl, off, dims = scene._sl, scene._off, scene._dims
    v = scene._v.astype(np.float64)
    start, items, faces = scene._start, scene._items, scene._faces
    gw, gh = dims[0]
    leaf_of = np.repeat(np.arange(gw * gh), np.diff(start))
    lx, ly = leaf_of % gw, leaf_of // gw
    x = v[faces[items]]  # (entries, 3, 3)
    unit = np.linalg.norm(sl[:, :3], axis=1)
    assert np.all((np.abs(unit - 1) < 1e-12) | (unit == 0))
    for lev in range(len(off)):
        w = dims[lev][0]
        node = off[lev] + (ly >> lev) * w + (lx >> lev)
        q = sl[node]
        t = np.einsum("eij,ej->ei", x, q[:, :3])
        assert np.all(t >= q[:, 3:4]) and np.all(t <= q[:, 4:5]), lev
    # Not vacuous: the leaves' slabs are finite, and without a back (whose
    # leaves hold the front and the back: a slab as thick as the object)
    # thin, a few pixels' patch of a smooth surface
    leaves = sl[np.unique(leaf_of)]
    assert np.isfinite(leaves[:, 3:]).all()
    if case != "back_auto":
        size = np.ptp(v, axis=0).max()
        assert np.median(leaves[:, 4] - leaves[:, 3]) < 0.05 * size


@pytest.mark.parametrize("case", ["ball", "back_auto", "labels", "orthographic"])
def test_no_triangle_lies_in_a_node_depth_gap(case, renders):
    # Each pyramid node's gap (glo, ghi) holds no depth of any triangle
    # listed in a leaf below it: every entry's range is in [fmin, glo] or
    # [ghi, fmax]
    mesh, cam = _mesh(case, renders)
    scene = ShadowCaster(mesh, engine="heightfield", camera=cam)._scene
    gap, off, dims = scene._gap, scene._off, scene._dims
    start, irng = scene._start, scene._irng.astype(np.float64)
    gw, gh = dims[0]
    leaf_of = np.repeat(np.arange(gw * gh), np.diff(start))
    lx, ly = leaf_of % gw, leaf_of // gw
    gapped = 0
    for lev in range(len(off)):
        w = dims[lev][0]
        node = off[lev] + (ly >> lev) * w + (lx >> lev)
        assert np.all(irng[:, 0] >= scene._fmin[node])
        assert np.all(irng[:, 1] <= scene._fmax[node])
        if len(gap) == 0:
            continue
        g = gap[node]
        has = g[:, 0] < g[:, 1]
        inside = (irng[:, 1] > g[:, 0]) & (irng[:, 0] < g[:, 1])
        assert not np.any(has & inside), lev
        gapped += int(has.sum())
    # Not vacuous: a completed back leaves a gap behind the front of the
    # ball's leaves but those on its outline (half of them, a ball a few
    # pixels across); a single surface leaves none
    if case == "back_auto":
        leaves = np.unique(leaf_of)
        assert np.mean(gap[leaves, 0] < gap[leaves, 1]) > 0.25
    if case == "orthographic":
        assert gapped == 0


@pytest.mark.parametrize("case", ["back_auto", "back_mirror", "labels", "hidden"])
def test_gaps_change_no_answer(case, renders, rng):
    # The same rays with and without the nodes' depth gaps: the same hits,
    # bit for bit (they only skip nodes no hit is in)
    from reshadow.shadows.ray._heightfield import _NO_GAPS

    mesh, cam = _mesh(case, renders)
    caster = ShadowCaster(mesh, engine="heightfield", camera=cam)
    scene = caster._scene
    gap = scene._gap
    assert len(gap) and np.any(gap[:, 0] < gap[:, 1])
    hits = 0
    for name, (o, d, t) in _ray_sets(mesh, cam, renders[1], rng).items():
        o = o - caster.origin
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        scene._gap = gap
        with_gaps = scene.occluded(o, d, t), scene.intersect(o, d)
        scene._gap = _NO_GAPS
        without = scene.occluded(o, d, t), scene.intersect(o, d)
        assert np.array_equal(with_gaps[0], without[0]), name
        assert all(np.array_equal(a, b) for a, b in
                   zip(with_gaps[1], without[1], strict=True)), name  # fmt: skip
        hits += int(with_gaps[0].sum())
    scene._gap = gap
    assert hits > 0


@pytest.mark.parametrize("cell", [3, 4])
@pytest.mark.parametrize("case", ["ball", "back_auto", "orthographic"])
def test_the_cell_size_changes_no_answer(case, cell, renders, rng, monkeypatch):
    # Other leaf sizes than the default: a power of two bins by the exact
    # inverse, another by division; every binning lists each triangle
    # wherever a ray can meet it, so the answers are the default grid's
    from reshadow.shadows.ray import _heightfield

    mesh, cam = _mesh(case, renders)
    plain = ShadowCaster(mesh, engine="heightfield", camera=cam)
    monkeypatch.setattr(_heightfield, "CELL", cell)
    other = ShadowCaster(mesh, engine="heightfield", camera=cam)
    assert other._scene._grid[2] == cell
    hits = 0
    for name, (o, d, t) in _ray_sets(mesh, cam, renders[1], rng).items():
        o = o - plain.origin
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        a = plain._scene.occluded(o, d, t)
        assert np.array_equal(other._scene.occluded(o, d, t), a), name
        assert all(np.array_equal(x, y) for x, y in
                   zip(other._scene.intersect(o, d), plain._scene.intersect(o, d),
                       strict=True)), name  # fmt: skip
        hits += int(a.sum())
    assert hits > 0


@pytest.mark.parametrize("case", ["ball", "back_auto", "hole", "orthographic"])
def test_slabs_change_no_answer(case, renders, rng):
    # The same rays with and without the slabs: the same hits, bit for bit
    # (they only skip nodes no hit is in); rays with an end build none
    from reshadow.shadows.ray._heightfield import _NO_SLABS

    mesh, cam = _mesh(case, renders)
    caster = ShadowCaster(mesh, engine="heightfield", camera=cam)
    scene = caster._scene
    hits = 0
    for name, (o, d, t) in _ray_sets(mesh, cam, renders[1], rng).items():
        o = o - caster.origin
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        t = np.where(np.isfinite(t), t, 1e30)  # an end: no slabs built
        plain = scene.occluded(o, d, t)
        assert scene._sl is _NO_SLABS
        scene._with_slabs()
        assert len(scene._sl) == len(scene._fmin)
        assert np.array_equal(scene.occluded(o, d, t), plain), name
        first = scene.intersect(o, d)
        scene._sl = np.zeros((0, 5))  # none, and not rebuilt
        assert all(np.array_equal(a, b) for a, b in
                   zip(scene.intersect(o, d), first, strict=True)), name  # fmt: skip
        scene._sl = _NO_SLABS
        hits += int(plain.sum())
    assert hits > 0


def test_the_slabs_of_a_floor_at_a_grazing_angle_are_thin():
    # Camera space (+y up): a floor at y = -1 seen from the origin at a
    # grazing angle; its depth range is wide, its slabs as thin as float32
    # leaves it, and rays rising off it hit nothing (as Embree answers)
    cam, mesh = _grazing_floor()
    hf = ShadowCaster(mesh, engine="heightfield", camera=cam)
    em = ShadowCaster(mesh, engine="embree_direct")
    rng = np.random.default_rng(3)
    # Triangle centroids (a ray through a vertex is a tie for Embree)
    tri = mesh.vertices[mesh.faces[rng.choice(len(mesh.faces), 2000)]]
    pts = tri.mean(1) + [0.0, 1e-4, 0.0]
    dirs = rng.normal(size=(len(pts), 3))
    dirs[:, 1] = np.abs(dirs[:, 1]) + 0.05
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    inf = np.full(len(pts), np.inf)
    assert not hf.occluded(pts, dirs, inf).any()
    assert not em.occluded(pts, dirs, inf).any()
    sl = hf._scene._sl  # built by that query: its rays have no end
    assert abs(abs(sl[-1, 1]) - 1.0) < 1e-6  # the root's normal: the floor's
    assert sl[-1, 4] - sl[-1, 3] < 1e-5
    down = np.tile([0.0, -1.0, 0.0], (len(pts), 1))
    assert np.array_equal(hf.occluded(pts, down, inf), em.occluded(pts, down, inf))
    assert hf.occluded(pts, down, inf).all()


def _grazing_floor():
    """A floor seen at a grazing angle (camera space, +y up) and its mesh:
    its depth changes fast from pixel to pixel, so its corner vertices (means
    of four pixels' points) land a visible hair off the pixel corners."""
    cam = Camera.look_at((0, 0, 0), (0, -0.2, 1), fov=60, width=64, height=48)
    o, d = cam.rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(d[..., 1] < 0, -1.0 / d[..., 1], np.nan)
    p = o + d * t[..., None]
    z = p[..., 2] if cam.depth == "planar" else t
    return cam, reconstruct(np.where(t > 0, z, np.nan), cam)


def _tilted_plane():
    """A gently tilted plane and its mesh: its corner vertices land 1e-3 px
    or so off the pixel corners (the cells' sides), under the slack."""
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=60, width=64, height=48)
    o, d = cam.rays()
    t = 5.0 / (d @ np.array([0.15, 0.5, 1.0]))
    z = (o + d * t[..., None])[..., 2] if cam.depth == "planar" else t
    return cam, reconstruct(z, cam)


def _outside_listed_cells(scene, v, faces):
    """Points of triangles outside every cell the binning lists them in
    (within its slack of one), just inside the triangle (barycentric 1e-4
    from the vertex that lies out), in `v`'s frame."""
    from reshadow.shadows.ray._heightfield import HEIGHTFIELD_SLACK_PX as slack

    hv = np.c_[v, np.ones(len(v))] @ scene._P
    gx, gy, cell, _ = scene._grid
    out = []
    for axis, g in ((0, gx), (1, gy)):
        x = (hv[:, axis] / hv[:, 2])[faces]
        c0 = np.floor((x.min(1) + slack - g) / cell)
        c1 = np.maximum(c0, np.ceil((x.max(1) - slack - g) / cell) - 1)
        side = g + (c1 + 1) * cell  # the listed cells' high side
        for j in np.flatnonzero(x.max(1) > side):
            w = np.full(3, 1e-4)
            w[int(np.argmax(x[j]))] = 1.0 - 2e-4
            q = w @ v[faces[j]]
            hq = np.append(q, 1.0) @ scene._P
            if hq[axis] / hq[2] > side[j] + 1e-6:
                out.append(q)
    return np.array(out)


def test_binning_slack_drops_no_hit():
    # Triangles the binning leaves out of a cell they reach a hair into
    # (HEIGHTFIELD_SLACK_PX) are still met there: the eye's rays through
    # such points, whose screen path is that one point, hit each one. With
    # no pad in the traversal they are missed: the pad is what finds them.
    import reshadow.shadows.ray._heightfield as hfmod

    cam, mesh = _tilted_plane()
    eye = cam.rays()[0][0, 0]
    # what the slack leaves out, plus rounding, is within the pad
    assert hfmod.HEIGHTFIELD_PAD_PX >= 2 * hfmod.HEIGHTFIELD_SLACK_PX
    for pad, all_hit in ((hfmod.HEIGHTFIELD_PAD_PX, True), (1e-12, False)):
        old, hfmod.HEIGHTFIELD_PAD_PX = hfmod.HEIGHTFIELD_PAD_PX, pad
        try:
            hf = ShadowCaster(mesh, engine="heightfield", camera=cam)
            hf.occluded(eye[None], np.array([[0.0, 0.0, 1.0]]), np.ones(1))
        finally:
            hfmod.HEIGHTFIELD_PAD_PX = old
        v = (mesh.vertices - hf.origin).astype(np.float32).astype(np.float64)
        q = _outside_listed_cells(hf._scene, v, mesh.faces)
        assert len(q) > 50
        d = q + hf.origin - eye
        hit = hf.occluded(np.tile(eye, (len(q), 1)), d, np.full(len(q), 1.001))
        assert hit.all() if all_hit else not hit.all()


def test_binning_slack_lists_a_triangle_in_one_cell():
    # A reconstruction's corner vertices land a hair off the pixel corners,
    # the cells' sides: with the slack each triangle is listed once, without
    # it a large share of them twice (the work each leaf's test does)
    import reshadow.shadows.ray._heightfield as hfmod

    cam, mesh = _tilted_plane()
    v = mesh.vertices.astype(np.float32)
    with_slack = hfmod.HeightfieldScene(v, mesh.faces, camera=cam)
    assert with_slack.n_entries == with_slack.n_triangles == len(mesh.faces)
    old, hfmod.HEIGHTFIELD_SLACK_PX = hfmod.HEIGHTFIELD_SLACK_PX, 0.0
    try:
        exact = hfmod.HeightfieldScene(v, mesh.faces, camera=cam)
    finally:
        hfmod.HEIGHTFIELD_SLACK_PX = old
    assert exact.n_entries > 1.5 * exact.n_triangles


def test_no_gaps_at_shared_vertices_without_a_retry():
    # Rays aimed exactly at the vertices of a flat reconstruction (a light at
    # the eye): the exact watertight test hits every one of them
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=50, width=64, height=48)
    caster = ShadowCaster(reconstruct(np.full((48, 64), 5.0), cam), camera=cam)
    assert caster.backend == "heightfield"
    for offset in (None, (0.5, 0.5)):
        o, d = cam.rays(offset)
        p = (o + d * (10.0 / d[..., 2:3])).reshape(-1, 3)
        hit = caster.occluded(p, -d.reshape(-1, 3), np.full(len(p), 9.0))
        inner = np.zeros((48, 64), bool)
        inner[1:-1, 1:-1] = True  # border rays run along the mesh's own edge
        assert hit.reshape(48, 64)[inner].all()


def test_auto_picks_heightfield_only_with_a_camera(renders):
    mesh, cam = _mesh("ball", renders)
    assert ShadowCaster(mesh, camera=cam).backend == "heightfield"
    assert ShadowCaster(mesh).backend in ("embree_direct", "embree")
    assert ShadowCaster(mesh, engine="embree_direct", camera=cam).backend == (
        "embree_direct"
    )
    with pytest.raises(ValueError, match="needs the `camera`"):
        ShadowCaster(mesh, engine="heightfield")


def test_auto_falls_back_when_a_vertex_is_behind_the_camera(renders):
    from reshadow.surface import Mesh

    mesh, cam = _mesh("ball", renders)
    v = mesh.vertices.copy()
    v[0, 2] = -1.0  # behind the eye
    caster = ShadowCaster(Mesh(v, mesh.faces), camera=cam)
    assert caster.backend in ("embree_direct", "embree")


def test_counts_rays(renders):
    from reshadow._instrument import counting

    mesh, cam = _mesh("ball", renders)
    caster = ShadowCaster(mesh, camera=cam)
    with counting() as c:
        caster.occluded(np.zeros((5, 3)), np.ones((5, 3)), np.ones(5))
    assert c["rays"] == 5


def test_empty_and_degenerate_rays(renders):
    mesh, cam = _mesh("ball", renders)
    caster = ShadowCaster(mesh, camera=cam)
    lo, hi = mesh.bounds
    mid = 0.5 * (lo + hi)
    o = np.tile(mid, (3, 1))
    d = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    assert caster.occluded(o, d, np.array([1.0, 0.0, -1.0])).tolist() == [False] * 3


#: The child process of test_default_reshadow_loads_no_numba: the CLI run in
#: process (its fast exit patched out), then what it loaded.
_CLI_CHILD = """
import os, sys
os._exit = lambda code: None
from oiio_plugins.cli import main
try:
    code = main(sys.argv[1:])
except SystemExit as e:
    code = e.code
print(code, 'numba' in sys.modules,
      'reshadow.shadows.ray._heightfield' in sys.modules)
"""


def test_default_reshadow_loads_no_numba(tmp_path):
    # A default reshadow of files that need no segmentation casts its rays
    # with the heightfield backend (compiled C): the process never imports
    # numba, whose import and kernels cost every process a compiler's start
    import subprocess
    import sys

    from reshadow.io import write_depth_image
    from reshadow.testing import load_scene
    from reshadow.testing.render import render
    from reshadow.testing.scene import EXAMPLE_SCENES

    scene = load_scene(EXAMPLE_SCENES / "ball_over_plane.toml")
    paths = []
    for name, kw in (("a", {"layers": ["ball"]}), ("b", {})):
        img = render(scene, width=96, height=72, supersample=1, **kw)
        img.lights = [light for light in img.lights if light.type != "dome"]
        paths.append(str(tmp_path / f"{name}.exr"))
        write_depth_image(img, paths[-1])
    out = tmp_path / "c.exr"
    args = [*paths, "--reshadow", "--zcomposite", "-o", str(out)]
    res = subprocess.run(
        [sys.executable, "-c", _CLI_CHILD, *args],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["0", "False", "True"], res.stdout + res.stderr
    assert out.exists()
