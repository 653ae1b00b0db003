"""The reference renderer, its scene format and the demo: not the product.

Tests, examples and ``reshadow --demo`` need images whose every pixel is
known, shadows included; this package makes them from analytic scenes.

* :mod:`.scene`: the scene (:class:`Scene`, :class:`SceneObject`), the
  bundled :data:`DEFAULT_SCENE` and :data:`EXAMPLE_SCENES`, the folder of
  ``examples/scenes``;
* :mod:`.scene_file`: the TOML scene format (:func:`load_scene`,
  :func:`default_scene`);
* :mod:`.render`: a ray tracer that writes depth images by the contract
  (:func:`render`, :func:`render_layers`); its rays in :mod:`._tracer`,
  its Cryptomatte layers in :mod:`.cryptomatte`;
* :mod:`.metrics`: shadow IoU and PSNR against a full render;
* :mod:`.demo`: the ``reshadow --demo`` comparison.

Names load on first use.
"""

from __future__ import annotations

from reshadow._lazy import attributes

#: Public name -> module that defines it (imported on first use).
_LAZY = {
    "render_layers": "reshadow.testing.render",
    "DEPTH_RULES": "reshadow.testing.render",
    "load_scene": "reshadow.testing.scene_file",
    "default_scene": "reshadow.testing.scene_file",
    "Scene": "reshadow.testing.scene",
    "SceneError": "reshadow.testing.scene",
    "DEFAULT_SCENE": "reshadow.testing.scene",
    "EXAMPLE_SCENES": "reshadow.testing.scene",
    "new_shadow_masks": "reshadow.testing.metrics",
    "psnr": "reshadow.testing.metrics",
    "shadow_iou": "reshadow.testing.metrics",
    "run_demo": "reshadow.testing.demo",
}

__all__ = sorted(_LAZY)


__getattr__, __dir__ = attributes(__name__, _LAZY)
