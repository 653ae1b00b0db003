"""Tests of reshadow.shadows.radiometry: the contract's meaning of intensity."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from reshadow.shadows.lights import Light
from reshadow.shadows.radiometry import (
    hemisphere_directions,
    irradiance,
    sample_weights,
)

UP = np.array([[0.0, 1.0, 0.0]])
ORIGIN = np.zeros((1, 3))


def test_point_light_falls_off_with_the_square_and_the_cosine():
    light = Light("point", (0.0, 2.0, 0.0), intensity=8.0, color=(1.0, 0.5, 0.0))
    e = irradiance(light, ORIGIN, UP)
    np.testing.assert_allclose(e, [[2.0, 1.0, 0.0]])
    slanted = Light("point", (2.0, 2.0, 0.0), intensity=8.0)
    # r^2 = 8, cos = 1 / sqrt(2)
    np.testing.assert_allclose(irradiance(slanted, ORIGIN, UP)[0, 0], 1 / 2**0.5)
    below = Light("point", (0.0, -2.0, 0.0), intensity=8.0)
    assert irradiance(below, ORIGIN, UP)[0, 0] == 0.0


def test_directional_light_is_irradiance_facing_it():
    light = Light("directional", direction=(0.0, -1.0, -1.0), intensity=3.0)
    np.testing.assert_allclose(irradiance(light, ORIGIN, UP)[0, 0], 3 / 2**0.5)


@pytest.mark.parametrize("kind", ["sphere", "rect"])
def test_area_lights_seen_from_afar_are_their_point_light(kind):
    d = 40.0
    if kind == "sphere":
        light = Light("sphere", (0.0, d, 0.0), radius=0.5, intensity=5.0)
    else:
        # u x v = +y: it emits along -y, down
        light = Light("rect", (-0.5, d, -0.5), u=(0, 0, 1.0), v=(1.0, 0, 0),
                      intensity=5.0)  # fmt: skip
    e = irradiance(light, ORIGIN, UP, samples=400)[0, 0]
    assert e == pytest.approx(5.0 / d**2, rel=0.02)


def test_a_rect_light_shines_on_one_side():
    up = Light("rect", (-0.5, 2.0, -0.5), u=(1.0, 0, 0), v=(0, 0, 1.0))  # emits +y
    down = Light("rect", (-0.5, 2.0, -0.5), u=(0, 0, 1.0), v=(1.0, 0, 0))
    assert irradiance(up, ORIGIN, UP, samples=16)[0, 0] == 0.0
    assert irradiance(down, ORIGIN, UP, samples=16)[0, 0] > 0.0


def test_dome_gives_pi_times_its_radiance_times_the_visible_sky():
    dome = Light("dome", intensity=2.0, color=(1.0, 1.0, 0.5))
    np.testing.assert_allclose(
        irradiance(dome, ORIGIN, UP), [[2 * np.pi] * 2 + [np.pi]]
    )
    half = irradiance(dome, ORIGIN, UP, dome_visibility=np.array([0.5]))
    np.testing.assert_allclose(half[0, 0], np.pi)


def test_hemisphere_directions_are_cosine_weighted_about_each_normal():
    rng = np.random.default_rng(1)
    n = rng.normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    n[0] = (0, 0, -1)  # the frame's other branch
    d = hemisphere_directions(n, 256)
    assert d.shape == (256, 50, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-9)
    cos = np.einsum("smk,mk->sm", d, n)
    assert (cos >= -1e-12).all()
    # E[cos] under a cosine-weighted density is 2/3
    np.testing.assert_allclose(cos.mean(0), 2 / 3, atol=0.01)


def _reference_weights(light, p, n, samples):
    """The contract's formulas (module docstring of
    reshadow.shadows.radiometry) in numpy, one sample point at a time:
    (S, M) each sample's irradiance, no colour."""
    lights_cos = lambda c: np.where(np.isnan(c), 1.0, np.maximum(c, 0.0))  # noqa: E731
    if light.type == "directional":
        d = -np.asarray(light.direction, float)
        return (light.intensity * lights_cos(n @ (d / np.linalg.norm(d))))[None]
    once = not light.is_area or (light.type == "sphere" and samples == 1)
    q = light.sample_points(1 if once else samples)
    out = []
    for s in q:
        v = s - p
        d2 = (v * v).sum(1)
        with np.errstate(invalid="ignore", divide="ignore"):
            dist = np.sqrt(d2)
            lv = np.where(dist[:, None] > 0, v / dist[:, None], 0.0)
            w = lights_cos((n * lv).sum(1)) * np.where(d2 > 0, 1.0 / d2, 0.0)
        if not once and light.type == "sphere":
            m = (s - np.asarray(light.position)) / light.radius
            w = w * np.maximum(0.0, -(lv @ m)) * (4.0 / len(q))
        elif not once:
            m = -np.cross(light.u, light.v)
            m = m / np.linalg.norm(m)
            w = w * np.maximum(0.0, -(lv @ m)) / len(q)
        out.append(light.intensity * w)
    return np.array(out)


