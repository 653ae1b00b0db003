"""Tests for segmentation.canny_depth: Canny depth edges and edge classes."""

from __future__ import annotations

import numpy as np
import pytest
from _seg_scenes import eye_camera, raycast, sphere_on_plane
from _strategies import depths_with_sentinels
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from reshadow.camera import Camera
from reshadow.io import dequantize_depth, quantize_depth
from segmentation import EdgeClass, classify_edges, depth_edges, jump_excess

OCC, OCD, CRE, NAN = (
    EdgeClass.OCCLUDING,
    EdgeClass.OCCLUDED,
    EdgeClass.HIGH_CURVATURE,
    EdgeClass.NAN_BOUNDARY,
)


def _two_steps(near_left: float, step: float) -> np.ndarray:
    """A 12x16 depth: `near_left` on the left half, `near_left + step` right."""
    z = np.full((12, 16), near_left, np.float32)
    z[:, 8:] += step
    return z


# -- relative thresholds -------------------------------------------------------


def test_one_cm_at_one_metre_equals_ten_cm_at_ten_metres():
    kw = dict(low=0.005, high=0.008)  # a 1 % step is above both
    e1 = depth_edges(_two_steps(1.0, 0.01), **kw)
    e10 = depth_edges(_two_steps(10.0, 0.1), **kw)
    assert e1.any()
    np.testing.assert_array_equal(e1, e10)
    # The step is found on both of its sides, nowhere else
    assert set(np.nonzero(e1)[1]) == {7, 8}


def test_same_absolute_step_farther_away_is_weaker():
    # Relative, not absolute: 1 cm at 10 m is a 0.1 % jump, not an edge
    kw = dict(low=0.005, high=0.008)
    assert depth_edges(_two_steps(1.0, 0.01), **kw).any()
    assert not depth_edges(_two_steps(10.0, 0.01), **kw).any()


def test_default_thresholds_find_a_five_percent_jump_not_a_one_percent_one():
    assert depth_edges(_two_steps(5.0, 0.25)).any()
    assert not depth_edges(_two_steps(5.0, 0.05)).any()


def test_slope_is_not_an_edge_even_when_steep():
    # A plane at a grazing angle: 8 % deeper per pixel, but no jump
    z = (2.0 * 1.08 ** np.arange(20))[None, :].repeat(10, 0).astype(np.float32)
    assert not depth_edges(z).any()
    # ...where the plain ratio test calls every pixel an edge
    assert depth_edges(z, method="ratio").all()


def test_jump_on_a_slope_is_found():
    z = (2.0 * 1.05 ** np.arange(20))[None, :].repeat(10, 0)
    z[:, 10:] *= 1.2
    e = depth_edges(z.astype(np.float32))
    assert set(np.nonzero(e)[1]) == {9, 10}


def test_jump_excess_is_zero_on_planes_and_the_jump_on_steps():
    dx, ex, dy, ey = jump_excess(_two_steps(2.0, 2.0))
    assert dx.shape == (12, 15) and dy.shape == (11, 16)
    np.testing.assert_allclose(ex[:, 7], np.log(2.0), rtol=1e-5)
    assert np.all(ex[:, np.arange(15) != 7] <= 0)
    assert np.all(ey == 0)


# -- classes -----------------------------------------------------------------------


@pytest.mark.parametrize("use_camera", [True, False])
def test_prism_ridge_is_high_curvature_not_a_jump(use_camera):
    cam = eye_camera()
    z, _ = raycast(cam, [("ridge", (5.0, 0.8))])
    cls = classify_edges(z, camera=cam if use_camera else None)
    assert not np.isin(cls, (OCC, OCD)).any()
    cols = np.nonzero(cls == CRE)[1]
    # Every row has its ridge pixel, at the ridge (between columns 31 and 32)
    assert len(cols) == z.shape[0]
    assert set(cols) <= {31, 32}


def test_valley_crease_is_high_curvature():
    cam = eye_camera()
    z, _ = raycast(cam, [("ridge", (5.0, -0.5))])
    cls = classify_edges(z, camera=cam)
    assert np.count_nonzero(cls == CRE) == z.shape[0]
    assert not np.isin(cls, (OCC, OCD)).any()


