"""Depth images in and out, by the contract (``shared/CONTRACT.md``).

This is the only core package that touches OpenImageIO. Every OIIO call is
checked: OIIO's silent ``has_error`` flag becomes an :class:`OIIOError`.

File forms
----------
* OpenEXR (first choice): float channels ``R G B A Z`` plus any extra ones
  (``shadow``, ``id``, ``P.X`` ...); the camera in the standard
  ``worldToCamera`` / ``worldToNDC`` attributes.
* TIFF (and other integer formats with enough channels): the contract's
  quantized depth (``reshadow:zbytes`` 1 to 4, ``reshadow:zmin``,
  ``reshadow:zmax``; ``V = 2^(8n) - 1`` is no depth). TIFF keeps neither
  channel names nor custom attributes, so the whole contract header is also
  written as JSON in ``ImageDescription`` and read back from there.
* PNG holds at most four channels and only string metadata: RGBA goes to the
  named file and the quantized depth to ``<stem>.Z.png`` beside it (the
  contract's "depth-only image given beside an RGBA image"); the contract
  attributes are written as text chunks (matrices as 16 numbers).

Modules
-------
* :mod:`.read`: :func:`read_depth_image`, :func:`from_imagebuf`; its
  helpers :mod:`.layers` (the view layers of multi-part and multi-layer
  files) and :mod:`.deep` (deep images flattened);
* :mod:`.write`: :func:`write_depth_image`, :func:`to_imagebuf`,
  :func:`write_preview_png`;
* :mod:`.atomic`: :func:`atomic_write`, :func:`atomic_write_strips`;
* :mod:`.quantized`: the contract's integer depth
  (:func:`quantize_depth`, :func:`dequantize_depth`, :func:`depth_sidecar`);
* :mod:`.pfm`: Middlebury's portable float maps (:func:`read_pfm`,
  :func:`write_pfm`);
* :mod:`.usd`: the shot's camera and lights from a USD stage
  (:func:`read_shot`);
* :mod:`.lightgroups`: light-group layers by their renderers' names
  (:func:`light_groups`, :func:`light_group_channels`,
  :func:`match_light_groups`, :func:`without_light_groups`).

The depth image itself is :class:`reshadow.image.DepthImage`; the errors
are :mod:`reshadow.errors`' (re-exported here). Names load on first use.
"""

from __future__ import annotations

from reshadow._lazy import attributes

#: Public name -> module that defines it (imported on first use).
_LAZY = {
    "read_depth_image": "reshadow.io.read",
    "from_imagebuf": "reshadow.io.read",
    "reads_as_imagebuf": "reshadow.io.read",
    "Z_NAMES": "reshadow.io.read",
    "write_depth_image": "reshadow.io.write",
    "write_preview_png": "reshadow.io.write",
    "to_imagebuf": "reshadow.io.write",
    "DepthImageStrips": "reshadow.io.write",
    "atomic_write": "reshadow.io.atomic",
    "atomic_write_strips": "reshadow.io.atomic",
    "depth_sidecar": "reshadow.io.quantized",
    "quantize_depth": "reshadow.io.quantized",
    "dequantize_depth": "reshadow.io.quantized",
    "PFMError": "reshadow.io.pfm",
    "read_pfm": "reshadow.io.pfm",
    "write_pfm": "reshadow.io.pfm",
    "read_shot": "reshadow.io.usd",
    "light_group_channels": "reshadow.io.lightgroups",
    "light_groups": "reshadow.io.lightgroups",
    "match_light_groups": "reshadow.io.lightgroups",
    "without_light_groups": "reshadow.io.lightgroups",
    "DepthImageError": "reshadow.errors",
    "NegativeDepthError": "reshadow.errors",
    "OIIOError": "reshadow.errors",
}

__all__ = sorted(_LAZY)


__getattr__, __dir__ = attributes(__name__, _LAZY)
