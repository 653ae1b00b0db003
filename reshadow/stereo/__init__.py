"""Depth images from rectified stereo photographs (the thesis' chapter 6).

* :mod:`.importer`: :func:`import_stereo`, the whole pipeline (matching,
  confidence, sparse to dense, depth) to a depth image by the contract;
* :mod:`.matching`: :func:`match_stereo` (OpenCV's semi-global matching and
  WLS filter) and its :data:`PRESETS`;
* :mod:`.calib`: :class:`StereoCalib` from Middlebury's ``calib.txt`` or a Q
  matrix, and depth <-> disparity;
* :mod:`.images`: reading and linearising the photographs.

Names load on first use.
"""

from __future__ import annotations

from reshadow._lazy import attributes

#: Public name -> module that defines it (imported on first use).
_LAZY = {
    "PRESETS": "reshadow.stereo.matching",
    "StereoCalib": "reshadow.stereo.calib",
    "StereoError": "reshadow.stereo.calib",
    "StereoMatch": "reshadow.stereo.matching",
    "calib_from_q": "reshadow.stereo.calib",
    "depth_from_disparity": "reshadow.stereo.calib",
    "disparity_from_depth": "reshadow.stereo.calib",
    "import_stereo": "reshadow.stereo.importer",
    "match_stereo": "reshadow.stereo.matching",
    "read_calib": "reshadow.stereo.calib",
    "read_middlebury_calib": "reshadow.stereo.calib",
    "read_q_matrix": "reshadow.stereo.calib",
    "read_stereo_image": "reshadow.stereo.images",
    "srgb_to_linear": "reshadow.stereo.images",
}

__all__ = sorted(_LAZY)


__getattr__, __dir__ = attributes(__name__, _LAZY)
