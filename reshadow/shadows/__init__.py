"""Reshadowing: lights, shadow casting, filtering and applying shadows.

* :mod:`.knobs`: every knob declared once as data (:data:`KNOBS`) and the
  presets (:data:`PRESETS`), importable without numpy;
* :mod:`.settings`: :class:`ShadowSettings` and :func:`resolve`;
* :mod:`.lights`: :class:`Light`, the lights of the contract's
  ``reshadow:lights`` and their shares of the light;
* :mod:`.caster`: :class:`ShadowCaster` and :func:`shadow_fraction`, exact
  shadow rays against a reconstruction;
* :mod:`.backends`: the shadow backends behind one interface (raycast,
  shadowmap, screenspace);
* :mod:`.ray`: the Embree ray-casting layer under them;
* :mod:`.filtering`: :func:`filter_shadow_map`, smoothing blocked fractions;
* :mod:`.engine`: prepare, build the caster, blocked fractions, filter,
  apply: :func:`reshadow_pair` and :func:`cast_shadow_maps`;
* :mod:`.geometry`: the engine's first two stages, each image's geometry
  prepared and its caster built;
* :mod:`.apply`: :func:`apply_shadow`, the thesis' darkening (5.3) and its
  double-shadow remedies (5.4).

Names load on first use, so that ``reshadow.shadows.knobs`` stays light.
"""

from __future__ import annotations

import importlib

_WHERE = {
    "DOUBLE_MODES": "apply",
    "Light": "lights",
    "lights_from_json": "lights",
    "lights_to_json": "lights",
    "ShadowCaster": "caster",
    "shadow_fraction": "caster",
    "filter_shadow_map": "filtering",
    "apply_shadow": "apply",
    "cast_shadow_maps": "engine",
    "reshadow_pair": "engine",
    "KNOBS": "knobs",
    "PRESETS": "knobs",
    "QUALITIES": "knobs",
    "SettingsError": "knobs",
    "ShadowSettings": "settings",
    "resolve": "settings",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_WHERE))