@pytest.mark.parametrize(
    "light",
    [
        Light("point", position=(1.0, 5.0, 1.0), intensity=3.0),
        Light("directional", direction=(0.3, -1.0, 0.2), intensity=3.0),
        Light("sphere", position=(1.0, 5.0, 1.0), radius=0.6, intensity=3.0),
        Light(
            "rect",
            position=(1.0, 5.0, 1.0),
            u=(2.0, 0.0, 0.0),
            v=(0.0, 0.3, -1.5),
            intensity=2.0,
        ),  # fmt: skip
    ],
    ids=["point", "directional", "sphere", "rect"],
)
@pytest.mark.parametrize("samples", [1, 4, 16])
def test_a_lights_irradiance_is_the_sum_of_its_sample_weights(light, samples):
    # The compiled terms and their sum against the contract's formulas in
    # numpy, with points and normals missing (NaN), a point at the light's
    # centre and points behind the surface or a rect light
    rng = np.random.default_rng(1)
    p = rng.normal(size=(2000, 3)) * 3
    n = rng.normal(size=(2000, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    p[::97] = np.nan
    n[::101] = np.nan
    p[5] = light.position
    terms = _reference_weights(light, p, n, samples)
    each = sample_weights(light, p, n, samples)
    assert each.shape == terms.shape
    np.testing.assert_allclose(each, terms, rtol=1e-12, atol=1e-14 * terms.max())
    want = terms.sum(0)
    got = irradiance(replace(light, color=(1.0, 1.0, 1.0)), p, n, samples=samples)
    assert (want > 0).sum() > 500 and (want == 0).sum() > 100
    assert np.isnan(want).sum() < 30  # NaN points only (normals: cosine 1)
    np.testing.assert_allclose(got[:, 0], want, rtol=1e-12, atol=1e-14 * want.max())
    np.testing.assert_array_equal(got[:, 0], got[:, 2])


@pytest.mark.parametrize("samples", [1, 16])
def test_a_sphere_sampled_once_is_its_point_light(samples):
    # Regression: one sample is the sphere's centre, where the sample's own
    # cos(theta_l) is 0: the light gave no irradiance, so its shadows took
    # no share and did not darken. Once it is the point light; with more
    # samples the estimate of it
    light = Light("sphere", (0.0, 5.0, 0.0), radius=0.5, intensity=10.0)
    point = Light("point", (0.0, 5.0, 0.0), intensity=10.0)
    p = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 1.0]])
    n = np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
    want = irradiance(point, p, n)[:, 0]
    got = irradiance(light, p, n, samples=samples)[:, 0]
    weights = sample_weights(light, p, n, samples).sum(0)
    rtol = 1e-12 if samples == 1 else 0.15
    np.testing.assert_allclose(got, want, rtol=rtol)
    np.testing.assert_allclose(weights, want, rtol=rtol)
