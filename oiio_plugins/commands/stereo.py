"""Depth from a rectified stereo pair of photographs: --stereo.

``reshadow im0.png im1.png --stereo:calib=calib.txt -o set.exr`` pops the two
photographs (read as plain colour images, not depth images: they have no
depth yet) and pushes the left one's depth image (see
:func:`reshadow.stereo.import_stereo`).
"""

from __future__ import annotations

import warnings

from .._options import CommandError
from .._registry import command
from .._runtime import check_buf, oiio

_SECTION = "Real photographs"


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
    "right; pushes the depth image) "
    "(options: calib=, q=, preset=default, scale=1, offset=0, units=m, "
    "alpha=trusted, threshold=0.5, disparity=0, ndisp=, qunits=mm) "
    "calib= a Middlebury calib.txt, q= an OpenCV YAML/XML file with Q; "
    "preset=draft|default|final; depth * scale + offset; alpha=trusted|opaque",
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
        calib = read_calib(
            q_path, width=w, height=h, units=opts.get_str("qunits", "mm")
        )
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
        preset=opts.get_str("preset", "default"),
        units=opts.get_str("units", "m"),
        scale=opts.get_float("scale", 1.0),
        offset=opts.get_float("offset", 0.0),
        confidence_threshold=opts.get_float("threshold", None),
        alpha=opts.get_str("alpha", "trusted"),
        disparity_channel=opts.get_bool("disparity", False),
        num_disparities=opts.get_int("ndisp", None),
        names=(left.name, right.name),
    )
    return image
