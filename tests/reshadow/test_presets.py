"""Tests of reshadow.presets: the quality presets and their resolution."""

from __future__ import annotations

import pytest

from reshadow.presets import BASE, PRESETS, QUALITIES, preset_options, resolve


def test_the_three_presets_exist_cheapest_first():
    assert QUALITIES == ("draft", "default", "final")
    for name in QUALITIES:
        opts = preset_options(name)
        assert set(BASE) <= set(opts)
        assert opts["method"] in ("raycast", "shadowmap", "screenspace")


def test_presets_are_ordered_by_cost_in_shadow_queries():
    # Work, not time: shadow queries (receiver point x light sample) of the
    # whole reshadowing of a soft-shadow scene, per preset
    pytest.importorskip("embreex")
    from reshadow import _instrument
    from reshadow.render import render
    from reshadow.scene import EXAMPLE_SCENES, load_scene
    from reshadow.shadow_methods import reshadow_layers

    scene = load_scene(EXAMPLE_SCENES / "soft_light.toml")
    a, b = (
        render(scene, layers=[n], width=32, height=24, supersample=1)
        for n in ("ball", "plane")
    )
    work = []
    for name in QUALITIES:
        with _instrument.counting() as c:
            reshadow_layers(a, b, quality=name)
            work.append(c["shadow_queries"])
    assert work[0] < work[1] < work[2]


def test_knobs_grow_with_quality():
    o = [preset_options(q) for q in QUALITIES]
    for lo, hi in zip(o[:-1], o[1:], strict=True):
        assert lo["samples"] <= hi["samples"]
        assert lo["supersample"] <= hi["supersample"]
        assert lo["density"] >= hi["density"]
        assert lo.get("receiver_density", 1) >= hi.get("receiver_density", 1)
    assert o[-1]["method"] == "raycast"  # the exact backend at the top


def test_resolve_explicit_over_preset_and_foreign_knobs_dropped(monkeypatch):
    assert resolve(None) == BASE
    assert resolve("final", samples=3)["samples"] == 3
    assert resolve("final", samples=None)["samples"] == PRESETS["final"]["samples"]
    # A preset's backend knobs go with a change of method, its others stay
    sm = {"method": "shadowmap", "resolution": 512, "density": 2}
    monkeypatch.setitem(PRESETS, "draft", sm)
    assert resolve("draft")["resolution"] == 512
    got = resolve("draft", method="screenspace")
    assert "resolution" not in got and got["density"] == 2


def test_unknown_preset_is_an_error():
    with pytest.raises(ValueError, match="`quality` must be one of 'draft'"):
        preset_options("ultra")
    with pytest.raises(ValueError, match="`quality` must be one of"):
        resolve("ultra")


def test_draft_receiver_density_is_dropped_with_another_method():
    # receiver_density is the ray-cast backend's own knob
    assert resolve("draft")["receiver_density"] == 2
    assert "receiver_density" not in resolve("draft", method="shadowmap")
