"""Shared fixtures: a seeded RNG, tiny synthetic depth images, reference dirs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from reshadow.camera import Camera

REF_DIR = Path(__file__).parent / "ref"


@pytest.fixture
def rng():
    """Seeded random state: every run sees the same numbers."""
    return np.random.RandomState(1993)


@pytest.fixture
def ref_dir(request) -> Path:
    """tests/ref/<test-name>/ for the requesting test."""
    return REF_DIR / request.node.name.split("[")[0]


@pytest.fixture
def camera() -> Camera:
    """A 32x24 pinhole camera at (0, 2, 8) looking at the origin."""
    return Camera.look_at((0.0, 2.0, 8.0), (0.0, 0.0, 0.0), fov=40, width=32, height=24)


@pytest.fixture
def plane_depth(camera) -> np.ndarray:
    """Planar depth of the ground plane y = 0 seen by `camera` (inf: sky)."""
    o, d = camera.rays()
    w = camera.to_world(o + d) - camera.to_world(o)
    eye = camera.to_world(np.zeros(3))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -eye[1] / w[..., 1]
    t[~(t > 0)] = np.inf
    return (t * d[..., 2]).astype(np.float32)


@pytest.fixture
def step_depth() -> np.ndarray:
    """A 16x16 depth with a 1-unit step in front of a 10-unit background."""
    z = np.full((16, 16), 10.0, np.float32)
    z[4:12, 4:12] = 1.0
    return z
