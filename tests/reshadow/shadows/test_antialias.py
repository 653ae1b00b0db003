"""Sub-pixel receiver points and antialiased shadow edges."""

from __future__ import annotations

import numpy as np
import pytest

from reshadow.camera import Camera
from reshadow.shadows import antialias
from reshadow.shadows.caster import grid_normals


def _tilted_plane():
    w, h = 64, 48
    cam = Camera.look_at((0, 3, 8), (0, 0, 0), fov=45, width=w, height=h)
    o, d = cam.rays()
    n0 = np.array([0.0, 0.8, 0.6])
    z = o[..., 2] + (5.0 - o @ n0) / (d @ n0) * d[..., 2]
    z[20:24, 30:34] = np.nan
    return cam, z


def test_selected_pixels_get_the_points_of_the_whole_grid():
    cam, z = _tilted_plane()
    centre = cam.points(z)
    nrm = grid_normals(centre)
    off = (-1 / 3, 1 / 3)
    every = antialias.subpixel_points(cam, z, centre, nrm, off)
    rng = np.random.default_rng(3)
    rows = rng.integers(0, z.shape[0], 200)
    cols = rng.integers(0, z.shape[1], 200)
    some = antialias.subpixel_points(cam, z, centre, nrm, off, (rows, cols))
    assert some.shape == (200, 3)
    np.testing.assert_allclose(some, every[rows, cols], rtol=1e-12, atol=1e-12)


def test_edges_are_where_a_fraction_jumps():
    f = np.zeros((2, 10, 12), np.float32)
    f[0, :, 6:] = 1.0  # a hard edge between columns 5 and 6
    f[1] = np.linspace(0, 0.9, 12)[None, :]  # a wide penumbra: smooth
    f[:, 0, 0] = np.nan  # no depth
    edges = antialias.edge_pixels(f)
    want = np.zeros((10, 12), bool)
    want[:, 5:7] = True
    np.testing.assert_array_equal(edges, want)
    # no depth next to a lit pixel is no edge; a jump of exactly EDGE_JUMP neither
    g = np.full((1, 4, 4), np.nan, np.float32)
    g[0, :, :2] = 0.0
    g[0, :, 3] = antialias.EDGE_JUMP
    assert not antialias.edge_pixels(g).any()


def _edge_pixels_numpy(fractions, jump):
    """The rule in numpy: each light's max less min over the 3 x 3 (the
    pixels with a value, the image's border clipping it), in float32."""
    edges = np.zeros(fractions.shape[1:], bool)
    for f in fractions:
        good = np.isfinite(f)
        hi = np.pad(np.where(good, f, -np.inf), 1, constant_values=-np.inf)
        lo = np.pad(np.where(good, f, np.inf), 1, constant_values=np.inf)
        h, w = f.shape
        win = [(dy, dx) for dy in range(3) for dx in range(3)]
        top = np.max([hi[dy : dy + h, dx : dx + w] for dy, dx in win], axis=0)
        low = np.min([lo[dy : dy + h, dx : dx + w] for dy, dx in win], axis=0)
        edges |= good & ((top - low) > np.float32(jump))
    return edges


@pytest.mark.parametrize("shape", [(3, 40, 57), (1, 1, 1), (2, 1, 9), (1, 7, 1)])
def test_edge_pixels_are_the_rule_in_numpy(shape, rng):
    f = rng.choice(np.float32([0, 0.1, 0.25, 0.5, 0.75, 1.0]), shape)
    f = f + rng.normal(size=shape).astype(np.float32) * 1e-7
    f[rng.random(shape) < 0.2] = np.nan
    f[rng.random(shape) < 0.02] = np.inf
    for jump in (antialias.EDGE_JUMP, 0.1, 0.5):
        got = antialias.edge_pixels(f, jump=jump)
        np.testing.assert_array_equal(got, _edge_pixels_numpy(f, jump))


@pytest.fixture(scope="module")
def ball_and_plane():
    pytest.importorskip("embreex")
    from reshadow.testing import load_scene
    from reshadow.testing.render import render
    from reshadow.testing.scene import EXAMPLE_SCENES

    scene = load_scene(EXAMPLE_SCENES / "ball_over_plane.toml")
    kw = dict(width=64, height=48, supersample=1)
    return tuple(render(scene, layers=[n], **kw) for n in ("ball", "plane"))


