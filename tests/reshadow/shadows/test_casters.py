"""Tests of reshadow.shadows.casters: each image's casters and frame."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from _box_scene import box_and_ground

from reshadow.shadows.casters import Frame, ImageCasters
from reshadow.shadows.settings import resolve
from reshadow.shadows.shares import receiver_frame


@pytest.mark.parametrize("depth", ["planar", "ray"])
@pytest.mark.parametrize("share", [0.05, 0.6])
def test_a_frames_pixels_are_the_whole_frames(depth, share):
    # Frame.at makes the points and normals of the pixels asked for (their
    # own rays for a few, every pixel's points once for most): the values
    # of the whole frame, bit for bit, and no whole frame made
    image, _ = box_and_ground(size=(64, 48))  # the box: some pixels have no depth
    if depth == "ray":
        _, d = image.camera.rays()
        image = replace(image, z=(image.z / d[..., 2]).astype(np.float32),
                        camera=replace(image.camera, depth="ray"))  # fmt: skip
    pts, nrm = receiver_frame(image)
    rng = np.random.default_rng(3)
    pick = np.flatnonzero(rng.random(image.z.size) < share)
    rows, cols = np.divmod(pick, image.z.shape[1])
    frame = Frame(image)
    p, n = frame.at(rows, cols)
    assert not frame.made
    np.testing.assert_array_equal(p, pts[rows, cols])
    np.testing.assert_array_equal(n, nrm[rows, cols])
    p2, n2 = frame.at(rows[:7], cols[:7])  # a second call: its kept depth
    np.testing.assert_array_equal(p2, pts[rows[:7], cols[:7]])
    np.testing.assert_array_equal(n2, nrm[rows[:7], cols[:7]])
    assert np.isnan(p).any() and np.isfinite(p).any()  # pixels without depth too
    # the whole frame, from the caster's shared points, once it is made
    frame = Frame(image, ImageCasters(image, resolve()).points)
    frame()
    assert frame.made
    p, n = frame.at(rows, cols)
    np.testing.assert_array_equal(p, pts[rows, cols])
