"""Geometry from quantized depth: undoing the terraces of 8/16-bit storage.

A tilted plane stored with the contract's quantized depth comes back as
terraces: flat treads one step ``(zmax - zmin) / (2^(8n) - 2)`` apart, joined
by risers. The depth values are right to half a step, but the risers are not
there in the scene, and a grazing shadow ray from a tread hits the next one
(false self-shadow). :func:`deterrace` finds a smooth surface that still
rounds to the stored values, for use as shadow geometry.
"""

from __future__ import annotations

import numpy as np

__all__ = ["deterrace", "quantization_offset"]


def deterrace(depth, step: float, *, size: int = 7, iterations: int = 10) -> np.ndarray:
    """Smooth quantized depth within its quantization cells.

    Alternates a box blur of inverse depth with a clamp of every pixel to
    the cell ``[z - step/2, z + step/2]`` its stored value stands for
    (projection onto convex sets). Inverse depth, because a plane's 1/z is
    affine in pixel coordinates, so the blur keeps planes planar under
    perspective. The clamp keeps depth jumps: a blur across an edge is
    pulled back into each pixel's own cell.

    Parameters
    ----------
    depth : ndarray of shape (M, N)
        Dequantized depth; +inf or NaN where there is none (left as +inf).
    step : float
        The quantization step. 0 or less returns a float64 copy unchanged.
    size : int, optional
        Box width in pixels (odd).
    iterations : int, optional
        Blur-and-clamp rounds.

    Returns
    -------
    depth : ndarray of float64, shape (M, N)
        Within ``step / 2`` of the input everywhere, so the stored values are
        reproduced exactly when quantized again.
    """
    import cv2

    z = np.asarray(depth, np.float64)
    if z.ndim != 2:
        raise ValueError(f"`depth` must be a 2-D array, got shape {z.shape}")
    if size < 1 or size % 2 == 0:
        raise ValueError(f"`size` must be a positive odd integer, got {size}")
    ok = np.isfinite(z) & (z > 0)
    out = np.where(np.isfinite(z), z, np.inf)
    if not step > 0 or not ok.any():
        return out
    lo = np.where(ok, z - 0.5 * step, 0.0)
    hi = np.where(ok, z + 0.5 * step, 1.0)
    # A cell reaching zero has no finite inverse: keep it above zero
    lo = np.maximum(lo, 0.5 * np.where(ok, z, 1.0))
    w = ok.astype(np.float64)
    den = cv2.blur(w, (size, size), borderType=cv2.BORDER_CONSTANT)
    inv = np.where(ok, 1.0 / np.where(ok, z, 1.0), 0.0)
    for _ in range(int(iterations)):
        num = cv2.blur(inv * w, (size, size), borderType=cv2.BORDER_CONSTANT)
        smooth = np.where(den > 0, num / np.maximum(den, 1e-300), inv)
        zz = np.clip(1.0 / np.where(ok, smooth, 1.0), lo, hi)
        inv = np.where(ok, 1.0 / zz, 0.0)
    out[ok] = 1.0 / inv[ok]
    return out


def quantization_offset(step: float | None) -> float | None:
    """Shadow-ray offset for quantized receivers: one quantization step.

    Depth known only to +-step/2 cannot tell a point within a step of a
    surface from one on it, so shadow rays start one step off the receiver.
    """
    return float(step) if step and step > 0 else None
