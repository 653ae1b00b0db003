"""Depth compositing commands: --zcomposite, --pd, --position, --zmerge.

Porter–Duff operators are one command, ``--pd OP`` (``--pd in``,
``--pd atop`` ...), so that none clashes with oiiotool's own ``--over``,
which this command line keeps with oiiotool's meaning.
"""

from __future__ import annotations

from .._options import CommandError, Option
from .._registry import command
from .._runtime import Image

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


#: Modifiers of --zcomposite; the edge filters are reshadow.composite.ZFILTERS
#: (listed here so that --help does not import numpy).
_ZCOMPOSITE_OPTIONS = (
    Option(
        "filter",
        str,
        "auto",
        "edge filter (none = --zover)",
        choices=("auto", "none", "corner", "center"),
    ),
    Option(
        "epsilon",
        float,
        None,
        "depths within it tie and A wins (default: reshadow.composite's "
        "relative and absolute tolerance)",
        min=0,
    ),
    Option("zeroisinf", bool, False, "read Z = 0 as no depth"),
    Option(
        "supersample",
        int,
        None,
        "the inputs' depths are minima over N x N sub-samples",
        min=1,
    ),
    Option("n", int, 2, "images composited, like Nuke's ZMerge for n > 2", min=1),
)


@command(
    "--zcomposite",
    ninputs=2,
    ninputs_from="n",
    section=_SECTION,
    help="Antialiased depth composite of the top n images, A (first read) in "
    "front where nearer",
    options=_ZCOMPOSITE_OPTIONS,
)
def _zcomposite(op, *images):
    filt = op.options.get_str("filter")
    epsilon = op.options.get_float("epsilon")
    zeroisinf = op.options.get_bool("zeroisinf")
    supersample = op.options.get_int("supersample")
    plain = filt in ("auto", "none") and not zeroisinf
    if plain and len(images) > 1 and all(_plain(img) for img in images):
        from oiio_plugins.strips import load_zcomposite

        # the files are read in the background while numpy and the core load
        for img in images:
            img.start_read()
        load_zcomposite()
        try:
            source = _Strips(op, images, filt, epsilon, supersample)
        except Exception:
            for img in images:
                img.buf  # noqa: B018 - a file that does not read says so first
            raise
        if not _written_next(op.ctx):
            # computed now: its errors are this command's, here, and the stack
            # keeps its inputs on an error as for any other command
            return source.to_buf()
        name = f"{op.name.lstrip('-')}({', '.join(i.name for i in images)})"
        return Image(name=name, source=source, max_pixels=op.ctx.settings["maxpixels"])
    from oiio_plugins.imagebufalgo import zcomposite_images

    for img in images[1:]:
        img.start_depth()  # read while the first is (each error in order)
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


def _written_next(ctx) -> bool:
    """True if the one step left is an output of the top image (``-o``).

    Only then is the composite left to be computed as it is written, strip
    by strip: nothing else can see it first, and an error found in its pixels
    still fails the run (reported as this command's) with no file written.
    """
    later = ctx.later_steps
    return (
        not ctx.settings["no_error_exit"]  # which goes on with the inputs
        and len(later) == 1
        and later[0].command is not None
        and later[0].command.display == "-o"
    )


def _plain(img) -> bool:
    """True if `img` is (or will read as) a plain float RGBAZ ImageBuf."""
    if img.primary != "buf" or img.zeroisinf or img.depth_path is not None:
        return False
    from oiio_plugins.strips import plain_depth_spec

    return plain_depth_spec(img.header())


class _Strips:
    """The composite of plain images, computed when its pixels are wanted.

    Written by ``-o`` strip by strip, each strip compressed while the next is
    computed; computed whole for any other command. An error found in the
    pixels (negative or all-NaN depth, a file that does not read) is this
    command's, wherever it shows.
    """

    def __init__(self, op, images, filt, epsilon, supersample):
        from oiio_plugins.strips import ZcompositeStrips

        self.command = op.name
        self.images = images
        self.options = dict(filter=filt, epsilon=epsilon, supersample=supersample)
        self._last = ZcompositeStrips(
            self._fold,
            lambda: images[-1].buf,
            self._spec_of_fold(),
            images[-1].header(),
            **self.options,
            names=(self._name(len(images) - 1), images[-1].name),
        )
        self.spec = self._last.spec

    def _name(self, n):
        name = self.images[0].name
        for img in self.images[1:n]:
            name = f"zcomposite({name}, {img.name})"
        return name

    def _spec_of_fold(self):
        if len(self.images) == 2:
            return self.images[0].header()
        # the fold's header: the first image's, with the lights of the others
        from oiio_plugins.strips import ZcompositeStrips

        spec = self.images[0].header()
        for n, img in enumerate(self.images[1:-1], 1):
            spec = ZcompositeStrips(
                None, None, spec, img.header(), **self.options,
                names=(self._name(n), img.name),
            ).spec  # fmt: skip
        return spec

    def _fold(self):
        """All images but the last, composited (folds from the first: ties go
        to the earliest layer)."""
        from oiio_plugins.strips import zcomposite_bufs

        result = self.images[0].buf
        for n, img in enumerate(self.images[1:-1], 1):
            result = zcomposite_bufs(
                result, img.buf, **self.options, names=(self._name(n), img.name)
            )
        return result

    def strips(self):
        from reshadow.errors import NegativeDepthError

        try:
            yield from self._last.strips()
        except Exception as exc:
            error = exc
            if isinstance(exc, NegativeDepthError):
                # a strip's count, under the core's argument name: reshadow.io
                # names the file and counts its pixels
                try:
                    for img in self.images:
                        img.depth()
                except Exception as named:
                    error = named
            error.reshadow_command = self.command
            if error is exc:
                raise
            raise error from None

    def to_buf(self):
        from oiio_plugins.strips import strips_to_buf

        return strips_to_buf(self.spec, self.strips())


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
    "no depth; needs the camera)",
    options=(
        Option(
            "append",
            bool,
            False,
            "add the channels to the image instead of replacing it",
        ),
    ),
)
def _position(op, a):
    from oiio_plugins.imagebufalgo import position, position_channels

    if not op.options.get_bool("append"):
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
    help="Attach a depth-only image (the top) to an RGBA image (below it)",
    options=(Option("zeroisinf", bool, False, "read Z = 0 as no depth"),),
)
def _zmerge(op, rgba, depth):
    from reshadow.io import from_imagebuf

    return from_imagebuf(
        rgba.buf,
        source=rgba.name,
        depth_buf=depth.buf,
        zeroisinf=op.options.get_bool("zeroisinf"),
        max_pixels=rgba.max_pixels,
    )
