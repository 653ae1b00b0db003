"""Hard cases: the same output for any thread count, between runs, at any size.

Why hard: parallel kernels and ray casting split work by thread; any
reduction whose order depends on the split changes the last bits.
What is correct: bit-identical outputs for 1 and 2 threads and between runs;
a 4K composite equals the 1080p one on the same content up to resolution.
"""

import numpy as np
import pytest

from reshadow.composite import zcomposite


def _layers(h, w):
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    za = 5 + (xx - w / 2) * (4.0 / w)
    zb = 5 - (xx - w / 2) * (4.0 / w) + (yy - h / 2) * (1.0 / h)
    a = np.zeros((h, w, 4), np.float32)
    b = np.zeros((h, w, 4), np.float32)
    a[...] = (0.8, 0.1, 0.1, 1.0)
    b[...] = (0.1, 0.1, 0.8, 1.0)
    return a, za.astype(np.float32), b, zb.astype(np.float32)


def test_composite_same_for_any_thread_count():
    numba = pytest.importorskip("numba")
    a, za, b, zb = _layers(270, 480)
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = zcomposite(a, za, b, zb, engine="numba")
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        two = zcomposite(a, za, b, zb, engine="numba")
    finally:
        numba.set_num_threads(old)
    np.testing.assert_array_equal(one[0], two[0])
    np.testing.assert_array_equal(one[1], two[1])
    again = zcomposite(a, za, b, zb, engine="numba")
    np.testing.assert_array_equal(one[0], again[0])


@pytest.mark.slow
def test_composite_4k_matches_1080p_up_to_resolution():
    a, za, b, zb = _layers(1080, 1920)
    small, _ = zcomposite(a, za, b, zb)
    A, ZA, B, ZB = _layers(2160, 3840)
    big, _ = zcomposite(A, ZA, B, ZB)
    # Box-downsample the 4K result: the crossing's coverage agrees
    down = big.reshape(1080, 2, 1920, 2, 4).mean((1, 3))
    assert np.abs(down - small).mean() < 2e-3
    assert np.isfinite(big).all()


def test_reshadow_same_for_any_thread_count_and_run():
    pytest.importorskip("embreex")
    numba = pytest.importorskip("numba")
    from reshadow.shadows import reshadow_pair
    from reshadow.testing import default_scene
    from reshadow.testing.render import render

    scene = default_scene()
    ball = render(scene, layers=["ball"], width=64, height=48, supersample=1)
    plane = render(scene, layers=["plane"], width=64, height=48, supersample=1)
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        r1 = reshadow_pair(ball, plane)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        r2 = reshadow_pair(ball, plane)
    finally:
        numba.set_num_threads(old)
    r3 = reshadow_pair(ball, plane)
    for x, y, z in zip(r1, r2, r3, strict=True):
        np.testing.assert_array_equal(x.rgba, y.rgba)
        np.testing.assert_array_equal(x.rgba, z.rgba)
        np.testing.assert_array_equal(x.channels["shadow"], y.channels["shadow"])
