"""Ray-casting backends behind one interface (after trimesh's ``ray`` package).

Each backend module provides ``build(vertices, faces) -> scene`` where the
scene has ``occluded(origins, directions, tmax) -> bool array`` and
``intersect(origins, directions) -> (t, prim_id)``. :func:`get_backend` picks
one by name; ``'auto'`` takes the fastest installed BVH backend (measured in
``examples/bench_reshadow.py``).

'heightfield' (:mod:`._heightfield`) needs no BVH: it bins the triangles in
the screen of the camera the mesh was reconstructed in, so its ``build``
also takes ``camera=`` and ``origin=`` (the local frame's origin) and gives
None for a mesh that camera does not see wholly in front of it.
:class:`reshadow.shadows.caster.ShadowCaster` with ``engine='auto'`` uses it
whenever it is given the caster's camera and the mesh fits, and the fastest
BVH backend otherwise (no camera: a bare mesh, a decimated one); an explicit
``'embree_direct'`` or ``'embree'`` always builds the BVH. Both answer the
same ray for ray, but for rays that touch an edge or a vertex within
float32 rounding.

Two scenes answer for a depth image's reconstruction before (or instead
of) building it, and are not picked by name: :mod:`._proxy` (which rays
may meet it) and :mod:`._plane` (a caster that is one plane, answered by
the plane and the triangles near its outline only; what
:func:`reshadow.shadows.geometry.build_caster` takes under
``engine='auto'``).
"""

from __future__ import annotations

import importlib

__all__ = ["get_backend", "available_backends", "BACKENDS", "NEEDS_CAMERA"]

#: Backend name -> (module, the import it needs).
BACKENDS = {
    # Screen grid of the caster's camera + min-max pyramid, exact float64
    # watertight triangle tests: no BVH build (needs the camera)
    "heightfield": ("reshadow.shadows.ray._heightfield", "_reshadow_native"),
    # Embree 4 through ctypes + numba: zero-copy geometry, compiled ray loop
    # (build ~3x and queries ~2x faster than embreex at 1080p: see
    # examples/bench_reshadow.py); needs embreex for the library itself
    "embree_direct": ("reshadow.shadows.ray._embree_direct", "numba"),
    "embree": ("reshadow.shadows.ray._embree", "embreex"),
}

#: Backends whose ``build`` needs the mesh's camera (not picked by 'auto' here).
NEEDS_CAMERA = frozenset({"heightfield"})


def available_backends() -> list[str]:
    """Names of the backends whose library imports here."""
    out = []
    for name, (_, dep) in BACKENDS.items():
        try:
            importlib.import_module(dep)
        except ImportError:
            continue
        out.append(name)
    return out


def get_backend(engine: str = "auto"):
    """The backend module called `engine` ('auto' = the fastest installed BVH)."""
    if engine == "auto":
        names = [n for n in available_backends() if n not in NEEDS_CAMERA]
        if not names:
            raise ImportError(
                "ray casting needs the dependency 'embreex'; install with: "
                "pip install embreex"
            )
        engine = names[0]
    if engine not in BACKENDS:
        raise ValueError(
            f"`engine` must be one of 'auto', {', '.join(map(repr, BACKENDS))}, "
            f"got {engine!r}"
        )
    module, dep = BACKENDS[engine]
    try:
        importlib.import_module(dep)
    except ImportError:
        raise ImportError(
            f"engine {engine!r} needs the dependency '{dep}'; install with: "
            f"pip install {dep}"
        ) from None
    return importlib.import_module(module)
