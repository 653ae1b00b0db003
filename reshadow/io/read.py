"""Reading depth images by the contract: any file OIIO opens, and ImageBufs.

See :mod:`reshadow.io` for the file forms.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from dataclasses import replace

import numpy as np

from .._constants import MAX_PIXELS_DEFAULT
from ..camera import Camera
from ..errors import DepthImageError, LightError, OIIOError
from ..image import DepthImage
from ..shadows.lights import lights_from_json
from ._common import _MANAGED, Z_NAMES, _check, _oiio, filename
from .deep import flatten_deep
from .layers import layer_imagebuf, layers_of, parts_of, pick_layer, plain_parts
from .quantized import check_quantized, depth_sidecar, dequantize_depth

__all__ = [
    "ATTRIBUTES",
    "BLENDER_NO_DEPTH",
    "Z_NAMES",
    "attribute",
    "from_imagebuf",
    "header_lights",
    "read_depth_image",
]


#: The depth Blender writes where a pixel's centre ray hits nothing (float32
#: ``1e10`` exactly, in Cycles' and EEVEE's Depth pass, single- or multi-layer).
#: Read as no depth (+inf) only from files whose ``Software`` header starts
#: with "Blender" (or that carry Blender's ``BlenderMultiChannel`` attribute):
#: the contract reserves +inf, NaN and (with zeroisinf) 0 for no depth and no
#: finite value, so a contract file keeps a depth of 1e10 or more as it is.
BLENDER_NO_DEPTH = 1e10


# --------------------------------------------------------------------------
# Reading


def _attr_dict(spec) -> dict:
    return {a.name: a for a in spec.extra_attribs}


def _header_json(attrs: dict, source: str | None = None) -> dict:
    """The ``reshadow`` object of a JSON ``ImageDescription`` (TIFF, PNG).

    A description that is not JSON, or JSON that is not an object, is another
    program's text and is ignored; a ``reshadow`` entry that is not an object,
    or ``channels`` that are not channel names, is an error.
    """
    desc = attrs.get("ImageDescription")
    if desc is None or not isinstance(desc.value, str):
        return {}
    try:
        data = json.loads(desc.value)
    except (json.JSONDecodeError, RecursionError):
        return {}
    if not isinstance(data, dict) or "reshadow" not in data:
        return {}
    header = data["reshadow"]
    if source is None:
        path = attrs.get("oiio:SourcePath")
        source = str(path.value) if path is not None else "<ImageBuf>"
    if not isinstance(header, dict):
        raise DepthImageError(
            f"{source}: ImageDescription's reshadow entry must be a JSON object, "
            f"got {_shown(header)}"
        )
    channels = header.get("channels")
    if channels is not None and not (
        isinstance(channels, list) and all(isinstance(c, str) for c in channels)
    ):
        raise DepthImageError(
            f"{source}: ImageDescription's reshadow channels must be a JSON array "
            f"of channel names, got {_shown(channels)}"
        )
    return header


def _get(attrs: dict, header: dict, name: str):
    """Attribute value by name, case-insensitively, or from the JSON header."""
    if name in attrs:
        return attrs[name].value
    low = name.lower()
    for k, a in attrs.items():
        if k.lower() == low:
            return a.value
    return header.get(name)


# --------------------------------------------------------------------------
# The contract's header attributes, each read with its type


def _shown(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _real(value) -> float:
    if isinstance(value, bool) or not isinstance(
        value, (int, float, str, np.integer, np.floating)
    ):
        raise TypeError("not a number")
    x = float(value)
    if not math.isfinite(x):
        raise ValueError("not finite")
    return x


def _zbytes(value) -> int:
    x = _real(value)
    if x != int(x) or not 1 <= x <= 4:
        raise ValueError("not 1 to 4")
    return int(x)


def _thickness(value) -> float:
    x = _real(value)
    if x < 0:
        raise ValueError("negative")
    return x


def _matrix16(value) -> np.ndarray:
    if isinstance(value, str):
        value = value.replace(",", " ").replace("[", " ").replace("]", " ").split()
    if isinstance(value, (int, float, bool, dict)):
        raise TypeError("not a matrix")
    arr = np.asarray([_real(x) for x in np.asarray(value, object).ravel()])
    if arr.size != 16:
        raise ValueError("not 16 numbers")
    return arr.reshape(4, 4)


def _choice(*choices):
    def parse(value):
        if value not in choices:
            raise ValueError("not a choice")
        return value

    return parse


def _lights_text(value) -> str:
    if isinstance(value, (list, dict)):  # the JSON header holds it parsed
        return json.dumps(value)
    if not isinstance(value, str):
        raise TypeError("not text")
    return value


#: Every header attribute of the contract: how it is read, what it must be.
ATTRIBUTES = {
    "worldToCamera": (_matrix16, "a 4x4 matrix (16 finite numbers)"),
    "worldToNDC": (_matrix16, "a 4x4 matrix (16 finite numbers)"),
    "reshadow:depth": (_choice("planar", "ray"), "'planar' or 'ray'"),
    "reshadow:sampling": (_choice("center", "corner"), "'center' or 'corner'"),
    "reshadow:lights": (_lights_text, "a JSON array of lights (text)"),
    "reshadow:zmin": (_real, "a finite number"),
    "reshadow:zmax": (_real, "a finite number"),
    "reshadow:zbytes": (_zbytes, "an integer from 1 to 4"),
    "reshadow:thickness": (_thickness, "a finite number >= 0"),
}


def attribute(attrs: dict, header: dict, name: str, source: str):
    """The contract attribute `name` read with its type, or None when absent.

    Parameters
    ----------
    attrs : dict
        The header's attributes by name (``{a.name: a}``).
    header : dict
        The JSON header of a TIFF or PNG (:func:`_header_json`).
    name : str
        A key of :data:`ATTRIBUTES`.
    source : str
        The file, for messages.

    Raises
    ------
    DepthImageError
        Naming `source`, `name`, what was expected and what the file holds.
    """
    value = _get(attrs, header, name)
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    parse, expected = ATTRIBUTES[name]
    try:
        return parse(value)
    except (TypeError, ValueError, OverflowError):
        raise DepthImageError(
            f"{source}: {name} must be {expected}, got {_shown(value)}"
        ) from None


def header_lights(attrs: dict, header: dict, source: str) -> list:
    """The lights of a header's ``reshadow:lights``, as :func:`attribute` reads.

    Raises
    ------
    DepthImageError
        Naming `source` when the attribute is not the contract's lights.
    """
    text = attribute(attrs, header, "reshadow:lights", source)
    try:
        return lights_from_json(text, source=source)
    except LightError as exc:
        raise DepthImageError(str(exc)) from None


def _is_blender(attrs: dict) -> bool:
    software = attrs.get("Software")
    if software is not None and str(software.value).startswith("Blender"):
        return True
    return "BlenderMultiChannel" in attrs


def _find_z(names: list[str], source: str, z_channel: int = -1) -> int | None:
    found = [i for i, n in enumerate(names) if n in Z_NAMES]
    if len(found) > 1:
        raise DepthImageError(
            f"{source}: ambiguous depth: channels {', '.join(names[i] for i in found)} "
            f"all name a depth (channels: {', '.join(names)})"
        )
    if found:
        return found[0]
    return None


#: Rows read at a time from a scanline file: a multiple of the 1, 16 or 32
#: rows of an EXR compression's chunk, but for those of 256 (see _strip_rows).
_READ_ROWS = 64


def _strip_rows(spec) -> int:
    """Rows of a strip of :func:`_pixel_strips`: whole chunks of the file
    (DWAB's and HTJ2K-256's chunks are 256 rows)."""
    comp = str(spec.getattribute("compression") or "").lower()
    return 256 if comp.startswith("dwab") or "256" in comp else _READ_ROWS


def _pixel_strips(buf, fmt, source: str, file: str | None):
    """`buf`'s pixels as `fmt`, top to bottom: ``(r0, r1, pixels)`` with
    pixels of shape (r1 - r0, W, channels), rows counted from the data
    window's top.

    From `file` by an ImageInput when given. A scanline file is read a strip
    of a few chunks at a time: no image-sized interleaved buffer is made (or
    touched, page by page, in a fresh process) only to be split into the
    image's arrays. Otherwise one strip: all of `buf`, or one read of the
    whole image, which costs about half of ImageBuf's tile-cache path.
    """
    spec = buf.spec()
    h, w, n = spec.height, spec.width, spec.nchannels
    if file is None:
        raw = buf.get_pixels(fmt)
        _check(buf, source)
        if raw is None:
            raise OIIOError(f"{source}: could not read pixels")
        yield 0, h, raw.reshape(h, w, n)
        return
    oiio = _oiio()
    inp = oiio.ImageInput.open(file)
    if inp is None:
        raise OIIOError(f"{source}: {oiio.geterror() or 'cannot open'}")
    try:
        fspec = inp.spec()
        rows = h if fspec.tile_width else _strip_rows(fspec)
        for r0 in range(0, h, rows):
            r1 = min(h, r0 + rows)
            if fspec.tile_width:
                raw = inp.read_image(0, 0, 0, n, fmt)
            else:
                raw = inp.read_scanlines(0, 0, spec.y + r0, spec.y + r1, 0, 0, n, fmt)
            if raw is None or inp.has_error:
                raise OIIOError(
                    f"{source}: {inp.geterror() or 'could not read pixels'}"
                )
            yield r0, r1, raw.reshape(r1 - r0, w, n)
    finally:
        inp.close()
    oiio.geterror()  # the read's own messages are reported above


def from_imagebuf(
    buf,
    *,
    source: str = "<ImageBuf>",
    zeroisinf: bool = False,
    depth_buf=None,
    max_pixels: int | None = None,
    file: str | None = None,
) -> DepthImage:
    """Convert an ImageBuf to a DepthImage, validating it by the contract.

    Parameters
    ----------
    buf : OpenImageIO.ImageBuf
    source : str
        Name for messages (the file name).
    zeroisinf : bool
        Treat Z = 0 as no depth.
    depth_buf : ImageBuf, optional
        A depth-only image (one channel) given beside an RGBA image.
    max_pixels : int, optional
        Refuse images larger than this before reading pixels.
    file : str, optional
        The file `buf` was opened on and has not read yet (its first
        subimage): its pixels are then read straight from the file.

    Raises
    ------
    DepthImageError
        Naming `source` and the reason (missing or ambiguous Z, negative
        depth, all-NaN depth, zero size, bad lights JSON ...).
    OIIOError
        If OIIO failed to read the pixels (corrupt or truncated files).
    """
    oiio = _oiio()
    spec = buf.spec()
    _check(buf, source)
    if spec.deep:
        buf = flatten_deep(buf, source)
        spec = buf.spec()
        file = None
    limit = MAX_PIXELS_DEFAULT if max_pixels is None else int(max_pixels)
    w, h = spec.width, spec.height
    if w <= 0 or h <= 0 or spec.nchannels <= 0:
        raise DepthImageError(
            f"{source}: zero-size image ({w}x{h}, {spec.nchannels} channels)"
        )
    if w * h > limit:
        raise DepthImageError(
            f"{source}: header claims {w}x{h} = {w * h} pixels, over the limit of "
            f"{limit} (raise it with max_pixels / --maxpixels)"
        )
    names = list(spec.channelnames)
    attrs = _attr_dict(spec)
    header = _header_json(attrs, source)
    if header.get("channels") and len(header["channels"]) == len(names):
        names = list(header["channels"])  # TIFF forgets channel names
    zbytes = attribute(attrs, header, "reshadow:zbytes", source)
    fmt = spec.format

    # Pixels: integer files are read raw so quantized depth keeps every bit
    is_int = fmt.basetype in (
        oiio.UINT8,
        oiio.UINT16,
        oiio.UINT32,
        oiio.INT16,
        oiio.INT32,
    )
    # Display window: pixels are addressed from its upper-left corner
    dw, dh, dx, dy = spec.full_width, spec.full_height, spec.full_x, spec.full_y
    if (dw, dh) == (0, 0):
        dw, dh, dx, dy = w, h, spec.x, spec.y
    if (dw, dh) != (w, h):
        # The display window is allocated too: the same limits as the data's
        from .._budget import check_memory

        if dw * dh > limit:
            raise DepthImageError(
                f"{source}: display window {dw}x{dh} = {dw * dh} pixels, over the "
                f"limit of {limit} (raise it with max_pixels / --maxpixels)"
            )
        check_memory(
            4.0 * dw * dh * (spec.nchannels + 5), f"{source}: display window {dw}x{dh}"
        )

    # Each channel into an array of its own as the pixels are read: colour,
    # the file's depth (unless a depth file gives it) and the other channels
    zi = _find_z(names, source)
    idx = {n: i for i, n in enumerate(names)}
    rgba = np.zeros((h, w, 4), np.float32)
    planes = [(idx[n], rgba[..., k]) for k, n in enumerate("RGBA") if n in idx]
    used = {idx.get(n) for n in "RGBA"} | {zi}
    extra = {n: i for i, n in enumerate(names) if i not in used}
    channels = {n: np.empty((h, w), np.float32) for n in extra}
    planes += [(extra[n], c) for n, c in channels.items()]
    zmain = None
    for r0, r1, px in _pixel_strips(buf, fmt if is_int else oiio.FLOAT, source, file):
        if zi is not None and depth_buf is None:
            if zmain is None:
                zmain = np.empty((h, w), px.dtype)
            zmain[r0:r1] = px[..., zi]
        # an integer file's colour and extras as fractions of its largest value
        scale = np.float32(np.iinfo(px.dtype).max) if is_int else None
        for i, dest in planes:
            c = px[..., i]
            dest[r0:r1] = c.astype(np.float32) / scale if is_int else c

    zsrc = source
    if depth_buf is not None:
        # The depth file's own problems name it, not the colour file
        zsrc = str(getattr(depth_buf, "name", "") or source)
        dspec = depth_buf.spec()
        if dspec.deep:
            depth_buf = flatten_deep(depth_buf, zsrc)
            dspec = depth_buf.spec()
        dnames = list(dspec.channelnames)
        dz = _find_z(dnames, zsrc)
        if dspec.nchannels != 1 and dz is None:
            raise DepthImageError(
                f"{zsrc}: the depth image has channels {', '.join(dnames)}: "
                "expected one depth channel"
            )
        if (dspec.width, dspec.height) != (w, h):
            raise DepthImageError(
                f"{zsrc}: depth image is {dspec.width}x{dspec.height} but the "
                f"colour image {source} is {w}x{h}"
            )
        d_is_int = dspec.format.basetype in (oiio.UINT8, oiio.UINT16, oiio.UINT32)
        draw = depth_buf.get_pixels(dspec.format if d_is_int else oiio.FLOAT)
        _check(depth_buf, zsrc)
        draw = draw.reshape(h, w, dspec.nchannels)[..., 0 if dz is None else dz]
        dattrs = _attr_dict(dspec)
        dheader = _header_json(dattrs, zsrc)
        # A PNG pair carries one id per write: colour and depth of two
        # writes are never read as one image (older files have no id)
        ids = [
            _get(a, hd, "reshadow:pair")
            for a, hd in ((attrs, header), (dattrs, dheader))
        ]
        if None not in ids and str(ids[0]) != str(ids[1]):
            raise DepthImageError(
                f"{source} and {zsrc} are from different writes (reshadow:pair "
                f"{ids[0]} and {ids[1]}): write the image again"
            )
        zraw, zint = draw, d_is_int
        zattrs, zheader = dattrs, dheader
        # the depth file's own storage first (a PNG pair carries it in both)
        dzbytes = attribute(dattrs, dheader, "reshadow:zbytes", zsrc)
        zbytes = zbytes if dzbytes is None else dzbytes
    elif zi is None:
        raise DepthImageError(
            f"{zsrc}: no depth channel (looked for {', '.join(Z_NAMES)}; "
            f"channels: {', '.join(names)})"
        )
    else:
        zraw, zint = zmain, is_int
        zattrs, zheader = attrs, header
        fmts = list(spec.channelformats) or [fmt] * spec.nchannels
        if fmts[zi].basetype == oiio.HALF:
            # Half floats hold depth to 1/2048 relative and overflow at 65504
            warnings.warn(
                f"{source}: depth channel {names[zi]} is stored as half floats "
                "(depths over 65504 read as no depth; 11-bit precision)",
                UserWarning,
                stacklevel=3,
            )

    # Depth: dequantize integers, map every no-depth sentinel to +inf
    if zint:
        if zbytes is None:
            raise DepthImageError(
                f"{source}: integer depth without reshadow:zbytes/zmin/zmax "
                "(the contract's quantized depth)"
            )
        zmin = attribute(zattrs, zheader, "reshadow:zmin", zsrc)
        zmax = attribute(zattrs, zheader, "reshadow:zmax", zsrc)
        if zmin is None or zmax is None:
            raise DepthImageError(f"{zsrc}: quantized depth without reshadow:zmin/zmax")
        try:
            check_quantized(zraw, zbytes, zmin, zmax)
        except ValueError as exc:
            raise DepthImageError(f"{zsrc}: {exc}") from None
        z = dequantize_depth(zraw, zbytes, zmin, zmax)
        zstep = (zmax - zmin) / (2 ** (8 * zbytes) - 2)
    else:
        # the file's float depth was read into an array of its own
        z = zraw if zraw is zmain else np.array(zraw, np.float32)
        zstep = None
    # (NaN -> +inf and the negative-depth check are DepthImage's own)
    if np.isnan(z).all():
        raise DepthImageError(f"{source}: depth is NaN at every pixel")
    if zeroisinf:
        z[z == 0] = np.inf
    if not zint and (_is_blender(zattrs) or _is_blender(attrs)):
        z[z >= BLENDER_NO_DEPTH] = np.inf

    # Colour: RGBA where present; a missing alpha means opaque where depth is
    if "A" not in idx:
        rgba[..., 3] = 1.0 if any(n in idx for n in "RGB") else np.isfinite(z)

    lights = header_lights(attrs, header, source)
    attribute(attrs, header, "reshadow:thickness", source)  # checked here, once
    keep = [
        (a.name, str(a.type), a.value)
        for a in spec.extra_attribs
        if a.name not in _MANAGED
        and not a.name.startswith("oiio:")
        and a.name.lower() not in {m.lower() for m in _MANAGED}
    ]
    img = DepthImage(rgba, z, None, lights, channels, keep, source, zstep)
    if (dw, dh, dx, dy) != (w, h, spec.x, spec.y):
        img = _to_display_window(img, spec, dw, dh, dx, dy)
    img.camera = _camera_from(attrs, header, source, dw, dh)
    return img


def _to_display_window(img: DepthImage, spec, dw, dh, dx, dy) -> DepthImage:
    """Place the data window's pixels into the display window (no depth around)."""
    out_z = np.full((dh, dw), np.inf, np.float32)
    out_rgba = np.zeros((dh, dw, 4), np.float32)
    chans = {k: np.zeros((dh, dw), np.float32) for k in img.channels}
    x0, y0 = spec.x - dx, spec.y - dy
    xs, ys = max(0, x0), max(0, y0)
    xe, ye = min(dw, x0 + spec.width), min(dh, y0 + spec.height)
    if xe > xs and ye > ys:
        src = np.s_[ys - y0 : ye - y0, xs - x0 : xe - x0]
        out_z[ys:ye, xs:xe] = img.z[src]
        out_rgba[ys:ye, xs:xe] = img.rgba[src]
        for k in chans:
            chans[k][ys:ye, xs:xe] = img.channels[k][src]
    return replace(img, rgba=out_rgba, z=out_z, channels=chans)


