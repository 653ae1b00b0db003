"""Depth images from rectified stereo photographs (the thesis' chapter 6).

The thesis proposes giving real photographs the depth that computer-generated
images carry, "from image methods, such as stereo image matching", and notes
that such depth "will be sparser than that of a computer generated one ... so
some form of reconstruction should be performed" (section 6.1). This module
does both, with OpenCV:

1. **Matching.** Semi-global matching (``cv2.StereoSGBM``) of the left image
   against the right one and of the right against the left
   (``cv2.ximgproc.createRightMatcher``). Both images are padded on the left
   by the search range (border replication) before matching and cropped
   afterwards: a plain ``StereoSGBM`` call leaves the first
   ``minDisparity + numDisparities`` columns empty, 8 % of the Motorcycle
   pair. SGBM returns disparity x 16 (4 fractional bits).
2. **Confidence.** The left-right consistency check and the depth-edge test
   of ``cv2.ximgproc.DisparityWLSFilter`` give a confidence in [0, 1] per
   pixel (``getConfidenceMap() / 255``); matches at the ends of the search
   range are not trusted (the true disparity may lie beyond it).
3. **Sparse to dense.** The WLS filter (a fast global smoother guided by the
   left colour image, weighted by the confidence) fills what the check
   rejected; holes the filter cannot reach are filled by a normalized
   fast-global-smoother pass over the valid disparities, then by
   ``cv2.inpaint``. The pixels that hold no trusted measurement are marked in
   ``Z.filled``.
4. **Depth.** Middlebury's ``Z = baseline * f / (d + doffs)`` (mm), in metres
   unless asked otherwise, then the thesis' "interactive depth scaling"
   (``Z * scale + offset``) for pairs whose scale is unknown.

The thesis leaves the depth of a real image to be "matched in some fashion"
to the computer-generated one by hand. With a calibrated pair that is not
needed: the imported image carries the left camera (``worldToCamera`` the
identity, ``worldToNDC`` from the intrinsics), so a CG layer rendered with
that camera composites directly, and one rendered in another world frame
composites in the shared camera space (the contract's rule).

Disparity convention (Middlebury): the left pixel at column ``x`` with
disparity ``d`` shows the same point as the right pixel at ``x - d``.
"""

from __future__ import annotations

import os
import warnings
from typing import Literal

import numpy as np

from .._constants import STEREO_CONFIDENCE_THRESHOLD
from .._validation import validate_method
from .calib import StereoCalib, StereoError, Units, depth_from_disparity
from .images import _as_image, _unit_range, srgb_to_linear
from .matching import match_stereo

__all__ = ["import_stereo"]


# --------------------------------------------------------------------------
# The importer


