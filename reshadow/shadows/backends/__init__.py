"""Shadow backends behind one interface, from exact to fast.

Every backend module has ``fraction(points, caster, lights, *, samples=1,
per_light=False, **knobs)`` returning the blocked fraction (0 lit .. 1
blocked) of receiver points (M, N, 3) in camera space, (M, N) or (L, M, N)
float32, NaN where a point is NaN; and ``CASTER``, what it takes as the
caster: ``'mesh'`` (a :class:`reshadow.surface.Mesh`) or ``'depth'`` (the
caster's depth image of the same view). A backend may also have
``fraction_of_depth(depth, camera, caster, lights, ...)``, the same from a
receiver's depth image, making only the points it needs
(the engine prefers it).

* ``raycast``: exact rays against the reconstruction (Embree), the default
  (:mod:`.raycast`, wrapping :func:`reshadow.shadows.caster.shadow_fraction`);
* ``shadowmap``: a light-space depth map of the reconstruction (Williams
  1978), knobs ``resolution``, ``bias``, ``pcf`` (:mod:`.shadowmap`);
* ``screenspace``: contact shadows marched through the caster's depth
  buffer, knobs ``steps``, ``thickness``, ``edge_threshold``, ``jitter``
  (:mod:`.screenspace`).

:mod:`reshadow.shadows.engine` runs the whole reshadowing with any of them
and the knobs of :mod:`reshadow.shadows.settings`.
"""

from __future__ import annotations

import importlib

__all__ = [
    "METHODS",
    "fraction",
    "get_method",
]

_MODULES = {
    "raycast": "reshadow.shadows.backends.raycast",
    "shadowmap": "reshadow.shadows.backends.shadowmap",
    "screenspace": "reshadow.shadows.backends.screenspace",
}


class _Registry(dict):
    """Name -> backend module, imported on first use (numba loads late)."""

    def __missing__(self, name):
        if name not in _MODULES:
            raise KeyError(name)
        mod = importlib.import_module(_MODULES[name])
        self[name] = mod
        return mod

    def __iter__(self):
        return iter(_MODULES)

    def __len__(self):
        return len(_MODULES)

    def __contains__(self, name):
        return name in _MODULES

    def keys(self):
        return _MODULES.keys()


#: The backends by name: ``METHODS["shadowmap"].fraction(...)``.
METHODS = _Registry()


def get_method(name: str):
    """The backend module called `name` (ValueError naming the choices)."""
    from ..._validation import validate_method

    return METHODS[validate_method(name, tuple(_MODULES), "method")]


def fraction(points, caster, lights, *, method: str = "raycast", **kwargs):
    """Dispatch to ``METHODS[method].fraction`` (see the module docstring)."""
    return get_method(method).fraction(points, caster, lights, **kwargs)
