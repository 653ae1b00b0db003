"""Tests of the ray backends (reshadow.shadows.ray): same answers, no cracks."""

from __future__ import annotations

import numpy as np
import pytest

from reshadow.shadows.ray import BACKENDS, NEEDS_CAMERA, available_backends, get_backend

# Backends for any mesh; the heightfield needs the mesh's camera and has its
# own tests (ray/test_heightfield.py, against Embree)
ENGINES = [e for e in BACKENDS if e in available_backends() and e not in NEEDS_CAMERA]


def grid_mesh(n=6, shift=0.0):
    """An n x n grid of unit squares in the plane z = 5 (+ shift), 2 tris each."""
    ys, xs = np.mgrid[0 : n + 1, 0 : n + 1].astype(float)
    v = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, 5.0)], 1) + shift
    i = np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]
    i = i.ravel()
    f = np.concatenate(
        [np.stack([i, i + 1, i + n + 2], 1), np.stack([i, i + n + 2, i + n + 1], 1)]
    )
    return v, f


def crack_rays(n=6, shift=0.0):
    """Rays from below aimed exactly at vertices, edge midpoints, diagonals."""
    g = np.arange(1, n)
    pts = [(x, y) for x in g for y in g]  # shared vertices
    pts += [(x + 0.5, y) for x in range(n) for y in g]  # horizontal edges
    pts += [(x, y + 0.5) for x in g for y in range(n)]  # vertical edges
    pts += [(x + 0.5, y + 0.5) for x in range(n) for y in range(n)]  # diagonals
    pts += [(x + 0.25, y + 0.25) for x in range(n) for y in range(n)]
    t = np.array([[x, y, 5.0] for x, y in pts]) + shift
    rng = np.random.RandomState(3)
    o = t + np.concatenate(
        [rng.uniform(-2, 2, (len(t), 2)), np.full((len(t), 1), -3.0)], 1
    )
    d = t - o
    return o, d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.mark.parametrize("engine", ENGINES)
def test_one_triangle(engine):
    be = get_backend(engine)
    s = be.build(
        np.array([[-1, -1, 5], [1, -1, 5], [0, 1, 5.0]]), np.array([[0, 1, 2]])
    )
    o = np.zeros((3, 3))
    d = np.array([[0, 0, 1], [0, 1, 0], [0, 0, 1.0]])
    assert s.occluded(o, d, np.array([10, 10, 4.0])).tolist() == [True, False, False]
    t, prim = s.intersect(o, d)
    assert t[0] == pytest.approx(5.0) and prim.tolist() == [0, -1, 0]


@pytest.mark.parametrize("engine", ENGINES)
def test_empty_scene(engine):
    s = get_backend(engine).build(np.zeros((0, 3)), np.zeros((0, 3), int))
    assert not s.occluded(np.zeros((2, 3)), np.ones((2, 3)), 1.0).any()


@pytest.mark.parametrize("engine", ENGINES)
def test_no_cracks_at_shared_edges_and_vertices(engine):
    v, f = grid_mesh()
    o, d = crack_rays()
    s = get_backend(engine).build(v, f)
    assert s.occluded(o, d, np.full(len(o), 10.0)).all()


@pytest.mark.parametrize("engine", ENGINES)
def test_no_cracks_far_from_origin(engine):
    from reshadow.shadows.caster import ShadowCaster
    from reshadow.surface import Mesh

    v, f = grid_mesh(shift=1e5)
    o, d = crack_rays(shift=1e5)
    caster = ShadowCaster(Mesh(v, f), engine=engine)
    assert caster.occluded(o, d, np.full(len(o), 10.0)).all()


@pytest.mark.parametrize("engine", ENGINES)
def test_backends_agree(engine, rng):
    v = rng.uniform(-1, 1, (60, 3)) + [0, 0, 4]
    f = rng.randint(0, 60, (40, 3))
    o = rng.uniform(-0.5, 0.5, (500, 3))
    d = rng.normal(size=(500, 3)) + [0, 0, 3]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ref = get_backend("embree").build(v, f)
    s = get_backend(engine).build(v, f)
    assert (s.occluded(o, d, 8.0) == ref.occluded(o, d, 8.0)).mean() > 0.995
    t1, _ = s.intersect(o, d)
    t0, _ = ref.intersect(o, d)
    hit = np.isfinite(t0) & np.isfinite(t1)
    assert np.allclose(t1[hit], t0[hit], rtol=1e-5)


def test_unknown_engine():
    with pytest.raises(ValueError, match="`engine` must be one of"):
        get_backend("optix")


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("offset", [None, (0.5, 0.5)], ids=["middle", "corner"])
def test_no_gaps_at_shared_vertices_of_a_flat_fan(engine, offset):
    # Rays aimed exactly at the vertices of a flat reconstruction (what a
    # light at the eye does to every shadow ray): Embree's robust mode alone
    # lets some of them through the four-triangle fans (76 of 2852 at the
    # middle vertices here); the retry closes every gap
    from reshadow.camera import Camera
    from reshadow.shadows.caster import ShadowCaster
    from reshadow.surface import reconstruct

    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=50, width=64, height=48)
    caster = ShadowCaster(reconstruct(np.full((48, 64), 5.0), cam), engine=engine)
    o, d = cam.rays(offset)
    p = (o + d * (10.0 / d[..., 2:3])).reshape(-1, 3)
    hit = caster.occluded(p, -d.reshape(-1, 3), np.full(len(p), 9.0))
    inner = np.zeros((48, 64), bool)
    inner[1:-1, 1:-1] = True  # border rays run along the mesh's own edge
    assert hit.reshape(48, 64)[inner].all()


@pytest.mark.parametrize("engine", ENGINES)
def test_retry_adds_no_false_hits(engine, rng):
    # Rays that pass the caster's box but miss the caster stay misses
    v, f = grid_mesh()
    s = get_backend(engine).build(v, f)
    o = rng.uniform(0, 6, (400, 3)) + [0, 0, 6.0]  # above the grid (z = 5)
    d = rng.normal(size=(400, 3))
    d[:, 2] = np.abs(d[:, 2])  # away from it
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    assert not s.occluded(o, d, 10.0).any()
    # Just past the grid's outer edge (x = 6): still misses
    o = np.tile([6.0 + 1e-3, 3.0, 8.0], (50, 1))
    assert not s.occluded(o, np.tile([0, 0, -1.0], (50, 1)), 10.0).any()
