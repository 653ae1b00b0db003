"""A box over a ground plane through the origin, as two depth images."""

from __future__ import annotations

import numpy as np

from reshadow.camera import Camera
from reshadow.image import DepthImage


def box_and_ground(lights=(), *, half=0.5, height=1.0, lift=0.0, tilt=0.0,
                   size=(48, 36)):  # fmt: skip
    """(box, ground): a box of width 2 `half` and `height` whose bottom is
    `lift` over the ground (normal (sin tilt, cos tilt, 0); 0: resting on
    it), seen from (0, 6, 6) at `size` (width, height) pixels."""
    camera = Camera.look_at((0.0, 6.0, 6.0), (0.0, 0.0, 0.0), fov=60,
                            width=size[0], height=size[1])  # fmt: skip
    o, d = camera.rays()
    w = camera.to_world(o + d) - camera.to_world(o)
    eye = camera.to_world(np.zeros(3))
    up = np.array([np.sin(tilt), np.cos(tilt), 0.0])
    lo = np.array([-half, 0.0, -half]) + lift * up
    hi = lo + np.array([2 * half, height, 2 * half])
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (lo - eye) / w, (hi - eye) / w
        near = np.minimum(t0, t1).max(-1)
        far = np.maximum(t0, t1).min(-1)
        tg = -(eye @ up) / (w @ up)
    tb = np.where((far >= near) & (near > 0), near, np.inf)
    tg = np.where(tg > 0, tg, np.inf)
    rgba = np.full((*tb.shape, 4), 0.7, np.float32)
    rgba[..., 3] = 1.0
    box = DepthImage(rgba, (tb * d[..., 2]).astype(np.float32), camera,
                     lights=list(lights))  # fmt: skip
    ground = DepthImage(rgba.copy(), (tg * d[..., 2]).astype(np.float32), camera,
                        lights=list(lights))  # fmt: skip
    return box, ground
