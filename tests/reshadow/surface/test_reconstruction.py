"""Tests of reshadow.surface: the thesis' four-triangles-per-pixel mesh."""

from __future__ import annotations

import numpy as np
import pytest

from reshadow._constants import DEGENERATE_AREA_REL
from reshadow.camera import Camera
from reshadow.surface import Mesh, reconstruct, segments


def cam(w, h, sampling="center", **kw):
    return Camera.look_at(
        (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), fov=40, width=w, height=h,
        sampling=sampling, **kw,
    )  # fmt: skip


def reference_faces(depth, camera):
    """Literal per-pixel reading of thesis 4.1.2 (centre sampling), as points."""
    h, w = depth.shape
    p = camera.points(np.where(np.isfinite(depth), depth, np.inf))
    ok = np.isfinite(depth)
    out = []
    for r in range(h):
        for c in range(w):
            if not ok[r, c]:
                continue
            corners = []
            for dr, dc in ((0, 0), (0, 1), (1, 1), (1, 0)):
                around = [
                    p[rr, cc]
                    for rr in (r + dr - 1, r + dr)
                    for cc in (c + dc - 1, c + dc)
                    if 0 <= rr < h and 0 <= cc < w and ok[rr, cc]
                ]
                corners.append(np.mean(around, axis=0))
            for k in range(4):
                tri = np.array([corners[k], corners[(k + 1) % 4], p[r, c]])
                u, v = tri[0] - tri[2], tri[1] - tri[2]
                area2 = np.linalg.norm(np.cross(u, v))
                edge2 = max(u @ u, v @ v, (u - v) @ (u - v))
                if area2 > DEGENERATE_AREA_REL * edge2:
                    out.append(tri)
    return out


def canon(tris):
    return sorted(tuple(np.round(t, 9).ravel()) for t in tris)


def test_two_by_two_hand_count():
    # Border corners collapse onto pixel centres: two triangles per pixel
    m = reconstruct(np.full((2, 2), 5.0), cam(2, 2))
    assert len(m.faces) == 8
    assert m.faces.dtype == np.int32 and m.vertices.dtype == np.float64


@pytest.mark.parametrize("null", [np.inf, np.nan])
def test_counts_with_nulls_match_thesis_reading(null, rng):
    z = 4.0 + rng.rand(5, 6)
    z[1, 2] = null
    z[3, 0] = null
    z[4, 5] = null
    c = cam(6, 5)
    m = reconstruct(z, c)
    ref = reference_faces(np.where(np.isnan(z), np.inf, z), c)
    assert len(m.faces) == len(ref)
    assert canon(m.vertices[m.faces]) == canon(ref)


def test_corner_is_mean_of_surrounding_points():
    z = np.array([[4.0, 5.0], [6.0, 7.0]])
    c = cam(2, 2)
    m = reconstruct(z, c)
    mean = c.points(z).reshape(-1, 3).mean(0)
    assert np.min(np.abs(m.vertices - mean).max(1)) < 1e-12


def test_corner_sampling_counts_and_extrapolate():
    c = cam(3, 2, "corner")
    z = np.full((2, 3), 5.0)
    assert len(reconstruct(z, c).faces) == 8
    z[0, 0] = np.inf
    # The cell with the null corner keeps only the two triangles without it
    assert len(reconstruct(z, c).faces) == 6
    m = reconstruct(z, c, extrapolate=True)
    assert len(m.faces) == 8
    # The flange lies on the null corner's own ray at the cell's middle depth
    o, d = c.rays()
    mid_depth = 5.0
    flange = o[0, 0] + d[0, 0] * (mid_depth / d[0, 0, 2])
    assert np.min(np.abs(m.vertices - flange).max(1)) < 1e-9


def test_extrapolate_centre_covers_whole_pixels():
    c = cam(3, 2)
    z = np.full((2, 3), 5.0)
    plain = reconstruct(z, c)
    ext = reconstruct(z, c, extrapolate=True)
    assert len(ext.faces) == 24 > len(plain.faces)
    # Outline at the pixel edges: the image's corner rays at depth 5
    o, d = c.ndc_rays(np.array([[0.0, 0.0], [1.0, 1.0]]))
    lo = np.minimum(*(o + d * (5.0 / d[:, 2:3])))
    assert np.allclose(ext.bounds[0], lo)


def test_labels_keep_regions_apart(step_depth):
    c = cam(16, 16)
    labels = (step_depth < 5).astype(int)
    m = reconstruct(step_depth, c, labels=labels)
    zs = np.unique(np.round(m.vertices[:, 2], 9))
    # Corners averaged over one label only: no vertex between the two depths
    assert set(zs) <= {1.0, 10.0}
    unl = reconstruct(step_depth, c)
    assert np.any((unl.vertices[:, 2] > 1.0 + 1e-9) & (unl.vertices[:, 2] < 10 - 1e-9))