def test_gentle_crease_below_the_angle_is_not_marked():
    cam = eye_camera()
    z, _ = raycast(cam, [("ridge", (5.0, 0.05))])  # turns ~6 degrees
    assert not (classify_edges(z, camera=cam) == CRE).any()
    assert (classify_edges(z, camera=cam, crease_angle=3.0) == CRE).any()


def test_sphere_in_front_of_plane_occluding_and_occluded_sides():
    cam, z, ids = sphere_on_plane()
    cls = classify_edges(z, camera=cam)
    occ, ocd = cls == OCC, cls == OCD
    # The whole silhouette is found: every sphere pixel with a plane
    # 4-neighbour is OCCLUDING...
    sphere = ids == 1
    border = np.zeros_like(sphere)
    border[:, :-1] |= sphere[:, :-1] & ~sphere[:, 1:]
    border[:, 1:] |= sphere[:, 1:] & ~sphere[:, :-1]
    border[:-1] |= sphere[:-1] & ~sphere[1:]
    border[1:] |= sphere[1:] & ~sphere[:-1]
    assert np.all(occ[border])
    # ...occluding pixels are sphere, occluded ones plane, nothing else jumps
    assert np.all(ids[occ] == 1)
    assert np.all(ids[ocd] == 2)
    # Every occluding pixel faces an occluded one across its jump
    pad = np.pad(ocd, 1)
    facing = pad[:-2, 1:-1] | pad[2:, 1:-1] | pad[1:-1, :-2] | pad[1:-1, 2:]
    assert np.all(facing[occ])
    # No crease on a smooth sphere or a plane
    assert not (cls == CRE).any()


def test_nan_and_inf_give_nan_boundary_neighbours():
    cam = eye_camera(32, 24)
    z, _ = raycast(cam, [("plane", ((0, 0, 6.0), (0.0, 0.2, 1.0)))])
    z[5:9, 5:9] = np.inf
    z[15, 20] = np.nan
    cls = classify_edges(z, camera=cam)
    holes = ~np.isfinite(z)
    ring = np.zeros_like(holes)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            ring |= np.roll(np.roll(holes, dr, 0), dc, 1)
    ring &= ~holes
    assert np.all(cls[ring] == NAN)
    assert np.all(cls[~ring] == EdgeClass.NONE)
    # No edge is invented across the holes
    assert not depth_edges(z).any()


def test_zero_depth_is_no_depth():
    z = np.full((6, 6), 3.0, np.float32)
    z[2, 2] = 0.0
    cls = classify_edges(z)
    assert cls[2, 2] == EdgeClass.NONE
    assert cls[1, 1] == NAN


def test_image_border_is_not_a_nan_boundary():
    cls = classify_edges(np.full((5, 7), 2.0, np.float32))
    assert not cls.any()


@settings(max_examples=60, deadline=None)
@given(
    hnp.arrays(
        np.float32,
        hnp.array_shapes(min_dims=2, max_dims=2, min_side=1, max_side=12),
        elements=depths_with_sentinels(1e6),
    )
)
def test_any_depth_with_nan_inf_never_raises(z):
    e = depth_edges(z)
    cls = classify_edges(z)
    assert e.shape == z.shape and e.dtype == bool
    assert cls.shape == z.shape and cls.dtype == np.uint8
    nodepth = ~(np.isfinite(z) & (z > 0))
    assert not e[nodepth].any()
    assert np.all(cls[nodepth] == 0)
    assert set(np.unique(cls)) <= {0, 1, 2, 3, 4}


# -- stability ---------------------------------------------------------------------


def test_scaling_the_scene_by_1000_changes_nothing():
    cam, z, _ = sphere_on_plane()
    base = classify_edges(z, camera=cam)
    np.testing.assert_array_equal(classify_edges(z * 1000, camera=cam), base)
    np.testing.assert_array_equal(depth_edges(z * 1000), depth_edges(z))


