"""The one-pass front kernel and the silhouette-edge kernel against the
array code they replace (tests mirror reshadow/surface/_kernels.py)."""

import numpy as np
import pytest

from reshadow._constants import DEGENERATE_AREA_REL
from reshadow.camera import Camera
from reshadow.surface._kernels import boundary_edges, centre_front
from reshadow.surface.front import _centre_grid, _compact, _faces, _gather, _shift


def _grid(seed, h=9, w=11, holes=0.2, nlabels=3):
    rng = np.random.default_rng(seed)
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=w, height=h)
    z = rng.uniform(4.0, 6.0, (h, w))
    z[rng.random((h, w)) < holes] = np.inf
    # Flat patches make degenerate triangles (collinear corners) too
    z[: h // 3, : w // 3] = 5.0
    labels = rng.integers(0, nlabels, (h, w))
    return cam, z, labels


def _array_front(points, valid, labels, cam, z):
    vertices, cid, mid, ok = _centre_grid(points, valid, labels, cam, False, z)
    keep = _faces(vertices, cid, mid, ok)
    faces = _gather(cid, mid, keep)
    v, f = _compact(vertices, faces)
    return v, f, keep


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("labelled", [False, True])
def test_centre_front_is_the_compacted_grid(seed, labelled):
    cam, z, labels = _grid(seed)
    points = cam.points(z)
    valid = np.isfinite(z)
    lab = labels if labelled else None
    v, f, cid, mid, keep = centre_front(points, valid, lab, DEGENERATE_AREA_REL)
    rv, rf, rkeep = _array_front(points, valid, lab, cam, z)
    np.testing.assert_array_equal(keep, rkeep)
    np.testing.assert_array_equal(v, rv)  # the same doubles, same order
    np.testing.assert_array_equal(f, rf)
    # The id grids name exactly the faces' vertices
    for k in range(4):
        kept = keep[..., k]
        assert (cid[..., k][kept] >= 0).all() and (
            cid[..., (k + 1) % 4][kept] >= 0
        ).all()
    assert (mid[keep.any(-1)] >= 0).all()
    assert (cid[~valid] == -1).all() and (mid[~keep.any(-1)] == -1).all()
    # Without the id grids (a surface with no back): the same mesh
    v2, f2, *grids = centre_front(points, valid, lab, DEGENERATE_AREA_REL,
                                  grids=False)  # fmt: skip
    assert grids == [None, None, None]
    np.testing.assert_array_equal(v2, v)
    np.testing.assert_array_equal(f2, f)


def test_centre_front_of_nothing():
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=3, height=2)
    z = np.full((2, 3), np.inf)
    v, f, cid, mid, keep = centre_front(cam.points(z), np.isfinite(z), None, 1e-9)
    assert v.shape == (0, 3) and f.shape == (0, 3) and not keep.any()
    assert (cid == -1).all() and (mid == -1).all()


def test_centre_front_of_one_pixel():
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=1, height=1)
    z = np.full((1, 1), 5.0)
    v, f, cid, mid, keep = centre_front(cam.points(z), np.isfinite(z), None, 1e-9)
    # Four corners, each the pixel's own point: every triangle collapses
    assert len(f) == 0 and len(v) == 0


def _array_boundary_edges(cid, mid, sel):
    tri = np.empty(cid.shape + (3,), np.int64)
    for k in range(4):
        tri[..., k, 0], tri[..., k, 1], tri[..., k, 2] = (
            cid[..., k], cid[..., (k + 1) % 4], mid,
        )  # fmt: skip
    edges = []
    for k, (dr, dc) in {0: (-1, 0), 1: (0, 1), 2: (1, 0), 3: (0, -1)}.items():
        j = (k + 2) % 4
        nb_tri = _shift(tri[..., j, :2], dr, dc, -1)
        nb_keep = _shift(sel[..., j], dr, dc, False)
        shared = (
            nb_keep
            & (nb_tri[..., 0] == tri[..., k, 1])
            & (nb_tri[..., 1] == tri[..., k, 0])
        )
        edges.append(tri[..., k, :2][sel[..., k] & ~shared])
    for k in range(4):
        p = (k - 1) % 4
        b = sel[..., k] & ~sel[..., p]
        edges.append(np.stack([tri[..., k, 2][b], tri[..., k, 0][b]], -1))
        b = sel[..., p] & ~sel[..., k]
        edges.append(np.stack([tri[..., p, 1][b], tri[..., p, 2][b]], -1))
    return np.concatenate(edges)


@pytest.mark.parametrize("seed", range(6))
def test_boundary_edges_are_the_unshared_edges(seed):
    cam, z, labels = _grid(seed, h=13, w=10)
    points = cam.points(z)
    _, f, cid, mid, keep = centre_front(
        points, np.isfinite(z), labels, DEGENERATE_AREA_REL
    )
    # A selection that drops some cells, as a segment's twin flag does
    sel = keep & (np.random.default_rng(seed).random(keep.shape[:2]) < 0.7)[..., None]
    e = boundary_edges(cid, mid, sel)
    np.testing.assert_array_equal(e, _array_boundary_edges(cid, mid, sel))
    # Each directed edge of the selected faces appears once, and it is a
    # boundary edge exactly when its reverse is not an edge of them too
    faces = f[sel[keep]]
    directed = {tuple(x) for t in faces for x in ((t[0], t[1]), (t[1], t[2]),
                                                  (t[2], t[0]))}  # fmt: skip
    expect = {d for d in directed if d[::-1] not in directed}
    assert {tuple(x) for x in e} == expect and len(e) == len(expect)


def test_boundary_edges_of_nothing():
    cid = np.full((2, 3, 4), -1, np.int64)
    mid = np.full((2, 3), -1, np.int64)
    assert boundary_edges(cid, mid, np.zeros((2, 3, 4), bool)).shape == (0, 2)