def _camera_from(attrs, header, source, width, height) -> Camera | None:
    w2c = attribute(attrs, header, "worldToCamera", source)
    w2n = attribute(attrs, header, "worldToNDC", source)
    sampling = attribute(attrs, header, "reshadow:sampling", source) or "center"
    depth = attribute(attrs, header, "reshadow:depth", source) or "planar"
    if w2c is None or w2n is None:
        return None
    try:
        return Camera(w2c, w2n, width, height, sampling, depth)
    except ValueError as exc:
        raise DepthImageError(f"{source}: bad camera: {exc}") from None


def reads_as_imagebuf(path) -> bool:
    """True if :func:`read_depth_image` of `path` (no `layer`, no
    `depth_path`) is :func:`from_imagebuf` of the file's ImageBuf.

    So it is for a single-part file with a depth channel and no renderer
    view layers: a caller that already reads the file into an ImageBuf (in
    a background thread) can convert that one instead of reading again.
    """
    return plain_parts(parts_of(filename(path)))


def read_depth_image(
    path,
    *,
    zeroisinf: bool = False,
    depth_path=None,
    max_pixels: int | None = None,
    layer: str | None = None,
) -> DepthImage:
    """Read a depth image file by the contract, or a renderer's multi-layer EXR.

    Parameters
    ----------
    path : str or Path
        EXR (preferred), TIFF, PNG ... A PNG's depth is read from
        ``<stem>.Z.png`` beside it when the file itself has no depth.
    zeroisinf : bool
        Treat Z = 0 as no depth (as ``oiiotool --zover:zeroisinf=1``).
    depth_path : str or Path, optional
        A depth-only image (one channel) to pair with an RGBA file.
    max_pixels : int, optional
        Largest accepted image; refused from the header, before allocating.
    layer : str, optional
        The view layer to read from a multi-part or multi-layer file
        (Blender's ``ViewLayer``; ``""`` for the unnamed ``R G B A Z``). If
        None, the file's only layer with a depth, or its unnamed one.

    Returns
    -------
    DepthImage

    Raises
    ------
    DepthImageError, OIIOError
        With the file name and the reason (for layers: the layers found).

    Notes
    -----
    Beauty and depth are found across the file's parts (OpenEXR multi-part,
    one OIIO subimage each) by their channel names (see
    :func:`reshadow.io.layers.layers_of`). The
    other channels are kept in :attr:`DepthImage.channels` under their full
    names (``ViewLayer.CryptoObject00.r``, ``ViewLayer.Combined_key.R`` ...);
    a single-part file with the contract's ``Z`` reads as it always has.
    """
    oiio = _oiio()
    path = filename(path)
    if depth_path is not None:
        depth_path = filename(depth_path)
    if not os.path.exists(path):
        raise DepthImageError(f"{path}: no such file")
    if os.path.getsize(path) == 0:
        raise DepthImageError(f"{path}: empty file")
    if depth_path is None:
        parts = parts_of(path)
        if layer is not None or not plain_parts(parts):
            layers = layers_of(path, parts)
            if layer is not None or layers or len(parts) > 1:
                name = pick_layer(path, layers, layer, parts)
                buf = layer_imagebuf(path, parts, layers[name])
                return from_imagebuf(
                    buf, source=path, zeroisinf=zeroisinf, max_pixels=max_pixels
                )
    buf = oiio.ImageBuf(path)
    if not buf.init_spec(path, 0, 0) or buf.has_error:
        raise OIIOError(f"{path}: cannot read: {buf.geterror() or oiio.geterror()}")
    names = list(buf.spec().channelnames)
    dbuf = None
    if depth_path is None and not any(n in Z_NAMES for n in names):
        side = depth_sidecar(path)
        header = _header_json(_attr_dict(buf.spec()))
        if side.exists() and not header.get("channels"):
            depth_path = side
    if depth_path is not None:
        dbuf = oiio.ImageBuf(str(depth_path))
        if not dbuf.init_spec(str(depth_path), 0, 0) or dbuf.has_error:
            raise OIIOError(f"{depth_path}: cannot read: {dbuf.geterror()}")
    return from_imagebuf(
        buf, source=path, zeroisinf=zeroisinf, depth_buf=dbuf, max_pixels=max_pixels,
        file=path,
    )  # fmt: skip
