"""Fixtures for the command-line tests: tiny depth images written to tmp_path."""

from __future__ import annotations

import numpy as np
import OpenImageIO as oiio
import pytest
from _helpers import solid

from reshadow.image import DepthImage
from reshadow.io import atomic_write, to_imagebuf, write_depth_image
from reshadow.shadows.lights import Light


@pytest.fixture
def write_image(camera):
    """write(path, z, color=..., camera=..., lights=..., channels=...) -> str.

    Negative depth is written as given (bad input, which a DepthImage refuses).
    """

    def write(path, z, color=(1.0, 0.0, 0.0), *, cam=camera, lights=(), channels=None):
        z = np.asarray(z, np.float32)
        rgba = solid(z.shape, color) * np.isfinite(z)[..., None]  # clear: no depth
        neg = z < 0
        img = DepthImage(rgba, np.where(neg, 1, z), cam, list(lights), channels or {})
        if not neg.any():
            write_depth_image(img, path)
            return str(path)
        buf = to_imagebuf(img)
        h, w = z.shape
        assert buf.set_pixels(oiio.ROI(0, w, 0, h, 0, 1, 4, 5), z[..., None])
        atomic_write(buf, path)
        return str(path)

    return write


@pytest.fixture
def pair(tmp_path, write_image, camera):
    """a.exr (red; depth 3 on the left half, 5 on the right) and b.exr (blue, 4)."""
    h, w = camera.height, camera.width
    za = np.full((h, w), 5.0, np.float32)
    za[:, : w // 2] = 3.0
    zb = np.full((h, w), 4.0, np.float32)
    a = write_image(
        tmp_path / "a.exr", za, (1, 0, 0), lights=[Light("point", (1, 5, 1))]
    )
    b = write_image(
        tmp_path / "b.exr", zb, (0, 0, 1), lights=[Light("point", (-1, 5, 1))]
    )
    return a, b