def test_moving_the_world_1000_units_changes_nothing():
    # The scene and its camera moved together 1000 units in every world axis:
    # the camera-space points, and so the edges and creases, are the same.
    cam, z, _ = sphere_on_plane()
    z2, _ = raycast(cam, [("ridge", (5.0, 0.8))])
    t = np.eye(4)
    t[3, :3] = 1000.0  # row vectors: p_world' = p_world @ t
    inv = np.linalg.inv(t)
    moved = Camera(
        inv @ cam.world_to_camera, inv @ cam.world_to_ndc, cam.width, cam.height
    )
    for depth in (z, z2):
        np.testing.assert_array_equal(
            classify_edges(depth, camera=moved), classify_edges(depth, camera=cam)
        )


def test_16_bit_quantized_depth_gives_the_same_edges():
    cam, z, _ = sphere_on_plane(eye_camera(128, 96))
    v, zmin, zmax = quantize_depth(z, 2)
    zq = dequantize_depth(v, 2, zmin, zmax)
    e, eq = depth_edges(z), depth_edges(zq)
    # One quantization step (1.5e-5 relative here) moves at most a few edge
    # pixels, and never more than one pixel away
    diff = np.count_nonzero(e ^ eq)
    assert diff <= 0.02 * np.count_nonzero(e)
    import cv2

    for a, b in ((e, eq), (eq, e)):
        dist = cv2.distanceTransform((~b).astype(np.uint8), cv2.DIST_L2, 3)
        assert dist[a].max() <= 1.0


def test_float16_depth_gives_the_same_edges():
    cam, z, _ = sphere_on_plane()
    e = depth_edges(z)
    assert np.count_nonzero(e ^ depth_edges(z.astype(np.float16))) <= 0.02 * e.sum()


def test_sigma_smooths_noise_away():
    rng = np.random.RandomState(7)
    cam, z, _ = sphere_on_plane()
    noisy = z * np.exp(rng.normal(0, 0.015, z.shape)).astype(np.float32)
    raw = depth_edges(noisy)
    smooth = depth_edges(noisy, sigma=1.5)
    clean = depth_edges(z)
    assert np.count_nonzero(raw & ~clean) > 10 * np.count_nonzero(smooth & ~clean)
    # ...and keeps the jumps where they are
    assert np.count_nonzero(clean & ~smooth) <= 0.05 * np.count_nonzero(clean)


# -- colour and validation -------------------------------------------------------


def test_color_edge_counts_only_with_a_weak_depth_jump():
    z = _two_steps(4.0, 0.0)
    rgb = np.zeros((12, 16, 3), np.float32)
    rgb[:, 8:] = 1.0
    # No depth jump: colour alone never makes an edge
    assert not np.isin(classify_edges(z, rgb=rgb), (OCC, OCD)).any()
    # A 1 % jump (under `low`) is not an edge by itself, but is with colour
    zw = _two_steps(4.0, 0.04)
    assert not depth_edges(zw).any()
    cls = classify_edges(zw, rgb=rgb)
    assert set(np.nonzero(cls == OCC)[1]) == {7}
    assert set(np.nonzero(cls == OCD)[1]) == {8}


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(low=0.0), "`low` must be a positive"),
        (dict(low=-1.0), "`low` must be a positive"),
        (dict(low=0.05, high=0.01), "`high` must be >= `low`"),
        (dict(low=np.nan), "`low` must be a positive"),
        (dict(method="sobel"), "`method` must be one of"),
    ],
)
def test_bad_thresholds_raise(kw, match):
    with pytest.raises(ValueError, match=match):
        depth_edges(np.ones((4, 4), np.float32), **kw)


@pytest.mark.parametrize("shape", [(0, 4), (4,), (2, 3, 4)])
def test_bad_depth_shape_raises(shape):
    with pytest.raises(ValueError, match="`depth` must be a non-empty 2-D array"):
        depth_edges(np.ones(shape, np.float32))


def test_negative_depth_raises():
    z = np.ones((4, 4), np.float32)
    z[1, 1] = -1
    with pytest.raises(ValueError, match="negative depth"):
        classify_edges(z)


def test_bad_crease_angle_and_rgb_raise():
    z = np.ones((4, 4), np.float32)
    with pytest.raises(ValueError, match="`crease_angle` must be in"):
        classify_edges(z, crease_angle=0)
    with pytest.raises(ValueError, match="`rgb` must be an array of shape"):
        classify_edges(z, rgb=np.ones((4, 5, 3)))


