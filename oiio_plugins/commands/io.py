"""Reading, writing and describing images: -i, -o, -d, --preview, --printinfo."""

from __future__ import annotations

import os

from .._options import CommandError, Option
from .._registry import command
from .._runtime import Z_NAMES, Image, check_buf, oiio

_READ = "Reading and writing images"

#: Output data types accepted by -d and -o:type= (OIIO's names).
_TYPES = (
    "float",
    "half",
    "double",
    "uint8",
    "uint16",
    "uint32",
    "int8",
    "int16",
    "int32",
)
#: Formats without float pixels, where depth is stored quantized by the contract.
_QUANTIZED = (".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp", ".ppm")


@command(
    "-i",
    metavars=("FILENAME",),
    reads=True,
    section=_READ,
    help="Read a file (same as naming it)",
    options=(
        Option("zeroisinf", bool, False, "read Z = 0 as no depth"),
        Option("depth", str, None, "a depth-only image to pair with it"),
        Option(
            "layer",
            str,
            None,
            "the view layer of a multi-layer file (Blender: ViewLayer); "
            "default: its only one",
        ),
    ),
)
def _input(op):  # pragma: no cover - reads are run by the CLI itself
    raise CommandError("-i is handled by the command line")


def _write_formats(ctx, img: Image, requested: str | None):
    """Per-channel write formats, or None to write the buffer as it is.

    oiiotool's rule: an explicit request wins; an unmodified input keeps its
    file's formats; a computed image takes the first input's formats. Depth
    stays float under ``half``: half would turn 70000 into inf and 1e-8 into 0.
    Integer formats of the first input are not taken (float instead): they
    would quantize computed depth without the contract's zmin/zmax.
    """
    o = oiio()
    names = list(img.header().channelnames)
    if requested:
        if requested not in _TYPES:
            raise CommandError(
                f"unknown data type {requested!r} (expected one of {', '.join(_TYPES)})"
            )
        base = o.TypeDesc(requested)
        keep_z = base.basetype == o.HALF
        return tuple(o.FLOAT if keep_z and n in Z_NAMES else base for n in names)
    if img.is_direct_read or ctx.first_input is None:
        return None
    first = ctx.first_input.header()
    formats = list(first.channelformats) or [first.format] * first.nchannels
    by_name = dict(zip(first.channelnames, formats, strict=False))
    floats = (o.HALF, o.FLOAT, o.DOUBLE)

    def pick(name):
        # an integer input (PNG, TIFF) must not narrow computed depth or colour
        fmt = by_name.get(name, first.format)
        return fmt if fmt.basetype in floats else o.TypeDesc(o.FLOAT)

    return tuple(pick(n) for n in names)


def write_image(op, img: Image, path: str) -> None:
    """Write `img` atomically by the options of `op` (-o)."""
    from reshadow.io import atomic_write, write_depth_image

    opts = op.options
    zbytes = opts.get_int("zbytes")
    requested = opts.get_str("type") or op.ctx.output_format
    if opts.get_bool("half"):
        requested = "half"
    ext = os.path.splitext(path)[1].lower()
    if zbytes is not None or (ext in _QUANTIZED and img.has_z):
        # The contract's quantized depth (zbytes, zmin, zmax) for integer files
        write_depth_image(
            img.depth(),
            path,
            zbytes=zbytes,
            zmin=opts.get_float("zmin"),
            zmax=opts.get_float("zmax"),
        )
        return
    formats = _write_formats(op.ctx, img, requested)
    source = img.pending
    if source is not None and ext == ".exr" and _as_computed(formats, source.spec):
        # a result still to be computed: each strip is compressed and written
        # while the next one is computed
        from reshadow.io import atomic_write_strips

        atomic_write_strips(source.spec, source.strips(), path)
        return
    buf = img.buf
    if formats is not None:
        buf.set_write_format(formats)
    atomic_write(buf, path)


def _as_computed(formats, spec) -> bool:
    """True if writing with `formats` keeps every channel in the format of `spec`."""
    if formats is None:
        return True
    have = list(spec.channelformats) or [spec.format] * spec.nchannels
    return len(have) == len(formats) and all(
        f.basetype == g.basetype for f, g in zip(formats, have, strict=True)
    )


