"""Reading depth images by the contract: any file OIIO opens, and ImageBufs.

See :mod:`reshadow.io` for the file forms.
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import replace

import numpy as np

from .._constants import MAX_PIXELS_DEFAULT
from ..camera import Camera
from ..errors import DepthImageError, LightError, OIIOError
from ..image import DepthImage
from ..shadows.lights import lights_from_json
from ._common import _MANAGED, _check, _oiio
from .quantized import depth_sidecar, dequantize_depth

__all__ = ["read_depth_image", "from_imagebuf", "Z_NAMES"]


#: Channel names accepted as depth, in order of preference (OIIO's z_channel).
Z_NAMES = ("Z", "depth.Z", "depth")


# --------------------------------------------------------------------------
# Reading


def _attr_dict(spec) -> dict:
    return {a.name: a for a in spec.extra_attribs}


def _header_json(attrs: dict) -> dict:
    desc = attrs.get("ImageDescription")
    if desc is None or not isinstance(desc.value, str):
        return {}
    try:
        data = json.loads(desc.value)
    except json.JSONDecodeError:
        return {}
    return data.get("reshadow", {}) if isinstance(data, dict) else {}


def _get(attrs: dict, header: dict, name: str):
    """Attribute value by name, case-insensitively, or from the JSON header."""
    if name in attrs:
        return attrs[name].value
    low = name.lower()
    for k, a in attrs.items():
        if k.lower() == low:
            return a.value
    return header.get(name)


def _matrix(value, source: str, name: str):
    if value is None:
        return None
    if isinstance(value, str):
        try:
            value = [float(x) for x in value.replace(",", " ").split()]
        except ValueError:
            raise DepthImageError(f"{source}: {name} is not 16 numbers") from None
    arr = np.asarray(value, np.float64).ravel()
    if arr.size != 16:
        raise DepthImageError(f"{source}: {name} has {arr.size} values, expected 16")
    return arr.reshape(4, 4)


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


def from_imagebuf(
    buf,
    *,
    source: str = "<ImageBuf>",
    zeroisinf: bool = False,
    depth_buf=None,
    max_pixels: int | None = None,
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
    header = _header_json(attrs)
    if header.get("channels") and len(header["channels"]) == len(names):
        names = list(header["channels"])  # TIFF forgets channel names
    zbytes = _get(attrs, header, "reshadow:zbytes")
    zbytes = int(zbytes) if zbytes not in (None, "") else None

    # Pixels: integer files are read raw so quantized depth keeps every bit
    fmt = spec.format
    is_int = fmt.basetype in (
        oiio.UINT8,
        oiio.UINT16,
        oiio.UINT32,
        oiio.INT16,
        oiio.INT32,
    )
    raw = buf.get_pixels(fmt if is_int else oiio.FLOAT)
    _check(buf, source)
    if raw is None:
        raise OIIOError(f"{source}: could not read pixels")
    raw = raw.reshape(h, w, spec.nchannels)
    # Display window: pixels are addressed from its upper-left corner
    dw, dh, dx, dy = spec.full_width, spec.full_height, spec.full_x, spec.full_y
    if (dw, dh) == (0, 0):
        dw, dh, dx, dy = w, h, spec.x, spec.y
    maxval = float(np.iinfo(raw.dtype).max) if is_int else 1.0

    def channel(i):
        c = raw[..., i]
        return c.astype(np.float32) / np.float32(maxval) if is_int else c

    zi = _find_z(names, source)
    zsrc = source
    if depth_buf is not None:
        dspec = depth_buf.spec()
        dnames = list(dspec.channelnames)
        dz = _find_z(dnames, source)
        if dspec.nchannels != 1 and dz is None:
            raise DepthImageError(
                f"{source}: the depth image has channels {', '.join(dnames)}: "
                "expected one depth channel"
            )
        if (dspec.width, dspec.height) != (w, h):
            raise DepthImageError(
                f"{source}: depth image is {dspec.width}x{dspec.height} but the "
                f"colour image is {w}x{h}"
            )
        d_is_int = dspec.format.basetype in (oiio.UINT8, oiio.UINT16, oiio.UINT32)
        draw = depth_buf.get_pixels(dspec.format if d_is_int else oiio.FLOAT)
        _check(depth_buf, source)
        draw = draw.reshape(h, w, dspec.nchannels)[..., 0 if dz is None else dz]
        dattrs = _attr_dict(dspec)
        dheader = _header_json(dattrs)
        zraw, zint = draw, d_is_int
        zattrs, zheader = dattrs, dheader
        if zbytes is None:
            zb = _get(dattrs, dheader, "reshadow:zbytes")
            zbytes = int(zb) if zb not in (None, "") else None
    elif zi is None:
        raise DepthImageError(
            f"{zsrc}: no depth channel (looked for {', '.join(Z_NAMES)}; "
            f"channels: {', '.join(names)})"
        )
    else:
        zraw, zint = raw[..., zi], is_int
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
        zmin = _get(zattrs, zheader, "reshadow:zmin")
        zmax = _get(zattrs, zheader, "reshadow:zmax")
        if zmin in (None, "") or zmax in (None, ""):
            raise DepthImageError(
                f"{source}: quantized depth without reshadow:zmin/zmax"
            )
        z = dequantize_depth(zraw, zbytes, float(zmin), float(zmax))
        zstep = (float(zmax) - float(zmin)) / (2 ** (8 * zbytes) - 2)
    else:
        z = np.array(zraw, np.float32)
        zstep = None
    # (NaN -> +inf and the negative-depth check are DepthImage's own)
    if np.isnan(z).all():
        raise DepthImageError(f"{source}: depth is NaN at every pixel")
    if zeroisinf:
        z[z == 0] = np.inf

    # Colour: RGBA where present; a missing alpha means opaque where depth is
    idx = {n: i for i, n in enumerate(names)}
    rgba = np.zeros((h, w, 4), np.float32)
    for k, n in enumerate("RGB"):
        if n in idx:
            rgba[..., k] = channel(idx[n])
    if "A" in idx:
        rgba[..., 3] = channel(idx["A"])
    elif any(n in idx for n in "RGB"):
        rgba[..., 3] = 1.0
    else:
        rgba[..., 3] = np.isfinite(z)
    used = {idx.get(n) for n in "RGBA"} | {zi}
    channels = {n: channel(i) for i, n in enumerate(names) if i not in used}

    ltext = _get(attrs, header, "reshadow:lights")
    try:
        lights = lights_from_json(ltext, source=source)
    except LightError as exc:
        raise DepthImageError(str(exc)) from None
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
    w2c = _matrix(_get(attrs, header, "worldToCamera"), source, "worldToCamera")
    w2n = _matrix(_get(attrs, header, "worldToNDC"), source, "worldToNDC")
    if w2c is None or w2n is None:
        return None
    sampling = _get(attrs, header, "reshadow:sampling") or "center"
    depth = _get(attrs, header, "reshadow:depth") or "planar"
    if sampling not in ("center", "corner"):
        raise DepthImageError(
            f"{source}: reshadow:sampling is {sampling!r}; "
            "expected 'center' or 'corner'"
        )
    if depth not in ("planar", "ray"):
        raise DepthImageError(
            f"{source}: reshadow:depth is {depth!r}; expected 'planar' or 'ray'"
        )
    try:
        return Camera(w2c, w2n, width, height, sampling, depth)
    except ValueError as exc:
        raise DepthImageError(f"{source}: bad camera: {exc}") from None


def read_depth_image(
    path,
    *,
    zeroisinf: bool = False,
    depth_path=None,
    max_pixels: int | None = None,
) -> DepthImage:
    """Read a depth image file by the contract.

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

    Returns
    -------
    DepthImage

    Raises
    ------
    DepthImageError, OIIOError
        With the file name and the reason.
    """
    oiio = _oiio()
    path = str(path)
    if not os.path.exists(path):
        raise DepthImageError(f"{path}: no such file")
    if os.path.getsize(path) == 0:
        raise DepthImageError(f"{path}: empty file")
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
        buf, source=path, zeroisinf=zeroisinf, depth_buf=dbuf, max_pixels=max_pixels
    )