@pytest.mark.parametrize("axis", [0, 1])
def test_compiled_jump_fields_match_numpy(axis, monkeypatch):
    # From COMPILED_MIN pairs the jump fields run compiled: bit for bit the
    # numpy forms, NaN pairs, signed zeros and opposite-sign flanks included
    import segmentation.canny_depth as cd

    rng = np.random.default_rng(7)
    d = rng.normal(0, 0.01, (300, 301)).astype(np.float32)
    d[rng.random(d.shape) < 0.05] = np.nan
    d[rng.random(d.shape) < 0.02] = 0.0
    d[rng.random(d.shape) < 0.02] = -0.0
    d[::17, ::13] = 0.5  # jumps
    d[5::19, 3::11] = -0.4
    assert d.size >= cd.COMPILED_MIN
    fast = cd._pair_excess(d, axis)
    fast_field = cd._pixel_field(d, fast, axis)
    monkeypatch.setattr(cd, "COMPILED_MIN", 10**12)
    slow = cd._pair_excess(d, axis)
    slow_field = cd._pixel_field(d, slow, axis)
    assert fast.dtype == slow.dtype == np.float32
    np.testing.assert_array_equal(fast, slow)
    np.testing.assert_array_equal(fast_field, slow_field)
    assert (fast > 0.1).sum() > 100


@pytest.mark.parametrize("shape", [(300, 301), (2, 40000), (40000, 2)])
def test_fused_jump_fields_match_the_numpy_passes(shape, monkeypatch):
    # One kernel for the excesses and Canny's int16 gradients: the values of
    # the difference, excess, field and rounding passes, bit for bit, with
    # NaN, signed zeros, opposite-sign flanks and gradients past int16
    import segmentation.canny_depth as cd
    from segmentation._canny_kernels import jump_fields

    rng = np.random.default_rng(9)
    ld = np.cumsum(rng.normal(0, 0.01, shape), axis=-1).astype(np.float32)
    ld[rng.random(shape) < 0.05] = np.nan
    ld[rng.random(shape) < 0.02] = 0.0
    ld[rng.random(shape) < 0.02] = -0.0
    ld[::7, ::5] += 0.5  # jumps and poles
    ld[1::11, ::3] -= 30.0  # past int16 once scaled
    ex, ey, gx, gy = jump_fields(ld, cd.GRADIENT_SCALE)
    monkeypatch.setattr(cd, "COMPILED_MIN", 10**12)
    dx, dy = ld[:, 1:] - ld[:, :-1], ld[1:, :] - ld[:-1, :]
    want_ex, want_ey = cd._pair_excess(dx, 1), cd._pair_excess(dy, 0)
    np.testing.assert_array_equal(ex, want_ex)
    np.testing.assert_array_equal(ey, want_ey)
    np.testing.assert_array_equal(gx, cd._to_int16(cd._pixel_field(dx, want_ex, 1)))
    np.testing.assert_array_equal(gy, cd._to_int16(cd._pixel_field(dy, want_ey, 0)))
    assert gx.dtype == gy.dtype == np.int16
    assert (np.abs(gx) == 32767).any() and (gx != 0).mean() > 0.05


def test_edges_are_the_same_with_the_fused_fields(monkeypatch):
    import segmentation.canny_depth as cd

    rng = np.random.default_rng(4)
    z = 5.0 + np.cumsum(rng.uniform(0, 0.002, (256, 320)), axis=1)
    z[60:140, 90:200] = 3.0  # a box in front
    z[rng.random(z.shape) < 0.01] = np.inf
    z = z.astype(np.float32)
    assert z.size >= cd.COMPILED_MIN
    fast = cd.depth_edges(z)
    monkeypatch.setattr(cd, "COMPILED_MIN", 10**12)
    np.testing.assert_array_equal(fast, cd.depth_edges(z))
    assert fast.sum() > 200