def test_labels_corner_sampling(step_depth):
    c = cam(16, 16, "corner")
    labels = (step_depth < 5).astype(int)
    m = reconstruct(step_depth, c, labels=labels)
    fz = m.vertices[m.faces][..., 2]
    assert np.all(np.ptp(fz, axis=1) < 1e-9)


def test_mask_restricts():
    z = np.full((4, 4), 5.0)
    mask = np.zeros((4, 4), bool)
    mask[:2, :2] = True
    assert len(reconstruct(z, cam(4, 4), mask=mask).faces) == 8


def test_degenerate_removed_no_nan_normals(rng):
    # Depth 0 in a pinhole camera: every point is the eye
    assert reconstruct(np.zeros((3, 3)), cam(3, 3)).is_empty
    m = reconstruct(1.0 + rng.rand(8, 8), cam(8, 8))
    assert np.isfinite(m.face_normals).all()
    # Collinear: a plane seen exactly edge-on by an orthographic-like row
    z = np.full((1, 5), 3.0)
    assert reconstruct(z, cam(5, 1)).is_empty


def test_empty_and_export(tmp_path):
    assert Mesh.empty().is_empty and Mesh.empty().bounds is None
    m = reconstruct(np.full((3, 3), 2.0), cam(3, 3))
    for ext in ("ply", "obj", "glb"):
        path = tmp_path / f"m.{ext}"
        m.export(path)
        assert path.stat().st_size > 0
    import trimesh

    back = trimesh.load(tmp_path / "m.ply", process=False)
    assert len(back.faces) == len(m.faces)
    assert not list(tmp_path.glob(".m.*"))


def test_validation():
    with pytest.raises(ValueError, match="expected"):
        reconstruct(np.ones((3, 4)), cam(3, 3))
    with pytest.raises(ValueError, match="`mask` must have shape"):
        reconstruct(np.ones((3, 3)), cam(3, 3), mask=np.ones((2, 2), bool))
    with pytest.raises(TypeError, match="`labels` must be an integer"):
        reconstruct(np.ones((3, 3)), cam(3, 3), labels=np.ones((3, 3)))
    with pytest.raises(ValueError, match="`back` must be one of"):
        reconstruct(np.ones((3, 3)), cam(3, 3), back="twin")
    with pytest.raises(ValueError, match="negative"):
        reconstruct(-np.ones((3, 3)), cam(3, 3))


def sphere_depth(c, centre=(0.0, 0.0, 6.0), radius=1.5):
    o, d = c.rays()
    oc = o - np.asarray(centre)
    b = (oc * d).sum(-1)
    disc = b * b - ((oc * oc).sum(-1) - radius**2)
    t = -b - np.sqrt(np.where(disc > 0, disc, np.nan))
    return np.where(disc > 0, t * d[..., 2], np.inf)


@pytest.mark.parametrize("back", ["mirror", "auto"])
def test_pinhole_mirror_reaches_the_sphere_back(back):
    # Seen from 6 units, a radius-1.5 sphere's outline lies 0.375 in front of
    # its centre: a mirror about the outline's plane would end at 6.75; the
    # chords' midpoints (the centre's projection on each ray) give the back,
    # less the bias of the outline's pixel centres (0.16 at 80 px)
    c = cam(80, 80)
    m = reconstruct(sphere_depth(c), c, back=back)
    assert abs(m.vertices[:, 2].max() - 7.5) < 0.2
    # and no back vertex leaves the sphere
    r = np.linalg.norm(m.vertices - np.array([0.0, 0.0, 6.0]), axis=1)
    assert np.all(r < 1.5 * 1.01)


