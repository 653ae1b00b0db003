"""Ray-casting backends behind one interface (after trimesh's ``ray`` package).

Each backend module provides ``build(vertices, faces) -> scene`` where the
scene has ``occluded(origins, directions, tmax) -> bool array`` and
``intersect(origins, directions) -> (t, prim_id)``. :func:`get_backend` picks
one by name; ``'auto'`` takes the fastest installed (measured in
``examples/bench_reshadow.py``).
"""

from __future__ import annotations

import importlib

__all__ = ["get_backend", "available_backends", "BACKENDS"]

#: Backend name -> (module, the import it needs).
BACKENDS = {
    # Embree 4 through ctypes + numba: zero-copy geometry, compiled ray loop
    # (build ~3x and queries ~2x faster than embreex at 1080p: see
    # examples/bench_reshadow.py); needs embreex for the library itself
    "embree_direct": ("reshadow.shadows.ray._embree_direct", "numba"),
    "embree": ("reshadow.shadows.ray._embree", "embreex"),
}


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
    """The backend module called `engine` ('auto' = the fastest installed)."""
    if engine == "auto":
        names = available_backends()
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
