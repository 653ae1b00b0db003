"""A depth image with every kind of light, extra channels and attributes."""

import numpy as np
import pytest

from reshadow.camera import Camera
from reshadow.image import DepthImage
from reshadow.shadows.lights import Light


@pytest.fixture
def image(rng):
    cam = Camera.look_at(
        (0.5, 2.0, 8.0),
        (0, 0, 0),
        fov=40,
        width=12,
        height=9,
        sampling="corner",
        depth="ray",
    )
    z = rng.uniform(2, 20, (9, 12)).astype(np.float32)
    z[0, 0], z[3, 4] = np.inf, np.inf
    rgba = rng.uniform(0, 1, (9, 12, 4)).astype(np.float32)
    rgba[..., :3] *= rgba[..., 3:]
    lights = [
        Light("point", (2.5, 7, 5), color=(1, 0.9, 0.8), intensity=60),
        Light("sphere", (0, 5, 0), radius=0.5),
        Light("rect", (0, 4, 0), u=(1, 0, 0), v=(0, 0, 1)),
        Light("directional", direction=(0, -1, -0.2)),
    ]
    chans = {
        "shadow": rng.uniform(0, 1, (9, 12)),
        "id": np.ones((9, 12)),
        "P.X": rng.normal(size=(9, 12)),
    }
    attrs = [("comment", "string", "kept"), ("myfloat", "float", 2.5)]
    return DepthImage(rgba, z, cam, lights, chans, attrs)
