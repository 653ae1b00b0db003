"""Reshadowing: settings, the engine, and applying shadows to colour.

* :mod:`.knobs`: every knob declared once as data (:data:`KNOBS`) and the
  presets (:data:`PRESETS`), importable without numpy;
* :mod:`.settings`: :class:`ShadowSettings` and :func:`resolve`;
* :mod:`.engine`: prepare, build the caster, blocked fractions, filter,
  apply: :func:`reshadow_pair` and :func:`cast_shadow_maps`;
* :mod:`.apply`: :func:`apply_shadow`, the thesis' darkening (5.3) and its
  double-shadow remedies (5.4).

Names load on first use, so that ``reshadow.shadows.knobs`` stays light.
"""

from __future__ import annotations

import importlib

_WHERE = {
    "DOUBLE_MODES": "apply",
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