def test_mirror_closes_ball_not_background():
    c = cam(40, 40)
    z = sphere_depth(c)
    front = reconstruct(z, c)
    closed = reconstruct(z, c, back="mirror")
    assert len(closed.faces) > 2 * len(front.faces)
    # The back reaches behind the silhouette, about one radius
    assert closed.bounds[1, 2] > front.bounds[1, 2] + 1.0
    # Closed: every ray from the ball's centre meets the surface
    pytest.importorskip("embreex")
    from reshadow.shadows.caster import ShadowCaster

    d = np.random.RandomState(5).normal(size=(500, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.tile([0.0, 0.0, 6.0], (500, 1))
    assert ShadowCaster(closed).occluded(o, d, np.full(500, 10.0)).all()
    assert not ShadowCaster(front).occluded(o, d, np.full(500, 10.0)).all()
    # A plane filling the frame is background: no twin
    plane = np.full((20, 20), 5.0)
    assert len(reconstruct(plane, cam(20, 20), back="mirror").faces) == len(
        reconstruct(plane, cam(20, 20)).faces
    )


def test_segments_by_label():
    v = np.ones((3, 4), bool)
    lab = np.array([[0, 0, 1, 1]] * 3)
    assert segments(v).max() == 1
    assert segments(v, lab).max() == 2


@pytest.mark.slow
def test_1080p_builds():
    c = cam(1920, 1080)
    m = reconstruct(np.full((1080, 1920), 5.0), c)
    assert len(m.faces) > 8_000_000


def box_depths(c, centre=(0.0, 0.0, 6.0), half=(1.0, 0.7, 0.8), angles=(30, 35)):
    """Planar depth of an oriented box's front and of its far side, per pixel."""
    ax, ay = np.radians(angles)
    rx = np.array(
        [[1, 0, 0], [0, np.cos(ax), -np.sin(ax)], [0, np.sin(ax), np.cos(ax)]]
    )
    ry = np.array(
        [[np.cos(ay), 0, np.sin(ay)], [0, 1, 0], [-np.sin(ay), 0, np.cos(ay)]]
    )
    axes = (ry @ rx).T  # rows: the box's unit axes
    o, d = c.rays()
    oc = (o - np.asarray(centre)) @ axes.T
    dd = d @ axes.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-np.asarray(half) - oc) / dd
        t2 = (np.asarray(half) - oc) / dd
    tn = np.minimum(t1, t2).max(-1)
    tf = np.maximum(t1, t2).min(-1)
    hit = tf > np.maximum(tn, 0)
    zf = np.where(hit, tn * d[..., 2], np.inf)
    zb = np.where(hit, tf * d[..., 2], np.inf)
    return zf, zb


def far_depth(mesh, c):
    """Planar depth of the farthest surface of `mesh` on each pixel ray."""
    pytest.importorskip("embreex")
    from reshadow.shadows.ray import get_backend

    s = get_backend("auto").build(mesh.vertices, mesh.faces)
    o, d = c.rays()
    far = (o + 100.0 * d).reshape(-1, 3)
    t, _ = s.intersect(far, -d.reshape(-1, 3))
    z = far[:, 2] - t * d.reshape(-1, 3)[:, 2]
    return np.where(np.isfinite(t), z, np.nan).reshape(c.shape)


def inner_pixels(z, margin=2):
    """Pixels at least `margin` pixels inside the finite region of `z`."""
    import cv2

    ok = np.isfinite(z).astype(np.uint8)
    return cv2.erode(ok, np.ones((2 * margin + 1,) * 2, np.uint8)).astype(bool)


def test_slab_recovers_a_box():
    c = cam(64, 48)
    zf, zb = box_depths(c)
    inside = inner_pixels(zf)
    err = {}
    for back in ("slab", "auto", "mirror"):
        m = reconstruct(zf, c, back=back)
        err[back] = np.nanmedian(np.abs(far_depth(m, c) - zb)[inside])
    # The slabs of the three visible faces are the box itself
    assert err["slab"] < 0.02 and err["auto"] == err["slab"]
    # The mirror about the outline puts the back elsewhere (what 'auto' avoids)
    assert err["mirror"] > 5 * err["slab"]


def test_auto_mirrors_curved_segments():
    c = cam(40, 40)
    z = sphere_depth(c)
    auto = reconstruct(z, c, back="auto")
    mirror = reconstruct(z, c, back="mirror")
    assert np.array_equal(auto.faces, mirror.faces)
    assert np.allclose(auto.vertices, mirror.vertices)


@pytest.mark.parametrize("back", ["mirror", "slab"])
def test_flat_square_gets_no_back(back):
    # A square facing the camera, well inside the frame: no thickness, and no
    # reversed copy of its faces either
    z = np.full((24, 24), np.inf)
    z[6:18, 5:19] = 4.0
    c = cam(24, 24)
    front = reconstruct(z, c)
    closed = reconstruct(z, c, back=back)
    assert len(closed.faces) == len(front.faces)


@pytest.mark.parametrize("back", ["mirror", "slab", "auto"])
def test_face_on_card_stays_a_card(back):
    # 12 x 14 pixels facing the camera: nothing in the image says how deep
    # it is, and no completion guesses (a thin card seen face-on)
    z = np.full((24, 24), np.inf)
    z[6:18, 5:19] = 4.0
    c = cam(24, 24)
    closed = reconstruct(z, c, back=back)
    assert np.allclose(closed.vertices[:, 2], 4.0, rtol=1e-9)
    assert len(closed.faces) == len(reconstruct(z, c).faces)


@pytest.mark.parametrize("back", ["slab", "auto"])
def test_thickness_gives_a_flat_facet_its_depth(back):
    # The contract's reshadow:thickness: the facet becomes a slab that deep
    z = np.full((24, 24), np.inf)
    z[6:18, 5:19] = 4.0
    c = cam(24, 24)
    closed = reconstruct(z, c, back=back, thickness=0.75)
    assert np.isclose(closed.vertices[:, 2].max(), 4.75, rtol=1e-9)
    assert np.isclose(closed.vertices[:, 2].min(), 4.0, rtol=1e-9)
    assert np.allclose(
        reconstruct(z, c, back="none", thickness=0.75).vertices[:, 2], 4.0
    )


def test_thickness_seen_through_completed_pixels():
    # The same square of which the right half is a completion behind an
    # occluder: the thickness applies to the whole facet
    z = np.full((24, 24), np.inf)
    z[4:20, 5:19] = 4.0
    seen = np.zeros(z.shape, bool)
    seen[4:20, 5:10] = True
    c = cam(24, 24)
    closed = reconstruct(z, c, back="auto", seen=seen, thickness=0.5)
    assert np.isclose(closed.vertices[:, 2].max(), 4.5, rtol=1e-9)


@pytest.mark.parametrize("back", ["mirror", "slab", "auto"])
def test_zback_places_the_back(back):
    # A ball's exit depths, as a deep renderer writes them (Zback): the back
    # vertices lie on them, whatever the completion would have guessed
    c = cam(64, 48)
    z = sphere_depth(c, centre=(0.0, 0.0, 6.0), radius=1.2)
    o, d = c.rays()
    # the far intersection of each pixel ray with the ball (planar depth)
    f = o - np.array([0.0, 0.0, 6.0])
    b = -(f * d).sum(-1)
    disc = b * b - ((f * f).sum(-1) - 1.2**2)
    with np.errstate(invalid="ignore"):
        zb = np.where(np.isfinite(z), (b + np.sqrt(disc)) * d[..., 2], np.inf)
    mesh = reconstruct(z, c, back=back, zback=zb)
    deepest = np.nanmax(zb[np.isfinite(zb)])
    assert np.isclose(mesh.vertices[:, 2].max(), deepest, rtol=1e-3)
    # unknown (inf, or not beyond Z) everywhere: the completion's own guess
    guess = reconstruct(z, c, back=back)
    same = reconstruct(z, c, back=back, zback=np.where(np.isfinite(z), z, np.inf))
    np.testing.assert_array_equal(same.vertices, guess.vertices)


def test_zback_shape_is_checked():
    c = cam(24, 24)
    z = np.full((24, 24), 4.0)
    with pytest.raises(ValueError, match="`zback` has shape"):
        reconstruct(z, c, back="auto", zback=np.ones((3, 3)))
    # also when the object covers part of the frame (reconstructed in the
    # window round it: the check comes before the crop)
    z[:8] = np.inf
    for bad in (np.ones((30, 40)), np.ones(24)):
        with pytest.raises(ValueError, match="`zback` has shape"):
            reconstruct(z, c, back="auto", zback=bad)


def test_auto_leaves_oblique_flat_facet_flat():
    # A wall x - 0.5 z = -1 seen obliquely (normal 63 degrees off the view
    # axis), off the frame's border: no depth prior, no back
    c = cam(32, 32)
    o, d = c.rays()
    t = -1.0 / (d[..., 0] - 0.5 * d[..., 2])
    z = np.where(t > 0, t * d[..., 2], np.inf)
    z[:3] = z[-3:] = z[:, :3] = z[:, -3:] = np.inf
    z[z > 20] = np.inf
    assert np.isfinite(z).sum() > 100
    front = reconstruct(z, c)
    closed = reconstruct(z, c, back="auto")
    assert len(closed.faces) == len(front.faces)


@pytest.mark.parametrize("back", ["mirror", "slab", "auto"])
def test_back_depth_bounded(back):
    # No back vertex deeper than 2 zmax - zmin of its segment (the bound that
    # shadow-volume culling relies on), for a box, a ball and both at once
    c = cam(64, 48)
    zf, _ = box_depths(c, centre=(-1.2, 0.0, 7.0))
    zs = sphere_depth(c, centre=(1.6, 0.3, 5.0), radius=1.0)
    for z in (zf, zs, np.fmin(zf, zs)):
        m = reconstruct(z, c, back=back)
        zz = z[np.isfinite(z)]
        assert m.vertices[:, 2].max() <= 2 * zz.max() - zz.min() + 1e-9


@pytest.mark.parametrize("back", ["mirror", "slab", "auto"])
def test_background_plane_gets_no_back(back, camera, plane_depth):
    # The ground plane fills the bottom of the frame: background, no twin
    front = reconstruct(plane_depth, camera)
    assert len(reconstruct(plane_depth, camera, back=back).faces) == len(front.faces)