@command(
    "-o",
    ninputs=1,
    metavars=("FILENAME",),
    writes=True,
    section=_READ,
    help="Write the top image (atomically; never over an input)",
    options=(
        Option(
            "type",
            str,
            None,
            "data type of the channels, depth stays float under half (default: "
            "-d, or the inputs')",
            choices=_TYPES,
        ),
        Option("half", bool, False, "the same as type=half"),
        Option(
            "zbytes",
            int,
            None,
            "bytes of quantized depth, as the contract "
            "says (integer formats quantize anyway)",
            min=1,
            max=4,
        ),
        Option("zmin", float, None, "nearest quantized depth (default: the image's)"),
        Option("zmax", float, None, "farthest quantized depth (default: the image's)"),
    ),
)
def _output(op, img):
    write_image(op, img, op.args[0])
    return img


@command(
    "-d",
    metavars=("TYPE",),
    section=_READ,
    help="Data type of later outputs: float, half (depth stays float), uint8, "
    "uint16 ...",
)
def _datatype(op):
    kind = op.args[0]
    if "=" in kind:
        raise CommandError(
            f"per-channel types ({kind!r}) are not supported; use -d TYPE"
        )
    if kind not in _TYPES:
        raise CommandError(
            f"unknown data type {kind!r} (expected one of {', '.join(_TYPES)})"
        )
    op.ctx.output_format = kind


@command(
    "--preview",
    ninputs=1,
    metavars=("FILENAME",),
    writes=True,
    section=_READ,
    help="Write the top image as an sRGB PNG a person can look at",
    options=(
        Option(
            "background",
            "color",
            None,
            "colour r,g,b (one number: grey) composited under it",
        ),
    ),
)
def _preview(op, img):
    from reshadow.io import write_preview_png

    background = op.options.value("background")
    if background is not None:
        background = list(background)
    if img.has_z:
        source = img.depth()
    else:
        o = oiio()
        buf = img.buf
        pixels = check_buf(buf, img.name).get_pixels(o.FLOAT)
        n = pixels.shape[-1]
        source = pixels[..., 0] if n < 3 else pixels[..., : min(n, 4)]
        if n == 3:
            import numpy as np

            source = np.concatenate([source, np.ones_like(source[..., :1])], axis=-1)
    write_preview_png(source, op.args[0], background=background)
    return img


def print_info(ctx, img: Image, *, verbose: bool = False) -> None:
    """One line per image as oiiotool's --info prints it; metadata if verbose."""
    spec = img.header()
    fmt = str(spec.format)
    name = img.name
    size = f"{spec.width:4d} x {spec.height:4d}"
    kind = ""
    if img.path is not None:
        reader = oiio().ImageInput.open(img.path)
        if reader is not None:
            kind = " " + reader.format_name()
            reader.close()
    ctx.print(f"{name:<20} : {size}, {spec.nchannels} channel, {fmt}{kind}")
    if not verbose:
        return
    ctx.print(f"    channel list: {', '.join(spec.channelnames)}")
    if (spec.full_width, spec.full_height, spec.full_x, spec.full_y) != (
        spec.width,
        spec.height,
        spec.x,
        spec.y,
    ):
        ctx.print(
            f"    full/display size: {spec.full_width} x {spec.full_height}"
            f" at {spec.full_x},{spec.full_y}"
        )
    for attr in spec.extra_attribs:
        value = attr.value
        if isinstance(value, tuple):
            value = ", ".join(
                f"{v:g}" if isinstance(v, float) else str(v) for v in value
            )
        elif isinstance(value, str):
            value = f'"{value}"'
        ctx.print(f"    {attr.name}: {value}")


@command(
    "--printinfo",
    ninputs=1,
    section=_READ,
    help="Print the size, channels and metadata of the top image",
    options=(Option("verbose", bool, True, "metadata too"),),
)
def _printinfo(op, img):
    print_info(op.ctx, img, verbose=op.options.get_bool("verbose"))
    return img
