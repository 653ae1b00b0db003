"""Depth-image segmentation: regions bounded by depth jumps, for reshadowing.

The thesis reconstructs the visible surface of a depth image as one mesh
(section 4.1) and so must restrict the shadow-casting image to objects that
do not occlude one another: otherwise triangles join an object to the one
behind it and cast false shadows (fig. 4.1). Section 4.2.2 proposes edge
detection on the depth image as the way out. This package does that with
OpenCV's Canny on relative depth (:mod:`segmentation.canny_depth`), tells
jumps from creases (:mod:`segmentation.creases`), labels the pieces of
surface between the jumps (:mod:`segmentation.regions`) or the objects a
renderer's Cryptomatte names (:mod:`segmentation.cryptomatte`),
scores segmentations against object ids (:mod:`segmentation.metrics`) and
runs the comparison on rendered scenes (:mod:`segmentation.experiments`).

Heavy modules (cv2, scipy) load when a function that needs them runs.
"""

from __future__ import annotations

import importlib

#: Public name -> module that defines it (imported on first use).
_LAZY = {
    "EdgeClass": "segmentation.canny_depth",
    "depth_edges": "segmentation.canny_depth",
    "classify_edges": "segmentation.creases",
    "jump_excess": "segmentation.canny_depth",
    "largest_jump": "segmentation.canny_depth",
    "DEFAULT_LOW": "segmentation.canny_depth",
    "DEFAULT_HIGH": "segmentation.canny_depth",
    "DEFAULT_CREASE_ANGLE": "segmentation.creases",
    "segment_depth": "segmentation.regions",
    "depth_ratio_labels": "segmentation.regions",
    "segment_for_reshadow": "segmentation.regions",
    "add_segment_channels": "segmentation.regions",
    "labels_from_channel": "segmentation.regions",
    "SEGMENT_ID": "segmentation.regions",
    "SEGMENT_EDGE": "segmentation.regions",
    "DEFAULT_RATIO": "segmentation.regions",
    "SOURCES": "segmentation.regions",
    "CryptomatteError": "segmentation.cryptomatte",
    "CryptomatteLabels": "segmentation.cryptomatte",
    "CryptomatteLayer": "segmentation.cryptomatte",
    "cryptomatte_layers": "segmentation.cryptomatte",
    "cryptomatte_labels": "segmentation.cryptomatte",
    "decode_ranks": "segmentation.cryptomatte",
    "has_cryptomatte": "segmentation.cryptomatte",
    "region_iou": "segmentation.metrics",
    "boundary_f_score": "segmentation.metrics",
    "segmentation_counts": "segmentation.metrics",
    "score_segmentation": "segmentation.metrics",
    "boundary_map": "segmentation.metrics",
}

__all__ = [
    "EdgeClass",
    "depth_edges",
    "classify_edges",
    "jump_excess",
    "largest_jump",
    "DEFAULT_LOW",
    "DEFAULT_HIGH",
    "DEFAULT_CREASE_ANGLE",
    "segment_depth",
    "depth_ratio_labels",
    "segment_for_reshadow",
    "add_segment_channels",
    "labels_from_channel",
    "SEGMENT_ID",
    "SEGMENT_EDGE",
    "DEFAULT_RATIO",
    "SOURCES",
    "CryptomatteError",
    "CryptomatteLabels",
    "CryptomatteLayer",
    "cryptomatte_layers",
    "cryptomatte_labels",
    "decode_ranks",
    "has_cryptomatte",
    "region_iou",
    "boundary_f_score",
    "segmentation_counts",
    "score_segmentation",
    "boundary_map",
]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'segmentation' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
