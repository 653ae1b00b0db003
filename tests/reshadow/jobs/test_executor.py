"""Tests of running a plan: every shadow step is the engine's, the one
reshadow_pair runs (dome lights, the receiver's own shadows)."""

from __future__ import annotations

import numpy as np
import pytest

from reshadow.io import read_depth_image, write_depth_image
from reshadow.jobs import LayerInput, build_plan, execute, load_job
from reshadow.shadows import reshadow_pair
from reshadow.testing import load_scene
from reshadow.testing.render import render
from reshadow.testing.scene import EXAMPLE_SCENES

pytest.importorskip("embreex")

W, H = 48, 36

JOB = """
output = "out/comp.exr"

[[layers]]
name = "ball"
file = "in/ball.exr"

[[layers]]
name = "plane"
file = "in/plane.exr"
"""


def _images(scene_file):
    """Layers "ball" and "plane" of an example scene, tiny."""
    scene = load_scene(EXAMPLE_SCENES / scene_file)
    return {
        n: render(scene, layers=[n], width=W, height=H, supersample=1)
        for n in ("ball", "plane")
    }


def _same_as_pair(res, ball, plane, **knobs):
    """The plan's layers are reshadow_pair's, bit for bit."""
    a2, b2 = reshadow_pair(ball, plane, **knobs)
    for name, w in (("ball", a2), ("plane", b2)):
        got = res.layers[name]
        assert np.array_equal(got.rgba, w.rgba), name
        assert got.channels.keys() == w.channels.keys()
        for c in w.channels:
            assert np.array_equal(got.channels[c], w.channels[c], equal_nan=True)


@pytest.mark.parametrize("shadows", [None, {"quality": "draft"}])
def test_a_dome_lit_plan_equals_reshadow_pair(shadows):
    # The ball hides part of the sky from the plane (and the plane from the
    # ball): the plan darkens by it as the library does
    images = _images("dome_ball.toml")
    plan = build_plan([LayerInput(n, im) for n, im in images.items()],
                      shadows=shadows)  # fmt: skip
    assert any(light.type == "dome" for light in plan.lights)
    assert plan.traces[("ball", "plane")] == [0, 1]
    res = execute(plan)
    _same_as_pair(res, images["ball"], images["plane"], **(shadows or {}))


def test_a_dome_lit_job_file_equals_reshadow_pair(tmp_path):
    (tmp_path / "in").mkdir()
    for name, im in _images("dome_ball.toml").items():
        write_depth_image(im, tmp_path / "in" / f"{name}.exr")
    (tmp_path / "job.toml").write_text(JOB)
    res = execute(build_plan(load_job(tmp_path / "job.toml")))
    ball, plane = (read_depth_image(tmp_path / "in" / f"{n}.exr")
                   for n in ("ball", "plane"))  # fmt: skip
    _same_as_pair(res, ball, plane)
    # The sky the ball hides darkens the plane under it
    assert res.layers["plane"].rgba[..., :3].sum() < plane.rgba[..., :3].sum()


@pytest.mark.parametrize("scene_file", ["ball_over_plane.toml", "dome_ball.toml"])
def test_a_selfmap_plan_equals_reshadow_pair(scene_file):
    # A plan with 'selfmap' runs each receiver's own shadow map, as
    # reshadow_pair runs it, whatever the plan culls
    images = _images(scene_file)
    layers = [LayerInput(n, im) for n, im in images.items()]
    plan = build_plan(layers, shadows={"double": "selfmap"})
    res = execute(plan)
    _same_as_pair(res, images["ball"], images["plane"], settings=plan.shadows)
