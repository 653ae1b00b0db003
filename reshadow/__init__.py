"""reshadow: depth-image compositing with post-processed shadows.

The core works on numpy arrays (``[row, col, channel]``); ``reshadow.io``
reads and writes depth images by the contract. Heavy modules (trimesh,
OpenCV, pyvista) load only when a function that needs them runs.
"""

from __future__ import annotations

from ._lazy import attributes

__version__ = "0.1.0"

#: Public name -> module that defines it (imported on first use).
_LAZY = {
    "Camera": "reshadow.camera",
    "require_same_view": "reshadow.camera",
    "ViewMismatchError": "reshadow.camera",
    "Light": "reshadow.shadows.lights",
    "lights_from_json": "reshadow.shadows.lights",
    "lights_to_json": "reshadow.shadows.lights",
    "DepthImage": "reshadow.image",
    "DepthImageError": "reshadow.errors",
    "OIIOError": "reshadow.errors",
    "read_depth_image": "reshadow.io",
    "write_depth_image": "reshadow.io",
    "write_preview_png": "reshadow.io",
    "render": "reshadow.testing.render",
    "render_layers": "reshadow.testing.render",
    "load_scene": "reshadow.testing.scene_file",
    "Scene": "reshadow.testing.scene",
    "SceneError": "reshadow.testing.scene",
    "DEFAULT_SCENE": "reshadow.testing.scene",
    "default_scene": "reshadow.testing.scene_file",
    "zcomposite": "reshadow.composite",
    "zcomposite_many": "reshadow.composite",
    "zcoverage": "reshadow.composite",
    "porter_duff": "reshadow.composite",
    "PORTER_DUFF_OPS": "reshadow.composite",
    "reshadow_pair": "reshadow.shadows",
    "apply_shadow": "reshadow.shadows",
    "reconstruct": "reshadow.surface",
    "shadow_fraction": "reshadow.shadows.caster",
    "filter_shadow_map": "reshadow.shadows.filtering",
    "build_plan": "reshadow.jobs.plan",
    "execute": "reshadow.jobs.executor",
    "load_job": "reshadow.jobs.job",
    "run_job": "reshadow.jobs.job",
    "fog": "reshadow.effects",
    "depth_of_field": "reshadow.effects",
    "glow": "reshadow.effects",
    "import_stereo": "reshadow.stereo",
    "read_middlebury_calib": "reshadow.stereo",
    "read_q_matrix": "reshadow.stereo",
    "StereoCalib": "reshadow.stereo",
    "read_pfm": "reshadow.io.pfm",
    "write_pfm": "reshadow.io.pfm",
}

__all__ = ["__version__", *_LAZY]


__getattr__, __dir__ = attributes(__name__, _LAZY)
