"""Surfaces from depth images: the front, its back, the hidden parts.

* :mod:`.reconstruction`: :func:`reconstruct`, the visible-surface
  reconstruction of thesis section 4.1 with the back and hidden completions;
* :mod:`.mesh`: the :class:`Mesh` it returns;
* :mod:`.front`: the front triangle grid and :func:`segments`;
* :mod:`.back`: back completion ('mirror', 'slab', 'auto');
* :mod:`.hidden`: :func:`complete_hidden`, the parts of a region that its
  occluders hide;
* :mod:`.terraces`: :func:`deterrace`, smooth geometry from quantized depth.

Names load on first use.
"""

from __future__ import annotations

from reshadow._lazy import attributes

#: Public name -> module that defines it (imported on first use).
_LAZY = {
    "Mesh": "reshadow.surface.mesh",
    "reconstruct": "reshadow.surface.reconstruction",
    "planar_zback": "reshadow.surface.reconstruction",
    "back_limit": "reshadow.surface.reconstruction",
    "BACKS": "reshadow.surface.reconstruction",
    "HIDDEN": "reshadow.surface.reconstruction",
    "segments": "reshadow.surface.front",
    "complete_hidden": "reshadow.surface.hidden",
    "deterrace": "reshadow.surface.terraces",
    "quantization_offset": "reshadow.surface.terraces",
}

__all__ = sorted(_LAZY)


__getattr__, __dir__ = attributes(__name__, _LAZY)
