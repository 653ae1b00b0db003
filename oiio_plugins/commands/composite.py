"""Depth compositing commands: --zcomposite, --pd, --position, --zmerge.

Porter–Duff operators are one command, ``--pd OP`` (``--pd in``,
``--pd atop`` ...), so that none clashes with oiiotool's own ``--over``,
which this command line keeps with oiiotool's meaning.
"""

from __future__ import annotations

from .._options import CommandError
from .._registry import command
from .._runtime import start_zover

_SECTION = "Depth compositing"

#: Porter–Duff operators (reshadow.composite.PORTER_DUFF_OPS, listed here so
#: that --help does not import numpy).
_PD_OPS = (
    "clear",
    "a",
    "b",
    "over",
    "under",
    "in",
    "mask",
    "out",
    "stencil",
    "atop",
    "under_atop",
    "xor",
)


@command(
    "--zcomposite",
    ninputs=2,
    ninputs_from="n",
    section=_SECTION,
    help="Antialiased depth composite of the top n images, A (first read) in "
    "front where nearer; like Nuke's ZMerge for n > 2 "
    "(options: filter=auto, epsilon=, zeroisinf=0, supersample=, n=2) "
    "filter=auto|none|corner|center (none = --zover); supersample=N: the "
    "inputs' depths are minima over N x N sub-samples",
)
def _zcomposite(op, *images):
    filt = op.options.get_str("filter", "auto")
    epsilon = op.options.get_float("epsilon", None)
    zeroisinf = op.options.get_bool("zeroisinf", False)
    supersample = op.options.get_int("supersample", None)
    if len(images) > 1 and all(_plain(img) for img in images):
        from oiio_plugins.imagebufalgo import load_zcomposite

        # the files are read in the background while numpy and the core load
        for img in images:
            img.start_read()
        # zover of the first two starts as soon as both are read
        early = filt in ("auto", "none") and not zeroisinf
        zover = start_zover(images[0], images[1]) if early else None
        load_zcomposite()
        result = _zcomposite_bufs(images, filt, epsilon, zeroisinf, supersample, zover)
        if result is not None:
            return result
    from oiio_plugins.imagebufalgo import zcomposite_images

    layers = [img.depth() for img in images]
    result = layers[0]
    for layer in layers[1:]:
        # folds from the first: ties go to the earliest layer
        result = zcomposite_images(
            result,
            layer,
            filter=filt,
            epsilon=epsilon,
            zeroisinf=zeroisinf,
            supersample=supersample,
        )
    if len(layers) == 1:
        result = result.copy()
    return result


def _plain(img) -> bool:
    """True if `img` is (or will read as) a plain float RGBAZ ImageBuf."""
    if img.primary != "buf" or img.zeroisinf or img.depth_path is not None:
        return False
    from oiio_plugins.imagebufalgo import plain_depth_spec

    return plain_depth_spec(img.header())


def _zcomposite_bufs(images, filt, epsilon, zeroisinf, supersample, zover=None):
    """The fold on ImageBufs (zover in C++ plus the fixed pixels), or None.

    `zover`: a ``ZoverJob`` of the first two images, started early.
    """
    from oiio_plugins.imagebufalgo import _fast_pair

    result, name = images[0].buf, images[0].name
    for img in images[1:]:
        # folds from the first: ties go to the earliest layer
        fast = _fast_pair(result, img.buf, filt, zeroisinf, names=(name, img.name))
        if fast is None:
            return None
        result = fast(epsilon=epsilon, supersample=supersample, zover=zover)
        zover = None
        name = f"zcomposite({name}, {img.name})"
    return result


@command(
    "--pd",
    ninputs=2,
    metavars=("OP",),
    section=_SECTION,
    help="Porter-Duff composite A OP B (colour), depth of the nearer input "
    f"that contributes; OP: {', '.join(_PD_OPS)}",
)
def _pd(op, a, b):
    from oiio_plugins.imagebufalgo import porter_duff_images

    name = op.args[0]
    from reshadow.composite import PORTER_DUFF_ALIASES

    if name not in _PD_OPS and name not in PORTER_DUFF_ALIASES:
        known = ", ".join(_PD_OPS)
        raise CommandError(
            f"unknown Porter-Duff operator {name!r} (expected one of {known})"
        )
    return porter_duff_images(a.depth(), b.depth(), op=name)


@command(
    "--position",
    ninputs=1,
    section=_SECTION,
    help="World-space position pass P.X, P.Y, P.Z of the top image (NaN where "
    "no depth; needs the camera) (options: append=0) append=1 adds the "
    "channels to the image instead of replacing it",
)
def _position(op, a):
    from oiio_plugins.imagebufalgo import position, position_channels

    if not op.options.get_bool("append", False):
        return position(a.buf)
    out = a.depth().copy()
    p = position_channels(out)
    for k, axis in enumerate("XYZ"):
        out.channels[f"P.{axis}"] = p[..., k]
    return out


@command(
    "--zmerge",
    ninputs=2,
    section=_SECTION,
    help="Attach a depth-only image (the top) to an RGBA image (below it) "
    "(options: zeroisinf=0)",
)
def _zmerge(op, rgba, depth):
    from reshadow.io import from_imagebuf

    return from_imagebuf(
        rgba.buf,
        source=rgba.name,
        depth_buf=depth.buf,
        zeroisinf=op.options.get_bool("zeroisinf", False),
        max_pixels=rgba.max_pixels,
    )
