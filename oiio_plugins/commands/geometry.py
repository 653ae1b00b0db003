"""Commands that change an image's geometry: --resize, --crop, --flip, --flop.

The camera stays right: ``worldToNDC`` is relative to the display window, so
resizing and cropping (which keep the display window) leave it valid, and
--flip / --flop fold the mirror into ``worldToNDC``.
"""

from __future__ import annotations

import re

from .._options import CommandError, Option
from .._registry import command
from .._runtime import check_buf, oiio
from .standard import iba

_GEOM = "Geometry"


def parse_geom(text: str, width: int, height: int) -> tuple[int, int, int, int]:
    """oiiotool geometry -> (w, h, x, y).

    Accepts ``WxH``, ``WxH+X+Y`` (offsets may be negative), ``S%`` and
    ``W%xH%`` (scales of the image), ``Wx0`` / ``0xH`` (keep the aspect
    ratio) and ``xmin,ymin,xmax,ymax`` (inclusive, as oiiotool).
    """
    t = text.strip()
    m = re.fullmatch(r"(-?\d+),(-?\d+),(-?\d+),(-?\d+)", t)
    if m:
        x0, y0, x1, y1 = (int(g) for g in m.groups())
        return x1 - x0 + 1, y1 - y0 + 1, x0, y0
    m = re.fullmatch(r"(\d+(?:\.\d*)?)%", t)
    if m:
        s = float(m.group(1)) / 100
        return max(round(width * s), 1), max(round(height * s), 1), 0, 0
    m = re.fullmatch(
        r"(\d+(?:\.\d*)?)(%?)x(\d+(?:\.\d*)?)(%?)(?:([+-]\d+)([+-]\d+))?", t
    )
    if not m:
        raise CommandError(
            f"invalid geometry {text!r} (expected WxH, WxH+X+Y, S%, or "
            "xmin,ymin,xmax,ymax)"
        )
    w = float(m.group(1)) * (width / 100 if m.group(2) else 1)
    h = float(m.group(3)) * (height / 100 if m.group(4) else 1)
    if w == 0 and h == 0:
        raise CommandError(f"invalid geometry {text!r}: zero size")
    if w == 0:
        w = h * width / height
    if h == 0:
        h = w * height / width
    x = int(m.group(5)) if m.group(5) else 0
    y = int(m.group(6)) if m.group(6) else 0
    return max(round(w), 1), max(round(h), 1), x, y


@command(
    "--resize",
    ninputs=1,
    metavars=("GEOM",),
    section=_GEOM,
    help="Resize (640x480, 50%, 1920x0)",
    options=(
        Option(
            "filter",
            str,
            None,
            "OIIO filter name: box, triangle, gaussian, lanczos3 ... "
            "(default: OIIO's for the size)",
        ),
    ),
)
def _resize(op, a):
    o = oiio()
    spec = a.buf.spec()
    w, h, _, _ = parse_geom(op.args[0], spec.full_width, spec.full_height)
    roi = o.ROI(0, w, 0, h, 0, 1, 0, spec.nchannels)
    return iba(
        "resize",
        a.buf,
        op.options.get_str("filter") or "",
        roi=roi,
        what=f"{op.args[0]} {a.name}",
    )


@command(
    "--crop",
    ninputs=1,
    metavars=("GEOM",),
    section=_GEOM,
    help="Crop (or pad) the pixel data window to WxH+X+Y or xmin,ymin,xmax,ymax; "
    "the display window and the camera stay",
)
def _crop(op, a):
    o = oiio()
    spec = a.buf.spec()
    w, h, x, y = parse_geom(op.args[0], spec.full_width, spec.full_height)
    roi = o.ROI(x, x + w, y, y + h, 0, 1, 0, spec.nchannels)
    return iba("crop", a.buf, roi, what=f"{op.args[0]} {a.name}")


def _mirror_ndc(buf, axis: int) -> None:
    """Fold a mirror of NDC axis 0 (u) or 1 (v) into worldToNDC, if present."""
    import numpy as np

    spec = buf.specmod()
    value = spec.getattribute("worldToNDC")
    if value is None:
        return
    m = np.asarray(value, np.float64).reshape(4, 4)
    sampling = spec.get_string_attribute("reshadow:sampling", "center")
    n = spec.full_width if axis == 0 else spec.full_height
    # u' = c - u on the homogeneous row (X, Y, Z, W): X' = c W - X, where c = 1
    # maps pixel centres i + .5 onto n - 1 - i + .5; corner samples (i / n)
    # need c = 1 - 1/n
    c = 1.0 if sampling != "corner" else 1.0 - 1.0 / n
    f = np.eye(4)
    f[axis, axis] = -1.0
    f[3, axis] = c
    spec.attribute(
        "worldToNDC",
        oiio().TypeDesc("matrix"),
        tuple(float(v) for v in (m @ f).ravel()),
    )


@command(
    "--flip", ninputs=1, section=_GEOM, help="Flip the image vertically (top<->bottom)"
)
def _flip(op, a):
    out = iba("flip", a.buf, what=a.name)
    _mirror_ndc(out, 1)
    return check_buf(out, a.name)


@command(
    "--flop",
    ninputs=1,
    section=_GEOM,
    help="Flop the image horizontally (left<->right)",
)
def _flop(op, a):
    out = iba("flop", a.buf, what=a.name)
    _mirror_ndc(out, 0)
    return check_buf(out, a.name)
