"""How dark reshadowed shadows are, against the reference renderer's full render.

The scenes of the shadow-amount issue at a small size: two point lights lit
directly (every pixel's light is theirs), and a ball over a plane under a
dome (a sky the ball hides from the plane beside it).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from reshadow.composite import zcomposite
from reshadow.io import without_light_groups
from reshadow.shadows import reshadow_pair
from reshadow.testing import load_scene
from reshadow.testing.metrics import psnr
from reshadow.testing.render import render
from reshadow.testing.scene import EXAMPLE_SCENES

pytest.importorskip("embreex")

#: The full render's direct light against the composite's where both see
#: the same: point lights have no sampling noise, so float32 rounding only.
DIRECT_NOISE = 1e-5
#: How far a pixel's lost fraction may be from the render's own (the
#: issue's bar).
RATIO_TOL = 0.02

KW = dict(width=96, height=72, supersample=2)


def _layers(name, **kw):
    scene = load_scene(EXAMPLE_SCENES / f"{name}.toml")
    la, lb = scene.layers[:2]
    full = render(scene, light_groups=True, **KW, **kw)
    a = render(scene, layers=[la], light_groups=True, **KW, **kw)
    b = render(scene, layers=[lb], light_groups=True, **KW, **kw)
    return full, a, b


def _composite(a, b, **kw):
    a2, b2 = reshadow_pair(a, b, **kw)
    return zcomposite(a2.rgba, a2.z, b2.rgba, b2.z)[0]


def test_two_lights_shadowed_pixels_lose_the_render_s_fraction():
    full, a, b = _layers("direct_two_lights")
    plain = zcomposite(a.rgba, a.z, b.rgba, b.z)[0]
    ours = _composite(
        without_light_groups(a), without_light_groups(b)
    )  # radiometry alone
    # Plane pixels in the shadow of exactly one light, away from the edges
    groups = {n: np.stack([full.channels[f"{n}.{c}"] for c in "RGB"], -1)
              for n in ("near", "far")}  # fmt: skip
    seen = {n: np.stack([b.channels[f"{n}.{c}"] for c in "RGB"], -1) for n in groups}
    plane = (b.z < a.z) & (b.rgba[..., 3] > 0.999)
    blocked = {n: groups[n].sum(-1) < 1e-6 * seen[n].sum(-1).max() for n in groups}
    lit = {n: np.abs(groups[n] - seen[n]).sum(-1) < 1e-6 for n in groups}
    one = plane & ((blocked["near"] & lit["far"]) | (blocked["far"] & lit["near"]))
    # ... whose 3 x 3 neighbourhood is too (the edges' pixels are integrated
    # over other sub-samples than the render's)
    one = cv2.erode(one.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert one.sum() > 30
    with np.errstate(invalid="ignore", divide="ignore"):
        want = full.rgba[..., :3].sum(-1) / plain[..., :3].sum(-1)
        got = ours[..., :3].sum(-1) / plain[..., :3].sum(-1)
    assert np.abs(got - want)[one].max() < RATIO_TOL
    # The thesis' constant misses it by far
    thesis = _composite(without_light_groups(a), without_light_groups(b), strength=0.5)
    with np.errstate(invalid="ignore", divide="ignore"):
        off = thesis[..., :3].sum(-1) / plain[..., :3].sum(-1)
    assert np.abs(off - want)[one].max() > 5 * RATIO_TOL


def test_with_light_groups_the_composite_is_the_full_render_s_direct_light():
    full, a, b = _layers("direct_two_lights")
    ours = _composite(a, b)
    # Away from the shadows' and silhouettes' outlines (rays through pixel
    # centres against the render's 2x2 sub-samples), the same light
    inner = np.ones(full.shape, bool)
    for ch in (full.channels["shadow"], full.rgba[..., 3]):
        edge = (ch > 0.001) & (ch < 0.999)
        grown = edge.copy()
        for axis in (0, 1):
            grown |= np.roll(edge, 1, axis) | np.roll(edge, -1, axis)
        inner &= ~grown
    diff = np.abs(ours[..., :3] - full.rgba[..., :3]).max(-1)
    assert inner.sum() > 0.8 * inner.size
    assert diff[inner].max() < DIRECT_NOISE


def test_a_dome_lit_ball_gains_its_contact_darkening():
    full, a, b = _layers("dome_ball", light_samples=64)
    plain = zcomposite(a.rgba, a.z, b.rgba, b.z)[0]
    ours = _composite(without_light_groups(a), without_light_groups(b))
    assert psnr(ours, full.rgba) >= psnr(plain, full.rgba) + 6.0
    # Nothing gets brighter than its input, and no NaN
    assert np.isfinite(ours).all()
    assert (ours[..., :3] <= np.maximum(plain[..., :3], 0) + 1e-6).all()


def test_antialiased_shadow_edges_come_closer_to_the_render():
    # The render integrates each pixel's footprint; one ray a pixel makes a
    # staircase of the outlines, n x n rays where they cross do not
    full, a, b = _layers("direct_two_lights")
    a, b = without_light_groups(a), without_light_groups(b)
    one = psnr(_composite(a, b, antialias=1), full.rgba)
    default = psnr(_composite(a, b), full.rgba)
    everywhere = psnr(_composite(a, b, antialias=1, supersample=3), full.rgba)
    assert default > one + 3.0
    assert default > everywhere - 0.5
