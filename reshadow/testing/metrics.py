"""Accuracy of a reshadowed composite against the scene rendered at once.

The figures every example and the demo report, computed one way:

* shadow IoU: pixels the reshadowing darkened by at least half a shadow's
  share, against pixels the full render's ``shadow`` channel marks as at
  least half shadowed by a light, over opaque pixels that neither layer had
  already shadowed on its own (those are not new shadows);
* PSNR of the colour against the full render.
"""

from __future__ import annotations

import numpy as np

__all__ = ["new_shadow_masks", "shadow_iou", "psnr"]


def psnr(a, b, peak: float = 1.0) -> float:
    """Peak signal-to-noise ratio of two colour arrays (..., >=3), in dB."""
    a = np.asarray(a, np.float64)[..., :3]
    b = np.asarray(b, np.float64)[..., :3]
    mse = float(np.mean((a - b) ** 2))
    return float("inf") if mse == 0 else float(10 * np.log10(peak * peak / mse))


def shadow_iou(ours, truth) -> float:
    """Intersection over union of two boolean masks (NaN when both are empty)."""
    ours, truth = np.asarray(ours, bool), np.asarray(truth, bool)
    union = np.count_nonzero(ours | truth)
    return float(np.count_nonzero(ours & truth) / union) if union else float("nan")


def new_shadow_masks(full, layers, composite_rgba, plain_rgba, *, strength=0.5):
    """Boolean (H, W) masks of new shadows: (ours, truth).

    Parameters
    ----------
    full : DepthImage
        The full render (its ``shadow`` channel is the truth).
    layers : sequence of DepthImage
        The layers as rendered alone (their own ``shadow`` channels).
    composite_rgba, plain_rgba : ndarray (H, W, 4)
        The reshadowed composite and the plain composite of the layers.
    strength : float
        The darkening a full shadow applies (reshadow's ``strength``).
    """
    from ..shadows.lights import light_shares

    shares = light_shares(full.lights) if full.lights else np.ones(1)
    # Half a shadow of the weakest light: the threshold on both sides
    tau = 0.5 * float(shares.min())
    zeros = np.zeros(full.shape, np.float32)
    opaque = full.rgba[..., 3] > 0.99
    truth = (full.channels.get("shadow", zeros) > tau) & opaque
    lit = np.ones(full.shape, bool)
    for im in layers:
        lit &= ~(im.channels.get("shadow", zeros) > tau)
    with np.errstate(invalid="ignore", divide="ignore"):
        dark = 1 - composite_rgba[..., :3].sum(-1) / plain_rgba[..., :3].sum(-1)
    ours = (np.nan_to_num(dark) > tau * strength) & opaque
    return ours & lit, truth & lit
