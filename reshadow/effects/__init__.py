"""Depth effects: fog, depth of field and glow (thesis appendix A.2).

The thesis lists three uses of depth beyond compositing and gives no details
("documented elsewhere"); these modules implement them from the originals and
say where they decide:

* :mod:`.atmosphere`: :func:`fog` (Duff 1985) and :func:`fog_fraction`;
* :mod:`.lens`: :func:`depth_of_field` (Potmesil & Chakravarty 1982), its
  scatter reference :func:`depth_of_field_scatter`, and
  :func:`circle_of_confusion`;
* :mod:`.halo`: :func:`glow`, halos at the emitters' depth.

Names load on first use.
"""

from __future__ import annotations

from reshadow._lazy import attributes

#: Public name -> module that defines it (imported on first use).
_LAZY = {
    "FOG_MODES": "reshadow.effects.atmosphere",
    "fog": "reshadow.effects.atmosphere",
    "fog_fraction": "reshadow.effects.atmosphere",
    "circle_of_confusion": "reshadow.effects.lens",
    "depth_of_field": "reshadow.effects.lens",
    "depth_of_field_scatter": "reshadow.effects.lens",
    "disc_kernel": "reshadow.effects.lens",
    "focal_length_pixels": "reshadow.effects._common",
    "glow": "reshadow.effects.halo",
}

__all__ = sorted(_LAZY)


__getattr__, __dir__ = attributes(__name__, _LAZY)
