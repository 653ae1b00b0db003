"""Hard cases of the depth composite: ties, NaN, premultiplied alpha, flicker.

Why hard: equal depths have no nearer layer; NaN compares false both ways;
premultiplied colour must be scaled by coverage exactly once; an alpha-0
pixel with colour (a glow) is additive light, not a hole.
What is correct: the first image wins ties (documented), deterministically;
NaN is no depth on either side, symmetric, and never reaches the output; the
animation's colour does not flicker between frames.
"""

import numpy as np
import pytest

from reshadow.composite import zcomposite

FILTERS = ["auto", "none", "corner", "center"]


def _img(shape, colour, alpha=1.0):
    rgba = np.zeros((*shape, 4), np.float32)
    rgba[..., :3] = np.asarray(colour, np.float32) * alpha
    rgba[..., 3] = alpha
    return rgba


@pytest.mark.parametrize("filter", FILTERS)
def test_image_with_itself_is_itself(filter, rng):
    z = rng.uniform(1, 5, (12, 12)).astype(np.float32)
    rgba = rng.uniform(0, 1, (12, 12, 4)).astype(np.float32)
    rgba[..., :3] *= rgba[..., 3:]
    out, oz = zcomposite(rgba, z, rgba, z, filter=filter)
    # A over A: exactly what premultiplied over gives, computed once
    expect = rgba + (1 - rgba[..., 3:]) * rgba
    np.testing.assert_allclose(out, expect, rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(oz, z)


@pytest.mark.parametrize("filter", FILTERS)
def test_equal_depth_first_image_wins_deterministically(filter):
    z = np.full((8, 8), 3.0, np.float32)
    red, blue = _img((8, 8), (1, 0, 0)), _img((8, 8), (0, 0, 1))
    ab, _ = zcomposite(red, z, blue, z, filter=filter)
    ba, _ = zcomposite(blue, z, red, z, filter=filter)
    np.testing.assert_array_equal(ab, red)
    np.testing.assert_array_equal(ba, blue)
    again, _ = zcomposite(red, z, blue, z, filter=filter)
    np.testing.assert_array_equal(again, ab)


@pytest.mark.parametrize("filter", FILTERS)
@pytest.mark.parametrize("where", ["a", "b", "both"])
def test_nan_is_no_depth_symmetric(filter, where, rng):
    za = rng.uniform(1, 5, (10, 10)).astype(np.float32)
    zb = rng.uniform(1, 5, (10, 10)).astype(np.float32)
    ca, cb = _img((10, 10), (1, 0, 0)), _img((10, 10), (0, 1, 0))
    hole = np.zeros((10, 10), bool)
    hole[3:6, 3:7] = True
    for z in [za] if where == "a" else [zb] if where == "b" else [za, zb]:
        z[hole] = np.nan
    if where in ("a", "both"):
        ca[hole] = 0
    if where in ("b", "both"):
        cb[hole] = 0
    ab, zab = zcomposite(ca, za, cb, zb, filter=filter)
    ba, zba = zcomposite(cb, zb, ca, za, filter=filter)
    assert np.isfinite(ab).all() and not np.isnan(zab).any()
    np.testing.assert_allclose(ab, ba, atol=1e-6)
    np.testing.assert_array_equal(zab, zba)
    # NaN behaves exactly as +inf
    za2, zb2 = np.nan_to_num(za, nan=np.inf), np.nan_to_num(zb, nan=np.inf)
    inf, _ = zcomposite(ca, za2, cb, zb2, filter=filter)
    np.testing.assert_array_equal(ab, inf)


def test_half_alpha_foreground_over_far_background():
    z_fg, z_bg = np.full((4, 4), 1.0, np.float32), np.full((4, 4), 9.0, np.float32)
    fg, bg = _img((4, 4), (1, 0, 0), alpha=0.5), _img((4, 4), (0, 0, 1))
    out, z = zcomposite(bg, z_bg, fg, z_fg)
    np.testing.assert_allclose(out[0, 0], [0.5, 0, 0.5, 1.0], atol=1e-7)
    assert z[0, 0] == 1.0


def test_glow_pixel_stays_additive():
    """Alpha 0 with colour: premultiplied light added, never divided by alpha."""
    glow = np.zeros((4, 4, 4), np.float32)
    glow[..., :3] = 0.25
    z_glow = np.full((4, 4), 1.0, np.float32)
    bg, z_bg = _img((4, 4), (0.2, 0.2, 0.2)), np.full((4, 4), 5.0, np.float32)
    out, _ = zcomposite(glow, z_glow, bg, z_bg)
    np.testing.assert_allclose(out[..., :3], 0.45, atol=1e-6)
    np.testing.assert_allclose(out[..., 3], 1.0)
    behind, _ = zcomposite(bg, z_bg, glow, np.full((4, 4), 9.0, np.float32))
    np.testing.assert_allclose(behind[..., :3], 0.2, atol=1e-6)  # hidden


@pytest.mark.slow
def test_rotating_square_does_not_flicker():
    """The thesis' animation: frame-to-frame change stays smooth at the crossing."""
    from reshadow.testing import load_scene
    from reshadow.testing.render import render
    from reshadow.testing.scene import EXAMPLE_SCENES

    scene = load_scene(EXAMPLE_SCENES / "rotating_square.toml")
    names = scene.layers
    change = {"auto": [], "none": []}
    prev = {}
    for k in range(0, 8):
        sk = scene.at_frame(k)
        a = render(sk, layers=[names[0]], width=48, height=36, supersample=2)
        b = render(sk, layers=[names[1]], width=48, height=36, supersample=2)
        for f in change:
            out, _ = zcomposite(a.rgba, a.z, b.rgba, b.z, filter=f)
            if f in prev:
                change[f].append(np.abs(out - prev[f]).max())
            prev[f] = out
    # Every frame differs from the last (it moves), and the antialiased
    # composite never changes more from one frame to the next than the
    # point-sampled one (the thesis' temporal-aliasing point)
    assert max(change["auto"]) <= max(change["none"]) + 1e-6
