"""Downstream figures of the segmentation experiments (segmentation.experiments)."""

from __future__ import annotations

import pytest

from reshadow.testing.scene import EXAMPLE_SCENES
from segmentation.experiments import run_experiments


def _rows(scene, width=320, height=240):
    _, rows = run_experiments(
        [EXAMPLE_SCENES / f"{scene}.toml"],
        methods=("none", "canny"),
        width=width,
        height=height,
        backs=("auto",),
    )
    return {(r["method"], r["back"]): r for r in rows}


@pytest.mark.slow
def test_occluding_scene_needs_segmentation():
    # A sphere in front of a pillar in one caster image: the Canny regions
    # reconstruct each alone (no curtain across the jump), and the shadow
    # matches the full render; without them the curtain casts false shadow
    # (the layers carry Zback, so that both know how deep the pillar is)
    rows = _rows("occluding")
    seg, plain = rows[("canny", "auto")], rows[("none", "auto")]
    assert seg["shadow_iou"] >= 0.95
    assert plain["shadow_iou"] < seg["shadow_iou"] - 0.03
    assert plain["false_px"] > 2.5 * seg["false_px"]
    # hidden completion keeps it
    assert rows[("canny", "auto+hidden")]["shadow_iou"] >= 0.95


@pytest.mark.slow
def test_box_standing_on_the_receiver():
    rows = _rows("box_on_plane")
    assert rows[("canny", "auto")]["shadow_iou"] >= 0.95
