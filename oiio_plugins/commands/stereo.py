"""Depth from a rectified stereo pair of photographs: --stereo.

``reshadow im0.png im1.png --stereo:calib=calib.txt -o set.exr`` pops the two
photographs (read as plain colour images, not depth images: they have no
depth yet) and pushes the left one's depth image (see
:func:`reshadow.stereo.import_stereo`).
"""

from __future__ import annotations

import warnings

from reshadow._constants import STEREO_CONFIDENCE_THRESHOLD

from .._options import CommandError, Option
from .._registry import command
from .._runtime import check_buf, oiio

_SECTION = "Real photographs"

#: Matcher presets of reshadow.stereo.PRESETS (listed here so that --help
#: does not import numpy).
_PRESETS = ("draft", "default", "final")
_UNITS = ("m", "mm")


def _photo(img):
    """The stack image as an (H, W, 3) array for matching (not a depth image)."""
    import numpy as np

    from reshadow.stereo import read_stereo_image

    if img.is_direct_read and img.path is not None:
        # Straight from the file: keeps 8 or 16 bits as they are
        return read_stereo_image(img.path)
    o = oiio()
    buf = img.buf
    pixels = check_buf(buf, img.name).get_pixels(o.FLOAT)
    spec = buf.spec()
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    names = list(spec.channelnames)
    if all(n in names for n in ("R", "G", "B")):
        rgb = pixels[..., [names.index(n) for n in ("R", "G", "B")]]
    elif pixels.shape[-1] >= 3:
        rgb = pixels[..., :3]
    else:
        rgb = np.repeat(pixels[..., :1], 3, axis=-1)
    return np.clip(rgb, 0, 1).astype(np.float32)


@command(
    "--stereo",
    ninputs=2,
    section=_SECTION,
    help="Depth image of the left photograph of a rectified pair (pops left, "
    "right; pushes the depth image); depth * scale + offset",
    options=(
        Option("calib", str, None, "a Middlebury calib.txt"),
        Option("q", str, None, "an OpenCV YAML/XML file with the Q matrix"),
        Option("preset", str, "default", "matcher settings", choices=_PRESETS),
        Option("scale", float, 1.0, "depth scale"),
        Option("offset", float, 0.0, "depth offset (in units=)"),
        Option("units", str, "m", "world unit of the depth", choices=_UNITS),
        Option(
            "alpha",
            str,
            "trusted",
            "alpha 1 where the depth is trusted, or wherever there is depth",
            choices=("trusted", "opaque"),
        ),
        Option(
            "threshold",
            float,
            STEREO_CONFIDENCE_THRESHOLD,
            "confidence above which a depth is trusted",
        ),
        Option("disparity", bool, False, "also store the disparity channel (pixels)"),
        Option(
            "ndisp",
            int,
            None,
            "disparity search range in pixels, rounded up to 16 (default: from "
            "the calibration, or a quarter of the width)",
            min=1,
        ),
        Option("qunits", str, "mm", "unit of the Q matrix", choices=_UNITS),
    ),
)
def _stereo(op, left, right):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        image = _run(op, left, right)
    for w_ in caught:
        op.warn(str(w_.message))
    return image


def _run(op, left, right):
    from reshadow.stereo import StereoCalib, import_stereo, read_calib

    opts = op.options
    calib_path, q_path = opts.get_str("calib"), opts.get_str("q")
    if calib_path and q_path:
        raise CommandError("give calib= or q=, not both")
    a, b = _photo(left), _photo(right)
    h, w = a.shape[:2]
    if (b.shape[0], b.shape[1]) != (h, w):
        raise CommandError(
            f"{left.name} and {right.name} differ in size "
            f"({w}x{h} vs {b.shape[1]}x{b.shape[0]}): a rectified pair has images "
            "of one size"
        )
    if calib_path:
        calib = read_calib(calib_path)
    elif q_path:
        calib = read_calib(q_path, width=w, height=h, units=opts.get_str("qunits"))
    else:
        op.warn("no calib= or q=: depth is right only up to scale= and offset=")
        calib = StereoCalib.uncalibrated(w, h)
    if calib.width is None:
        from dataclasses import replace

        calib = replace(calib, width=w, height=h)
    image = import_stereo(
        a,
        b,
        calib,
        preset=opts.get_str("preset"),
        units=opts.get_str("units"),
        scale=opts.get_float("scale"),
        offset=opts.get_float("offset"),
        confidence_threshold=opts.get_float("threshold"),
        alpha=opts.get_str("alpha"),
        disparity_channel=opts.get_bool("disparity"),
        num_disparities=opts.get_int("ndisp"),
        names=(left.name, right.name),
    )
    return image
