"""Compositing: Porter–Duff operators and antialiased depth compositing.

* :mod:`.operators`: the twelve Porter–Duff operators of the thesis' figure
  2.1 (:func:`porter_duff`, :func:`over` ...);
* :mod:`.api`: the depth composite (:func:`zcomposite`,
  :func:`zcomposite_many`, :func:`zcoverage`, :func:`zover_fixes`), its
  filters and the choice of engine;
* :mod:`._reference`: input preparation and the numpy reference engine;
* :mod:`._sparse`: the numpy engine that computes only the pixels where the
  point test may be wrong (no numba);
* :mod:`._kernels`: the compiled (numba) engine.

Names load on first use: a plain composite does not import numba.
"""

from __future__ import annotations

from reshadow._lazy import attributes

#: Public name -> module that defines it (imported on first use).
_LAZY = {
    "PORTER_DUFF": "reshadow.composite.operators",
    "PORTER_DUFF_OPS": "reshadow.composite.operators",
    "PORTER_DUFF_ALIASES": "reshadow.composite.operators",
    "porter_duff": "reshadow.composite.operators",
    "clear": "reshadow.composite.operators",
    "copy_a": "reshadow.composite.operators",
    "copy_b": "reshadow.composite.operators",
    "over": "reshadow.composite.operators",
    "under": "reshadow.composite.operators",
    "in_": "reshadow.composite.operators",
    "mask": "reshadow.composite.operators",
    "out_": "reshadow.composite.operators",
    "stencil": "reshadow.composite.operators",
    "atop": "reshadow.composite.operators",
    "under_atop": "reshadow.composite.operators",
    "xor": "reshadow.composite.operators",
    "ZFILTERS": "reshadow.composite._reference",
    "ENGINES": "reshadow.composite.api",
    "AUTO_SPARSE_PIXELS": "reshadow.composite.api",
    "zcomposite": "reshadow.composite.api",
    "zcomposite_many": "reshadow.composite.api",
    "zcoverage": "reshadow.composite.api",
    "zover_fixes": "reshadow.composite.api",
}

__all__ = list(_LAZY)


__getattr__, __dir__ = attributes(__name__, _LAZY)
