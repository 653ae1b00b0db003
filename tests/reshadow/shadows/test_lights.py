"""Lights of reshadow:lights: parsing, errors, transforms, shares, samples."""

import json

import numpy as np
import pytest

from reshadow.camera import look_at_matrix
from reshadow.shadows.lights import (
    Light,
    LightError,
    light_shares,
    lights_from_json,
    lights_to_json,
)


def test_contract_example_parses_with_defaults():
    text = '[{"type": "point", "position": [2.5, 7, 5]}]'
    (light,) = lights_from_json(text)
    assert light.position == (2.5, 7.0, 5.0)
    assert light.color == (1.0, 1.0, 1.0) and light.intensity == 1.0
    assert json.loads(lights_to_json([light]))[0]["position"] == [2.5, 7, 5]


@pytest.mark.parametrize(
    "text, match",
    [
        ("[{", "not valid JSON"),
        ('[{"type": "spot"}]', "type 'spot'"),
        ('[{"type": "point"}]', "needs 'position'"),
        ('[{"type": "sphere", "position": [0, 0, 0]}]', "needs 'radius'"),
        ('[{"type": "point", "position": [0, "a", 0]}]', "3 numbers"),
        ('[{"type": "point", "position": [0, 0, 0], "intensity": -1}]', ">= 0"),
        ('[{"type": "directional", "direction": [0, 0, 0]}]', "not be zero"),
        ('"lamp"', "JSON array"),
    ],
)
def test_bad_lights(text, match):
    with pytest.raises(LightError, match=match):
        lights_from_json(text, source="x.exr")


def test_unknown_keys_survive_round_trip():
    (light,) = lights_from_json(
        '[{"type": "point", "position": [1, 2, 3], "name": "key"}]'
    )
    assert json.loads(lights_to_json([light]))[0]["name"] == "key"


def test_transform_into_camera_space():
    m = look_at_matrix((0, 0, 10), (0, 0, 0))
    p = Light("point", (0, 0, 0)).transformed(m)
    assert p.position == pytest.approx((0, 0, 10))
    d = Light("directional", direction=(0, 0, -1)).transformed(m)
    assert d.direction == pytest.approx((0, 0, 1))


def test_shares_from_intensity():
    lights = [Light("point", intensity=3), Light("point", intensity=1, color=(1, 1, 1))]
    np.testing.assert_allclose(light_shares(lights), [0.75, 0.25])
    np.testing.assert_allclose(
        light_shares([Light("point", intensity=0)] * 2), [0.5, 0.5]
    )


def test_area_samples_lie_on_the_light():
    s = Light("sphere", (1, 2, 3), radius=0.5).sample_points(64)
    np.testing.assert_allclose(np.linalg.norm(s - (1, 2, 3), axis=1), 0.5)
    assert np.allclose(s.mean(0), (1, 2, 3), atol=0.05)
    r = Light("rect", (0, 0, 0), u=(2, 0, 0), v=(0, 0, 1)).sample_points(16)
    assert (r[:, 0] >= 0).all() and (r[:, 0] <= 2).all() and np.allclose(r[:, 1], 0)
    np.testing.assert_array_equal(
        r, Light("rect", u=(2, 0, 0), v=(0, 0, 1)).sample_points(16)
    )
    with pytest.raises(ValueError, match="samples"):
        Light("point").sample_points(0)
