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

from reshadow._lazy import attributes

_LAZY = {
    "DOUBLE_MODES": "reshadow.shadows.apply",
    "Light": "reshadow.shadows.lights",
    "lights_from_json": "reshadow.shadows.lights",
    "lights_to_json": "reshadow.shadows.lights",
    "ShadowCaster": "reshadow.shadows.caster",
    "shadow_fraction": "reshadow.shadows.caster",
    "filter_shadow_map": "reshadow.shadows.filtering",
    "apply_shadow": "reshadow.shadows.apply",
    "cast_shadow_maps": "reshadow.shadows.engine",
    "reshadow_pair": "reshadow.shadows.engine",
    "KNOBS": "reshadow.shadows.knobs",
    "PRESETS": "reshadow.shadows.knobs",
    "QUALITIES": "reshadow.shadows.knobs",
    "SettingsError": "reshadow.shadows.knobs",
    "ShadowSettings": "reshadow.shadows.settings",
    "resolve": "reshadow.shadows.settings",
}

__all__ = sorted(_LAZY)


__getattr__, __dir__ = attributes(__name__, _LAZY)