def import_stereo(
    left,
    right,
    calib: StereoCalib | None = None,
    *,
    preset: str = "default",
    units: Units = "m",
    scale: float = 1.0,
    offset: float = 0.0,
    confidence_threshold: float | None = None,
    alpha: Literal["trusted", "opaque"] = "trusted",
    disparity_channel: bool = False,
    min_disparity: int = 0,
    num_disparities: int | None = None,
    names: tuple[str, str] | None = None,
    **params,
):
    """Depth image of the left photograph of a rectified stereo pair.

    Parameters
    ----------
    left, right : ndarray of shape (H, W, 3) or (H, W), or path
        The photographs (sRGB-encoded, RGB order): uint8, uint16, or float
        in [0, 1]; paths are read with :func:`~reshadow.stereo.read_stereo_image`.
    calib : StereoCalib, optional
        From :func:`~reshadow.stereo.read_middlebury_calib`,
        :func:`~reshadow.stereo.read_q_matrix` or
        :func:`~reshadow.stereo.calib_from_q`. If None, :meth:`StereoCalib.uncalibrated`
        (depth right only up to `scale`).
    preset : {'draft', 'default', 'final'}
        Matcher settings (:data:`~reshadow.stereo.PRESETS`).
    units : {'m', 'mm'}
        World unit of the depth and of `offset`.
    scale, offset : float
        Depth scaling ``Z * scale + offset`` (the thesis' interactive depth
        scaling, section 6.1), for pairs whose scale is unknown or to match
        another image's depths. The camera is unchanged: points move along
        their pixel rays.
    confidence_threshold : float, optional
        Confidence above which a depth is trusted; if None,
        :data:`reshadow._constants.STEREO_CONFIDENCE_THRESHOLD`.
    alpha : {'trusted', 'opaque'}
        'trusted': alpha 1 where the depth is trusted, 0 elsewhere (colour
        premultiplied by it), so a depth composite shows the photograph only
        where its depth is known. 'opaque': alpha 1 wherever there is depth
        (filled depths included), for a background plate.
    disparity_channel : bool
        Also store the ``disparity`` channel (pixels; NaN where none).
    min_disparity, num_disparities, **params
        As :func:`~reshadow.stereo.match_stereo`.
    names : (str, str), optional
        Names of the two images in messages (default: the paths, or
        'left'/'right').

    Returns
    -------
    image : reshadow.image.DepthImage
        ``rgba`` the left image, linear, premultiplied; ``z`` planar depth in
        `units`, +inf where there is none; ``camera`` the left camera
        (``worldToCamera`` the identity); channels ``Z.confidence`` (0..1),
        ``Z.filled`` (1 where the depth was filled, not matched), and
        ``disparity`` if asked for.

    Raises
    ------
    StereoError
        If the images differ in size (naming both), cannot be read, or the
        calibration is for another image size.
    """
    from ..image import DepthImage

    units = validate_method(units, ("m", "mm"), "units")
    alpha = validate_method(alpha, ("trusted", "opaque"), "alpha")
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"`scale` must be a positive number, got {scale}")
    if not np.isfinite(offset):
        raise ValueError(f"`offset` must be finite, got {offset}")
    thr = (
        STEREO_CONFIDENCE_THRESHOLD
        if confidence_threshold is None
        else confidence_threshold
    )
    if not 0 <= thr < 1:
        raise ValueError(f"`confidence_threshold` must be in [0, 1), got {thr}")
    if names is None:
        names = tuple(
            str(x) if isinstance(x, (str, os.PathLike)) else n
            for x, n in ((left, "left"), (right, "right"))
        )
    a = _as_image(left, names[0])
    b = _as_image(right, names[1])
    h, w = a.shape[:2]
    if a.shape[:2] != b.shape[:2]:
        raise StereoError(
            f"{names[0]} and {names[1]} differ in size "
            f"({w}x{h} vs {b.shape[1]}x{b.shape[0]}): a rectified pair has "
            "images of one size"
        )
    if calib is None:
        calib = StereoCalib.uncalibrated(w, h)
    if (calib.width, calib.height) not in ((None, None), (w, h)):
        hint = ""
        f = w / calib.width
        if calib.width and calib.height and abs(h - calib.height * f) < 1:
            hint = f" (the images are {f:g}x its size: use calib.scaled({f:g}))"
        raise StereoError(
            f"{calib.name} is for {calib.width}x{calib.height} images but "
            f"{names[0]} is {w}x{h}{hint}"
        )

    # Matching and the sparse-to-dense step
    m = match_stereo(
        a,
        b,
        preset=preset,
        min_disparity=min_disparity,
        num_disparities=num_disparities,
        calib=calib,
        **params,
    )

    # Depth by the calibration, then the manual scale and offset
    z = depth_from_disparity(m.disparity, calib, units=units).astype(np.float64)
    z = z * scale + offset
    no_depth = ~np.isfinite(z) | (z <= 0)
    z[no_depth] = np.inf
    confidence = np.where(no_depth, 0, m.confidence).astype(np.float32)
    filled = (m.filled & ~no_depth).astype(np.float32)

    # Colour: sRGB-decoded (EXR is linear), premultiplied by alpha
    if alpha == "trusted":
        cover = (confidence > thr) & ~no_depth
    else:
        cover = ~no_depth
    rgba = np.empty((h, w, 4), np.float32)
    rgba[..., 3] = cover
    rgba[..., :3] = srgb_to_linear(_unit_range(a)) * rgba[..., 3:4]
    channels = {"Z.confidence": confidence, "Z.filled": filled}
    if disparity_channel:
        d = np.where(no_depth, np.nan, m.disparity).astype(np.float32)
        channels["disparity"] = d
    attributes = [
        ("reshadow:stereo:preset", "string", preset),
        ("reshadow:stereo:baseline", "float", calib.baseline),
        ("reshadow:stereo:doffs", "float", calib.doffs),
        ("reshadow:stereo:numDisparities", "int", int(m.params["num_disparities"])),
    ]
    if scale != 1.0 or offset != 0.0:
        attributes += [
            ("reshadow:stereo:scale", "float", float(scale)),
            ("reshadow:stereo:offset", "float", float(offset)),
        ]
    if not np.isfinite(z).any():
        warnings.warn(
            f"{names[0]}, {names[1]}: no pixel could be matched (identical "
            "images, or no texture): the image has no depth",
            UserWarning,
            stacklevel=2,
        )
    return DepthImage(
        rgba,
        z.astype(np.float32),
        camera=calib.camera(width=w, height=h),
        channels=channels,
        attributes=attributes,
        source=names[0],
    )