@pytest.mark.parametrize("rgb", [False, True])
def test_compiled_near_and_far_sides_match_numpy(rgb, monkeypatch):
    # The compiled pairing of edge pixels and strong pairs: the numpy form's
    # flags, with one-pixel poles (equal jumps either side), jumps two
    # pixels apart, equal depths, holes and colour edges without a pair
    import segmentation.canny_depth as cd

    rng = np.random.default_rng(12)
    h, w = 240, 300
    z = 6.0 + np.cumsum(rng.uniform(0, 0.003, (h, w)), axis=1)
    z[40:120, 50:160] = 3.0
    z[:, 200] = 2.0  # a one-pixel pole
    z[:, 230:232] = 2.5  # a two-pixel one
    z[150:200, 20:60] = z[150:200, 19:20]  # a plateau of equal depth
    z[rng.random(z.shape) < 0.01] = np.inf
    z = z.astype(np.float32)
    colour = None
    if rgb:
        colour = np.zeros((h, w, 3), np.float32)
        colour[:, 100:] = 1.0  # a colour edge where the depth barely moves
        z[:, 100:] *= 1.004
    assert z.size >= cd.COMPILED_MIN
    j = cd._Jumps(z, low=None, high=None, sigma=None, method="canny", rgb=colour)
    fast = j.occluding.copy(), j.occluded.copy()
    monkeypatch.setattr(cd, "COMPILED_MIN", 10**12)
    j._near_far()
    np.testing.assert_array_equal(fast[0], j.occluding)
    np.testing.assert_array_equal(fast[1], j.occluded)
    assert j.occluding.sum() > 300 and j.occluded.sum() > 300


def _largest_of_jump_excess(z) -> float:
    _, ex, _, ey = jump_excess(z)
    return float(max(ex.max(initial=0.0), ey.max(initial=0.0), 0.0))


@pytest.mark.parametrize("shape", [(300, 301), (1, 70000), (70000, 1), (2, 40000)])
def test_largest_jump_is_the_largest_of_jump_excess(shape, monkeypatch):
    # The compiled pass over the log depth gives the maximum of the excess
    # arrays bit for bit: sentinels, zero depth, lines of one pixel included
    import segmentation.canny_depth as cd
    from segmentation import largest_jump

    rng = np.random.default_rng(11)
    z = np.cumsum(rng.uniform(0.0, 0.02, shape), axis=-1).astype(np.float32) + 2.0
    for value, frac in ((np.nan, 0.03), (np.inf, 0.03), (0.0, 0.01), (1e-30, 0.01)):
        z[rng.random(shape) < frac] = value
    assert z.size >= cd.COMPILED_MIN
    want = _largest_of_jump_excess(z)
    assert largest_jump(z) == want
    assert largest_jump(z.astype(np.float64)) == want
    # a validated array's: the plain log, its sentinels' logs included
    assert cd.largest_jump_of_valid(z) == want
    monkeypatch.setattr(cd, "COMPILED_MIN", 10**12)
    assert largest_jump(z) == want  # the numpy form below the size


def test_largest_jump_of_float64_depths_past_float32_is_jump_excess_s():
    # A valid float64 depth whose float32 cast overflows or vanishes keeps
    # the log depth's own infinities (the numpy form's answer), not "no
    # depth": only the plain log of a float32 depth reads them so
    import segmentation.canny_depth as cd

    rng = np.random.default_rng(4)
    z = rng.uniform(2.0, 3.0, (300, 301))
    z[:, 150:] = 1e39
    z[100:, :40] = 1e-46
    assert z.size >= cd.COMPILED_MIN
    with np.errstate(over="ignore", invalid="ignore"):
        want = _largest_of_jump_excess(z)
        assert cd.largest_jump(z) == want
        assert cd.largest_jump_of_valid(z) == want


@settings(max_examples=60, deadline=None)
@given(hnp.arrays(np.float32, st.tuples(st.integers(1, 9), st.integers(1, 9)),
                  elements=depths_with_sentinels(1e3)))  # fmt: skip
def test_largest_jump_matches_jump_excess_on_any_depth(z):
    from segmentation import largest_jump
    from segmentation.canny_depth import largest_jump_of_valid

    # Tiled past the compiled size: the kernel's lines, ends and sentinels
    big = np.tile(z, (1 + (1 << 16) // z.size, 1))
    assert largest_jump(big) == _largest_of_jump_excess(big)
    assert largest_jump_of_valid(big) == _largest_of_jump_excess(big)