@pytest.mark.parametrize("method", ["raycast", "shadowmap"])
def test_edge_pixels_take_the_supersampled_value_the_rest_keep_theirs(
    ball_and_plane, method
):
    from reshadow.shadows.engine import blocked_fractions
    from reshadow.shadows.geometry import build_caster
    from reshadow.shadows.settings import resolve

    ball, plane = ball_and_plane
    lights = [lt.transformed(ball.camera.world_to_camera) for lt in ball.lights]

    def fractions(**kw):
        s = resolve(method=method, **kw)
        return blocked_fractions(plane, build_caster(ball, s), lights, s)

    one = fractions(antialias=1)
    edges = antialias.edge_pixels(one)
    assert edges.sum() > 20
    got = fractions(antialias=4)
    four = fractions(antialias=1, supersample=4)
    # away from the edges, the one ray; on them, 4 x 4 sub-samples
    np.testing.assert_array_equal(got[:, ~edges], one[:, ~edges])
    np.testing.assert_allclose(got[:, edges], four[:, edges], atol=0.13)
    assert np.abs(got[:, edges] - four[:, edges]).mean() < 0.01
    # the outline's own pixels (a third or so of the band) partly shadowed
    partial = (got > 0) & (got < 1)
    assert not ((one > 0) & (one < 1)).any()
    assert partial.sum() > 0.1 * edges.sum()


def test_edge_sub_samples_are_cast_exactly_under_receiver_density(ball_and_plane):
    # The draft preset's receiver_density must not treat the (sub-samples,
    # edge pixels) stack as an image and interpolate across it
    from reshadow.shadows.engine import blocked_fractions
    from reshadow.shadows.geometry import build_caster
    from reshadow.shadows.settings import resolve

    ball, plane = ball_and_plane
    lights = [lt.transformed(ball.camera.world_to_camera) for lt in ball.lights]
    s = resolve(antialias=3)
    caster = build_caster(ball, s, labels=None)
    one = blocked_fractions(plane, caster, lights, resolve(antialias=1))
    edges = antialias.edge_pixels(one)
    want = blocked_fractions(plane, caster, lights, s)
    draft = resolve(antialias=3, receiver_density=2)
    got = blocked_fractions(plane, caster, lights, draft)
    np.testing.assert_array_equal(got[:, edges], want[:, edges])


def test_edge_sub_samples_of_an_area_light_are_cast_exactly(
    ball_and_plane, monkeypatch
):
    # Regression: an area light's receivers are sparse by default, and the
    # edge pass's (sub-samples, edge pixels) stack of points was taken for
    # an image and interpolated across
    import functools
    from dataclasses import replace

    from reshadow.shadows.backends import raycast
    from reshadow.shadows.engine import blocked_fractions
    from reshadow.shadows.geometry import build_caster
    from reshadow.shadows.settings import resolve

    ball, plane = ball_and_plane
    lights = [
        replace(lt, type="sphere", radius=0.3).transformed(ball.camera.world_to_camera)
        for lt in ball.lights
        if lt.type == "point"
    ]
    s = resolve(antialias=3, samples=8)
    caster = build_caster(ball, s, labels=None)
    real, stacks = raycast.fraction, []

    @functools.wraps(real)  # the edge pass reads the backend's keywords
    def fraction(pts, *a, **k):
        out = real(pts, *a, **k)
        if np.ndim(pts) == 3 and np.shape(pts)[0] == 9:
            # each sub-sample as its own point, cast at every point
            flat = real(np.reshape(pts, (-1, 1, 3)), *a,
                        **{**k, "normals": np.reshape(k["normals"], (-1, 1, 3)),
                           "receiver_density": 1})  # fmt: skip
            stacks.append((out, flat.reshape(out.shape)))
        return out

    monkeypatch.setattr(raycast, "fraction", fraction)
    f = blocked_fractions(plane, caster, lights, s)
    assert stacks and np.nanmax(f) > 0.9
    for got, want in stacks:
        np.testing.assert_array_equal(got, want)
