"""Tests of the depth effects: fog, depth of field, glow."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _tolerances import atol, rtol

from reshadow.camera import Camera
from reshadow.effects import (
    circle_of_confusion,
    depth_of_field,
    depth_of_field_scatter,
    disc_kernel,
    focal_length_pixels,
    fog,
    fog_fraction,
    glow,
)

LENS = dict(focal_length=0.05, fstop=1.4, focal_px=600.0)


def _opaque(h=24, w=32, rgb=(0.2, 0.4, 0.6)):
    c = np.zeros((h, w, 4), np.float32)
    c[..., :3] = rgb
    c[..., 3] = 1.0
    return c


def _square_scene(h=40, w=48):
    """A white square at depth 2 over a green-striped plane at depth 8."""
    z = np.full((h, w), 8.0, np.float32)
    z[12:28, 16:32] = 2.0
    c = _opaque(h, w, (0.0, 0.0, 0.0))
    c[..., 1] = (np.arange(w) // 3 % 2)[None, :] * 0.8
    c[12:28, 16:32, :3] = (1.0, 0.0, 1.0)
    return c, z


# --------------------------------------------------------------------------
# fog


def test_fog_fraction_known_values():
    d = np.array([0.0, 1.0, 2.0, np.inf, np.nan])
    f = fog_fraction(d, density=math.log(2))
    np.testing.assert_allclose(f, [0.0, 0.5, 0.75, 1.0, 1.0], rtol=rtol(np.float64))
    lin = fog_fraction(np.array([0.5, 1.0, 2.0, 4.0]), near=1.0, far=3.0, mode="linear")
    np.testing.assert_allclose(lin, [0.0, 0.0, 0.5, 1.0])
    e2 = fog_fraction(np.array([1.0]), density=math.sqrt(math.log(2)), mode="exp2")
    np.testing.assert_allclose(e2, [0.5], rtol=rtol(np.float64))


def test_fog_fraction_default_density_halves_at_median():
    d = np.array([1.0, 2.0, 3.0, np.inf])
    assert fog_fraction(d)[1] == pytest.approx(0.5)


def test_fog_known_colour_and_alpha_kept():
    c = np.zeros((1, 3, 4), np.float32)
    c[0, :, 0] = [1.0, 0.5, 0.0]
    c[0, :, 3] = [1.0, 0.5, 0.0]
    z = np.array([[1.0, 1.0, np.inf]], np.float32)
    out = fog(c, z, color=(0.0, 1.0, 0.0), density=math.log(2))
    # rgb (1 - f) + f a C with f = 1/2
    np.testing.assert_allclose(out[0, :, 0], [0.5, 0.25, 0.0], atol=atol(np.float32))
    np.testing.assert_allclose(out[0, :, 1], [0.5, 0.25, 0.0], atol=atol(np.float32))
    np.testing.assert_array_equal(out[..., 3], c[..., 3])


def test_fog_background_fog_fills_uncovered_part():
    c = np.zeros((1, 2, 4), np.float32)
    c[0, 0] = (0.5, 0.5, 0.5, 0.5)
    z = np.array([[1.0, np.inf]], np.float32)
    out = fog(c, z, color=(1.0, 1.0, 1.0), density=math.log(2), background="fog")
    # covered half: 0.5 * 0.5 + 0.5 * 0.5 * 1; uncovered half: fog to infinity
    assert out[0, 0, 0] == pytest.approx(0.5 + 0.5)
    assert out[0, 0, 3] == pytest.approx(1.0)
    np.testing.assert_allclose(out[0, 1], [1.0, 1.0, 1.0, 1.0])


def test_fog_zero_density_is_identity():
    c, z = _square_scene()
    np.testing.assert_array_equal(fog(c, z, density=0.0), c)


def test_fog_uses_ray_distance_with_a_camera(camera, plane_depth):
    c = _opaque(camera.height, camera.width, (0.0, 0.0, 0.0))
    out = fog(c, plane_depth, color=(1, 1, 1), density=0.1, camera=camera)
    p = camera.points(plane_depth)
    d = np.linalg.norm(p, axis=-1)
    want = np.where(np.isfinite(d), 1.0 - np.exp(-0.1 * d), 0.0)
    np.testing.assert_allclose(out[..., 0], want, rtol=1e-5, atol=1e-6)


def test_fog_commutes_with_picking_the_nearer_opaque_layer():
    rng = np.random.RandomState(7)
    za = rng.uniform(1, 9, (6, 6)).astype(np.float32)
    zb = rng.uniform(1, 9, (6, 6)).astype(np.float32)
    ca, cb = _opaque(6, 6, (1, 0, 0)), _opaque(6, 6, (0, 0, 1))
    near = (za < zb)[..., None]
    comp = np.where(near, ca, cb)
    kw = dict(color=(0.3, 0.3, 0.3), density=0.2)
    fa, fb = fog(ca, za, **kw), fog(cb, zb, **kw)
    np.testing.assert_allclose(
        fog(comp, np.minimum(za, zb), **kw), np.where(near, fa, fb), rtol=1e-6
    )


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_fog_dtype(dtype):
    c, z = _square_scene()
    assert fog(c.astype(dtype), z, density=0.1).dtype == dtype


def test_fog_rejects_bad_input():
    c, z = _square_scene()
    with pytest.raises(ValueError, match="`mode` must be one of"):
        fog(c, z, mode="cubic")
    with pytest.raises(ValueError, match="`far` must be greater"):
        fog(c, z, mode="linear", near=5.0, far=5.0)
    with pytest.raises(ValueError, match="`density` must be"):
        fog(c, z, density=-1.0)
    with pytest.raises(ValueError, match="`color` must have 3"):
        fog(c, z, color=(1, 1))
    with pytest.raises(ValueError, match="`rgba` has shape"):
        fog(c[:3], z)
    with pytest.raises(ValueError, match="`background` must be one of"):
        fog(c, z, background="sky")


# --------------------------------------------------------------------------
# circle of confusion


def test_focal_length_pixels_of_a_look_at_camera():
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=60, width=200, height=100)
    assert focal_length_pixels(cam) == pytest.approx(100 / math.tan(math.radians(30)))


def test_focal_length_pixels_refuses_orthographic():
    ortho = np.eye(4)
    ortho[0, 0], ortho[1, 1] = 0.1, -0.1
    ortho[3, :2] = 0.5
    cam = Camera(np.eye(4), ortho, 10, 10)
    with pytest.raises(ValueError, match="perspective camera"):
        focal_length_pixels(cam)


def test_coc_thin_lens_formula():
    z = np.array([[1.0, 2.0, 4.0, np.inf]])
    c = circle_of_confusion(z, focal_length=0.05, fstop=2.0, focus=2.0, focal_px=800)
    # (F / N) (1/S - 1/D) f_px
    want = 0.025 * (0.5 - np.array([1.0, 0.5, 0.25, 0.0])) * 800
    np.testing.assert_allclose(c[0], want, rtol=rtol(np.float64))
    assert c[0, 0] < 0 < c[0, 2]


def test_coc_matches_potmesil_chakravarty_in_film_units():
    # P&C: c = (F/N) (F / (S - F)) |D - S| / D on the film, the film being
    # 2 V tan(fov/2) wide at the image distance V = F S / (S - F)
    f_len, n, s, d, fov, w = 0.035, 4.0, 3.0, 7.0, 50.0, 640
    film_c = (f_len / n) * (f_len / (s - f_len)) * abs(d - s) / d
    v = f_len * s / (s - f_len)
    pitch = 2 * v * math.tan(math.radians(fov / 2)) / w
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=fov, width=w, height=480)
    got = circle_of_confusion(
        np.full((480, w), d), focal_length=f_len, fstop=n, focus=s, camera=cam
    )
    assert abs(got[0, 0]) == pytest.approx(film_c / pitch, rel=1e-9)


def test_coc_converts_ray_depth_to_planar():
    planar = Camera.look_at((0, 0, 0), (0, 0, 1), fov=60, width=8, height=6)
    ray = Camera.look_at((0, 0, 0), (0, 0, 1), fov=60, width=8, height=6, depth="ray")
    z = np.full((6, 8), 3.0)
    ray_depth = np.linalg.norm(planar.points(z), axis=-1)
    kw = dict(focal_length=0.05, fstop=2.0, focus=2.0)
    np.testing.assert_allclose(
        circle_of_confusion(ray_depth, camera=ray, **kw),
        circle_of_confusion(z, camera=planar, **kw),
        rtol=1e-9,
    )


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(focal_length=0.0, fstop=2, focus=2, focal_px=1), "`focal_length`"),
        (dict(focal_length=0.05, fstop=-1, focus=2, focal_px=1), "`fstop`"),
        (dict(focal_length=0.05, fstop=2, focus=0.05, focal_px=1), "`focus` must"),
        (dict(focal_length=0.05, fstop=2, focus=2), "`camera` or `focal_px`"),
    ],
)
def test_coc_rejects_bad_lens(kw, match):
    with pytest.raises(ValueError, match=match):
        circle_of_confusion(np.ones((2, 2)), **kw)


def test_disc_kernel_is_normalised_and_round():
    k = disc_kernel(3)
    assert k.shape == (7, 7)
    assert k.sum() == pytest.approx(1.0)
    assert k[0, 0] == 0 and k[0, 3] > 0
    np.testing.assert_array_equal(disc_kernel(0), [[1.0]])


# --------------------------------------------------------------------------
# depth of field


def test_dof_in_focus_is_a_copy():
    c, z = _square_scene()
    out = depth_of_field(c, np.full_like(z, 4.0), focus=4.0, **LENS)
    np.testing.assert_array_equal(out, c)
    assert out is not c


def test_dof_keeps_a_constant_image_constant():
    c = _opaque(30, 30)
    z = np.full((30, 30), 8.0)
    out = depth_of_field(c, z, focus=2.0, **LENS)
    np.testing.assert_allclose(out, c, atol=1e-5)


def test_dof_sharp_foreground_does_not_bleed_into_blurred_background():
    c, z = _square_scene()
    out = depth_of_field(c, z, focus=2.0, **LENS)
    # The square (in focus) is unchanged ...
    np.testing.assert_allclose(out[12:28, 16:32], c[12:28, 16:32], atol=1e-5)
    # ... and none of its colour (red, blue) reaches the blurred background
    bg = z > 2.0
    assert float(np.abs(out[..., 0][bg]).max()) < 1e-5
    # while the background is blurred (the stripes lose contrast)
    assert float(out[5, :, 1].std()) < 0.5 * float(c[5, :, 1].std())
    np.testing.assert_allclose(out[..., 3], 1.0, atol=1e-5)


def test_dof_blurred_foreground_spreads_over_sharp_background():
    c, z = _square_scene()
    out = depth_of_field(c, z, focus=8.0, **LENS)
    radius = abs(circle_of_confusion(np.array([[2.0]]), focus=8.0, **LENS)[0, 0]) / 2
    assert radius > 3
    # Just outside the square: some of its red; far from it: the plane as it was
    assert out[20, 14, 0] > 0.1
    np.testing.assert_allclose(out[2, :, :], c[2, :, :], atol=1e-5)


def test_dof_object_over_empty_keeps_premultiplied_alpha():
    c = np.zeros((32, 32, 4), np.float32)
    z = np.full((32, 32), np.inf, np.float32)
    c[10:22, 10:22] = (0.5, 0.5, 0.5, 1.0)
    z[10:22, 10:22] = 2.0
    out = depth_of_field(c, z, focus=8.0, **LENS)
    a = out[..., 3]
    assert 0.0 < a[16, 9] < 1.0
    assert np.all(out[..., :3] <= a[..., None] + 1e-6)
    assert a[16, 2] == 0.0


def test_dof_gather_matches_scatter_for_one_depth():
    rng = np.random.RandomState(3)
    c = _opaque(20, 20)
    c[..., :3] = rng.uniform(0, 1, (20, 20, 3))
    z = np.full((20, 20), 8.0)
    kw = dict(focus=2.0, **LENS)
    # One depth, an integer radius: the same disc for every pixel
    r = abs(circle_of_confusion(z[:1, :1], **kw)[0, 0]) / 2
    kw["focal_px"] = LENS["focal_px"] * 3.0 / r
    np.testing.assert_allclose(
        depth_of_field(c, z, **kw), depth_of_field_scatter(c, z, **kw), atol=1e-5
    )


def test_dof_gather_close_to_scatter_at_depth_edges():
    c, z = _square_scene()
    for focus in (2.0, 8.0):
        g = depth_of_field(c, z, focus=focus, **LENS)
        s = depth_of_field_scatter(c, z, focus=focus, **LENS)
        assert float(np.abs(g - s).max()) < 0.02


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_dof_dtype(dtype):
    c, z = _square_scene()
    assert depth_of_field(c.astype(dtype), z, focus=2.0, **LENS).dtype == dtype


def test_dof_rejects_bad_step_and_cap():
    c, z = _square_scene()
    with pytest.raises(ValueError, match="`step` must be > 0"):
        depth_of_field(c, z, focus=2.0, step=0, **LENS)
    with pytest.raises(ValueError, match="`max_coc` must be > 0"):
        depth_of_field(c, z, focus=2.0, max_coc=0, **LENS)


def test_dof_max_coc_caps_the_blur():
    c, z = _square_scene()
    capped = depth_of_field(c, z, focus=2.0, max_coc=0.5, **LENS)
    np.testing.assert_array_equal(capped, c)


# --------------------------------------------------------------------------
# glow


def _lamp():
    c = np.zeros((21, 21, 4), np.float32)
    z = np.full((21, 21), np.inf, np.float32)
    c[9:12, 9:12] = (1.0, 0.8, 0.2, 1.0)
    z[9:12, 9:12] = 5.0
    return c, z


def test_glow_spreads_into_empty_background_alpha_kept():
    c, z = _lamp()
    out = glow(c, z, radius_px=2.0)
    assert out[10, 14, 0] > 0.0
    assert out[10, 20, 0] < out[10, 14, 0]
    np.testing.assert_array_equal(out[..., 3], c[..., 3])


def test_glow_hidden_by_nearer_surface_not_by_farther():
    c, z = _lamp()
    c[:, 13:16] = (0.0, 0.0, 0.0, 1.0)
    z[:, 13:16] = 2.0  # nearer than the lamp: hides its glow
    c[:, 5:8] = (0.0, 0.0, 0.0, 1.0)
    z[:, 5:8] = 9.0  # farther: receives it
    out = glow(c, z, radius_px=2.0, mask=z == 5.0)
    assert float(out[:, 13:16, :3].max()) == 0.0
    assert float(out[10, 7, 0]) > 0.0


def test_glow_threshold_and_zero_intensity():
    c, z = _lamp()
    np.testing.assert_array_equal(glow(c, z, intensity=0.0), c)
    np.testing.assert_array_equal(glow(c, z, threshold=10.0), c)


def test_glow_radius_in_scene_units_shrinks_with_distance():
    c, z = _lamp()
    near = glow(c, z, radius=0.02, focal_px=500.0)
    z2 = np.where(np.isfinite(z), 10.0, np.inf).astype(np.float32)
    far = glow(c, z2, radius=0.02, focal_px=500.0)
    assert far[10, 16, 0] < near[10, 16, 0]


def test_glow_rejects_bad_input():
    c, z = _lamp()
    with pytest.raises(ValueError, match="needs `camera` or `focal_px`"):
        glow(c, z, radius=0.1)
    with pytest.raises(ValueError, match="`bins` must be"):
        glow(c, z, bins=0)
    with pytest.raises(ValueError, match="`mask` must have shape"):
        glow(c, z, mask=np.ones((3, 3)))
