"""Depth images in and out, by the contract (``shared/CONTRACT.md``).

This is the only core module that touches OpenImageIO. Every OIIO call is
checked: OIIO's silent ``has_error`` flag becomes an :class:`OIIOError`.

File forms
----------
* OpenEXR (first choice): float channels ``R G B A Z`` plus any extra ones
  (``shadow``, ``id``, ``P.X`` ...); the camera in the standard
  ``worldToCamera`` / ``worldToNDC`` attributes.
* TIFF (and other integer formats with enough channels): the contract's
  quantized depth (``reshadow:zbytes`` 1 to 4, ``reshadow:zmin``,
  ``reshadow:zmax``; ``V = 2^(8n) - 1`` is no depth). TIFF keeps neither
  channel names nor custom attributes, so the whole contract header is also
  written as JSON in ``ImageDescription`` and read back from there.
* PNG holds at most four channels and only string metadata: RGBA goes to the
  named file and the quantized depth to ``<stem>.Z.png`` beside it (the
  contract's "depth-only image given beside an RGBA image"); the contract
  attributes are written as text chunks (matrices as 16 numbers).
"""

from __future__ import annotations

import copy as _copy
import json
import os
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ._constants import MAX_PIXELS_DEFAULT
from ._log import debug
from .camera import Camera
from .errors import DepthImageError, LightError, NegativeDepthError, OIIOError
from .shadows.lights import Light, lights_from_json, lights_to_json

__all__ = [
    "DepthImage",
    "DepthImageError",
    "NegativeDepthError",
    "OIIOError",
    "read_depth_image",
    "write_depth_image",
    "write_preview_png",
    "from_imagebuf",
    "to_imagebuf",
    "atomic_write",
    "atomic_write_strips",
    "depth_sidecar",
    "quantize_depth",
    "dequantize_depth",
]


#: Channel names accepted as depth, in order of preference (OIIO's z_channel).
Z_NAMES = ("Z", "depth.Z", "depth")
#: Attributes this module reads and writes itself (not carried verbatim).
_MANAGED = {
    "worldToCamera",
    "worldToNDC",
    "reshadow:depth",
    "reshadow:sampling",
    "reshadow:lights",
    "reshadow:zmin",
    "reshadow:zmax",
    "reshadow:zbytes",
    "ImageDescription",
}
_QUANTIZED_EXT = {".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp", ".ppm"}


@dataclass
class DepthImage:
    """A depth image: premultiplied colour, depth, camera, lights, extras.

    The depth is validated here, once, so that code given a DepthImage
    trusts its `z`: it becomes float32, NaN becomes +inf (no depth), and
    negative depth raises :class:`NegativeDepthError` naming the image and
    the number of pixels.

    Attributes
    ----------
    rgba : ndarray of float32, shape (H, W, 4)
        Premultiplied colour and alpha (the covered fraction).
    z : ndarray of float32, shape (H, W)
        Depth in the camera's convention; +inf where there is no depth, never
        NaN or negative.
    camera : Camera or None
        None when the file carried no camera matrices.
    lights : list of Light
        In the file's world space (see :meth:`camera_lights`).
    channels : dict of str to ndarray (H, W) float32
        Extra channels (``shadow``, ``id``, ``P.X``, ``segment.id`` ...).
    attributes : list of (name, type, value)
        Other header attributes, written back unchanged.
    source : str or None
        The file it came from, for messages.
    zstep : float or None
        Quantization step of the depth when it was read from the contract's
        quantized storage (None for float depth); see
        :func:`reshadow.surface.terraces.deterrace`.
    """

    rgba: np.ndarray
    z: np.ndarray
    camera: Camera | None = None
    lights: list[Light] = field(default_factory=list)
    channels: dict[str, np.ndarray] = field(default_factory=dict)
    attributes: list = field(default_factory=list)
    source: str | None = None
    zstep: float | None = None

    def __post_init__(self):
        self.z = _valid_depth(self.z, self.name)
        if self.rgba is None:
            self.rgba = np.zeros((*self.z.shape, 4), np.float32)
            self.rgba[..., 3] = np.isfinite(self.z)
        self.rgba = np.asarray(self.rgba, np.float32)
        if self.rgba.shape != (*self.z.shape, 4):
            raise DepthImageError(
                f"{self.name}: rgba has shape {self.rgba.shape}, expected "
                f"{(*self.z.shape, 4)}"
            )
        for k, v in list(self.channels.items()):
            v = np.asarray(v, np.float32)
            if v.shape != self.z.shape:
                raise DepthImageError(
                    f"{self.name}: channel {k!r} has shape {v.shape}, "
                    f"expected {self.z.shape}"
                )
            self.channels[k] = v
        if self.camera is not None and self.camera.shape != self.z.shape:
            raise DepthImageError(
                f"{self.name}: camera is {self.camera.width}x{self.camera.height} "
                f"but the image is {self.z.shape[1]}x{self.z.shape[0]}"
            )

    @property
    def name(self) -> str:
        """The source file name, or '<array>'."""
        return self.source or "<array>"

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width)."""
        return self.z.shape  # type: ignore[return-value]

    @property
    def height(self) -> int:
        """Number of rows."""
        return int(self.z.shape[0])

    @property
    def width(self) -> int:
        """Number of columns."""
        return int(self.z.shape[1])

    @property
    def has_depth(self) -> np.ndarray:
        """Boolean (H, W): pixels with depth."""
        return np.isfinite(self.z)

    def copy(self) -> DepthImage:
        """A deep copy (arrays included)."""
        return replace(
            self,
            rgba=self.rgba.copy(),
            z=self.z.copy(),
            lights=list(self.lights),
            channels={k: v.copy() for k, v in self.channels.items()},
            attributes=_copy.deepcopy(self.attributes),
        )

    def require_camera(self, what: str = "this operation") -> Camera:
        """The camera, or a DepthImageError saying why it is missing."""
        if self.camera is None:
            hint = ""
            if self.source and Path(self.source).suffix.lower() in _QUANTIZED_EXT:
                hint = (
                    f" ({Path(self.source).suffix} files written by other tools "
                    "drop the camera matrices; use EXR)"
                )
            raise DepthImageError(
                f"{self.name}: {what} needs the camera matrices worldToCamera "
                f"and worldToNDC, which the file does not carry{hint}"
            )
        return self.camera

    def camera_lights(self) -> list[Light]:
        """The lights carried into camera space by this file's worldToCamera."""
        if not self.lights:
            return []
        cam = self.require_camera("placing its lights")
        return [light.transformed(cam.world_to_camera) for light in self.lights]

    def points(self) -> np.ndarray:
        """Camera-space point of every pixel, (H, W, 3); NaN where no depth."""
        return self.require_camera("computing positions").points(self.z)


def _valid_depth(z, name: str) -> np.ndarray:
    """`z` as float32 with NaN -> +inf; DepthImageError for a bad shape or
    negative depth. A clean float32 array is returned as it is (no copy)."""
    z = np.asarray(z, np.float32)
    if z.ndim != 2 or z.size == 0:
        raise DepthImageError(
            f"{name}: depth must be a non-empty 2-D array, got shape {z.shape}"
        )
    low = z.min()  # one pass: NaN if any pixel is NaN
    if np.isnan(low):
        z = np.where(np.isnan(z), np.float32(np.inf), z)
        low = z.min()
    if low < 0:
        raise NegativeDepthError(name, np.count_nonzero(z < 0))
    return z


# --------------------------------------------------------------------------
# OIIO plumbing


def _oiio():
    import OpenImageIO as oiio

    return oiio


def _check(buf, what: str):
    """Raise OIIOError if `buf` carries an error (OIIO does not raise)."""
    oiio = _oiio()
    if buf.has_error:
        raise OIIOError(f"{what}: {buf.geterror()}")
    msg = oiio.geterror()
    if msg:
        raise OIIOError(f"{what}: {msg}")
    return buf


def atomic_write(buf, path, *, fileformat: str = "") -> None:
    """Write an ImageBuf to `path` through a temporary file and a rename.

    A failure leaves no partial output and never touches an existing file.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise OIIOError(f"{path}: directory {directory} does not exist")
    spec = buf.spec()
    if hasattr(spec, "getattribute") and spec.getattribute("DateTime") is None:
        # OIIO stamps the wall-clock time on a header without one: an empty
        # stamp keeps outputs bit-identical between runs and machines
        buf.specmod().attribute("DateTime", "")
    tmp = _temporary_file(directory, path)
    try:
        ok = buf.write(tmp, fileformat=fileformat or path.suffix.lstrip("."))
        if not ok or buf.has_error:
            raise OIIOError(f"{path}: could not write: {buf.geterror()}")
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_strips(spec, strips, path) -> None:
    """Write an image strip by strip as it is computed, atomically.

    Each strip is compressed and written in a thread of its own while the
    next one is computed (OpenImageIO releases the GIL while it writes), so
    that the two overlap on separate cores. As :func:`atomic_write`, through
    a temporary file and a rename: an error, in a strip or in the writing,
    leaves no partial output and never touches an existing file.

    Parameters
    ----------
    spec : ImageSpec
        The file's header (``DateTime`` is left empty unless it is set).
    strips : iterable of (int, int, ndarray)
        ``(y0, y1, pixels)``, top to bottom, covering every row once: rows
        y0..y1 as float32 arrays of shape (y1 - y0, W, nchannels).
    path : str or Path
    """
    import queue
    import threading

    oiio = _oiio()
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise OIIOError(f"{path}: directory {directory} does not exist")
    spec = oiio.ImageSpec(spec)
    if spec.getattribute("DateTime") is None:
        spec.attribute("DateTime", "")  # as atomic_write: reproducible files
    tmp = _temporary_file(directory, path)
    out = oiio.ImageOutput.create(tmp)
    if out is None:
        os.unlink(tmp)
        raise OIIOError(f"{path}: could not write: {oiio.geterror()}")
    # two strips in flight at most: the one being written, the next one ready
    todo: queue.Queue = queue.Queue(maxsize=1)
    failed: list[str] = []
    written = [0]  # rows in the file

    def writer():
        # takes every item to the end (None), so that a put never blocks
        while (item := todo.get()) is not None:
            if failed:
                continue
            try:
                if out.write_scanlines(item[0], item[1], 0, item[2]):
                    written[0] = item[1]
                else:
                    failed.append(out.geterror() or "write failed")
            except BaseException as exc:  # noqa: BLE001 - reported by the caller
                failed.append(f"{type(exc).__name__}: {exc}")

    thread = None
    opened = False
    it = iter(strips)
    try:
        if not out.open(tmp, spec):
            raise OIIOError(f"{path}: could not write: {out.geterror()}")
        opened = True
        thread = threading.Thread(target=writer, name=f"write {path}")
        thread.start()
        rows = 0
        for y0, y1, pixels in it:
            if failed:
                break
            if y0 != rows:
                raise ValueError(f"strips must cover rows in order: {y0} after {rows}")
            todo.put((y0, y1, pixels))
            rows = y1
        todo.put(None)
        thread.join()
        thread = None
        if not failed and written[0] != spec.height:
            failed.append(f"{written[0]} of {spec.height} rows written")
        closed = out.close()
        opened = False
        if failed or not closed:
            why = failed[0] if failed else out.geterror()
            raise OIIOError(f"{path}: could not write: {why}")
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if thread is not None:
            failed.append("stopped")
            todo.put(None)
            thread.join()
        if opened:
            out.close()
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    finally:
        close = getattr(it, "close", None)
        if close is not None:
            close()  # a generator stopped early frees what it holds now


def _temporary_file(directory: Path, path: Path) -> str:
    """A new empty file beside `path`, as ``tempfile.mkstemp`` makes one (a
    random name, created exclusively, mode 0o600), without importing
    tempfile: a few milliseconds of every command's start-up."""
    flags = os.O_RDWR | os.O_CREAT | os.O_EXCL
    flags |= getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    suffix = path.suffix or ".exr"
    for _ in range(100):
        name = os.path.join(directory, f".{path.stem}.{os.urandom(6).hex()}{suffix}")
        try:
            fd = os.open(name, flags, 0o600)
        except FileExistsError:
            continue
        os.close(fd)
        return name
    raise FileExistsError(f"{directory}: no free temporary file name")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def depth_sidecar(path) -> Path:
    """The depth-only file written beside a PNG: ``x.png`` -> ``x.Z.png``."""
    path = Path(path)
    return path.with_name(f"{path.stem}.Z{path.suffix}")


# --------------------------------------------------------------------------
# Quantized depth (the thesis' optik storage, fixed by the contract)


def quantize_depth(
    z, nbytes: int, zmin: float | None = None, zmax: float | None = None
):
    """Map depth to the contract's integers ``V`` in ``[0, 2^(8n) - 2]``.

    Parameters
    ----------
    z : ndarray of shape (H, W)
        +inf or NaN for no depth.
    nbytes : int
        1 to 4.
    zmin, zmax : float, optional
        The mapped range; None derives it from the finite depths.

    Returns
    -------
    v : ndarray of uint8/uint16/uint32, shape (H, W)
        ``2^(8n) - 1`` where there is no depth. Rounded to nearest: the
        depth error is at most half a step ``(zmax - zmin) / (2^(8n) - 2)``.
    zmin, zmax : float
    """
    if nbytes not in (1, 2, 3, 4):
        raise ValueError(f"`zbytes` must be 1 to 4, got {nbytes}")
    z = np.asarray(z, np.float64)
    valid = np.isfinite(z)
    if zmin is None:
        zmin = float(z[valid].min()) if valid.any() else 0.0
    if zmax is None:
        zmax = float(z[valid].max()) if valid.any() else 1.0
    if not zmax >= zmin:
        raise ValueError(f"`zmax` ({zmax}) must be >= `zmin` ({zmin})")
    top = 2 ** (8 * nbytes) - 2
    span = zmax - zmin
    scale = top / span if span > 0 else 0.0
    v = np.full(z.shape, top + 1, np.uint64)
    q = np.rint((np.clip(z[valid], zmin, zmax) - zmin) * scale)
    v[valid] = np.clip(q, 0, top).astype(np.uint64)
    dtype = {1: np.uint8, 2: np.uint16, 3: np.uint32, 4: np.uint32}[nbytes]
    return v.astype(dtype), float(zmin), float(zmax)


def dequantize_depth(v, nbytes: int, zmin: float, zmax: float) -> np.ndarray:
    """Inverse of :func:`quantize_depth`; no-depth becomes +inf (float32)."""
    if nbytes not in (1, 2, 3, 4):
        raise ValueError(f"`zbytes` must be 1 to 4, got {nbytes}")
    v = np.asarray(v).astype(np.float64)
    top = 2 ** (8 * nbytes) - 2
    z = zmin + v * ((zmax - zmin) / top)
    z[v > top] = np.inf
    return z.astype(np.float32)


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


# --------------------------------------------------------------------------
# Writing


def _set_attr(spec, name, type_str, value):
    oiio = _oiio()
    try:
        spec.attribute(name, oiio.TypeDesc(type_str), value)
    except (TypeError, ValueError, RuntimeError):
        debug(__name__, "attribute %s (%s) not carried", name, type_str)


def _contract_attrs(img: DepthImage, extra: dict) -> dict:
    out = dict(extra)
    if img.camera is not None:
        out["worldToCamera"] = [float(x) for x in img.camera.world_to_camera.ravel()]
        out["worldToNDC"] = [float(x) for x in img.camera.world_to_ndc.ravel()]
        out["reshadow:sampling"] = img.camera.sampling
        out["reshadow:depth"] = img.camera.depth
    if img.lights:
        out["reshadow:lights"] = lights_to_json(img.lights)
    return out


def to_imagebuf(
    img: DepthImage,
    *,
    half: bool = False,
    zbytes: int | None = None,
    zmin: float | None = None,
    zmax: float | None = None,
    channels: list[str] | None = None,
    fileformat: str = "exr",
):
    """Build an ImageBuf holding `img` by the contract.

    Parameters
    ----------
    img : DepthImage
    half : bool
        Store colour (and extra channels) as half floats. Depth always stays
        float32: half would turn 70000 into inf and 1e-8 into 0.
    zbytes : int, optional
        Quantize depth to 1..4 bytes (integer files).
    channels : list of str, optional
        Extra channels to write (default all).
    fileformat : str
        Target format ('exr', 'tif', 'png'), for the metadata form.
    """
    oiio = _oiio()
    h, w = img.shape
    extra_names = list(img.channels) if channels is None else list(channels)
    names = ["R", "G", "B", "A", "Z", *extra_names]
    attrs: dict = {}
    if zbytes is not None:
        v, lo, hi = quantize_depth(img.z, zbytes, zmin, zmax)
        dtype = {1: np.uint8, 2: np.uint16, 3: np.uint32, 4: np.uint32}[zbytes]
        tmax = float(np.iinfo(dtype).max)
        data = np.empty((h, w, len(names)), dtype)

        # Colour and extras: normalized integers (clipped to [0, 1])
        def norm(c):
            # float64: float32 rounds 2^32 - 1 up to 2^32, which overflows
            c = np.nan_to_num(np.asarray(c, np.float64), nan=0.0)
            return np.rint(np.clip(c, 0, 1) * tmax).astype(dtype)

        for k in range(4):
            data[..., k] = norm(img.rgba[..., k])
        data[..., 4] = v
        for k, n in enumerate(extra_names):
            data[..., 5 + k] = norm(img.channels[n])
        fmt = {np.uint8: oiio.UINT8, np.uint16: oiio.UINT16, np.uint32: oiio.UINT32}[
            dtype
        ]
        attrs.update(
            {"reshadow:zbytes": zbytes, "reshadow:zmin": lo, "reshadow:zmax": hi}
        )
    else:
        data = np.empty((h, w, len(names)), np.float32)
        data[..., :4] = img.rgba
        data[..., 4] = img.z
        for k, n in enumerate(extra_names):
            data[..., 5 + k] = img.channels[n]
        fmt = oiio.FLOAT
    spec = oiio.ImageSpec(w, h, len(names), fmt)
    spec.channelnames = tuple(names)
    spec.alpha_channel = 3
    spec.z_channel = 4
    # Header attributes carried from the source file first, then the contract's
    for name, type_str, value in img.attributes:
        _set_attr(spec, name, type_str, value)
    attrs = _contract_attrs(img, attrs)
    for name, value in attrs.items():
        if name in ("worldToCamera", "worldToNDC"):
            if fileformat == "png":
                spec.attribute(name, " ".join(repr(x) for x in value))
            else:
                spec.attribute(name, oiio.TypeDesc("matrix"), tuple(value))
        elif isinstance(value, str):
            spec.attribute(name, value)
        elif isinstance(value, int):
            spec.attribute(name, str(value) if fileformat == "png" else value)
        else:
            spec.attribute(
                name, repr(float(value)) if fileformat == "png" else float(value)
            )
    if fileformat in ("tif", "tiff"):
        # TIFF keeps neither channel names nor custom attributes: JSON header
        spec.attribute(
            "ImageDescription", json.dumps({"reshadow": {**attrs, "channels": names}})
        )
    buf = oiio.ImageBuf(spec)
    _check(buf, "creating image")
    if not buf.set_pixels(oiio.ROI(), np.ascontiguousarray(data)):
        raise OIIOError(f"setting pixels: {buf.geterror()}")
    if half and zbytes is None:
        buf.set_write_format(
            tuple([oiio.HALF] * 4 + [oiio.FLOAT] + [oiio.HALF] * len(extra_names))
        )
    return buf


def write_depth_image(
    img: DepthImage,
    path,
    *,
    zbytes: int | None = None,
    zmin: float | None = None,
    zmax: float | None = None,
    half: bool = False,
) -> None:
    """Write `img` to `path` by the contract, atomically.

    EXR keeps float depth (``half=True`` stores colour as half; depth stays
    float). Integer formats store the contract's quantized depth:
    ``zbytes`` defaults to 2 for PNG and 4 for TIFF. A PNG gets its depth in
    the sidecar ``<stem>.Z.png`` (PNG holds at most four channels).
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext in _QUANTIZED_EXT:
        if zbytes is None:
            zbytes = 2 if ext == ".png" else 4
        if ext == ".png":
            if zbytes > 2:
                raise ValueError(
                    f"{path}: PNG holds at most 16 bits: zbytes must be 1 or 2"
                )
            _write_png_pair(img, path, zbytes, zmin, zmax)
            return
        fileformat = "tif" if ext in (".tif", ".tiff") else ext.lstrip(".")
    else:
        fileformat = ext.lstrip(".") or "exr"
    buf = to_imagebuf(
        img, half=half, zbytes=zbytes, zmin=zmin, zmax=zmax, fileformat=fileformat
    )
    atomic_write(buf, path)


def _write_png_pair(img, path: Path, zbytes, zmin, zmax):
    oiio = _oiio()
    full = to_imagebuf(
        img, zbytes=zbytes, zmin=zmin, zmax=zmax, channels=[], fileformat="png"
    )
    rgba = oiio.ImageBufAlgo.channels(full, (0, 1, 2, 3))
    _check(rgba, f"{path}: splitting channels")
    depth = oiio.ImageBufAlgo.channels(full, (4,), newchannelnames=("Z",))
    _check(depth, f"{path}: splitting channels")
    for b in (rgba, depth):
        for a in full.spec().extra_attribs:
            b.specmod().attribute(a.name, a.type, a.value)
    side = depth_sidecar(path)
    atomic_write(depth, side)
    atomic_write(rgba, path)


def write_preview_png(image, path, *, background=None) -> None:
    """Write an 8-bit sRGB PNG a person can look at (colour over `background`).

    Parameters
    ----------
    image : DepthImage or ndarray (H, W, 4) premultiplied, or (H, W) grey
    background : (3,) floats, optional
        Linear colour composited under the image (default: black).
    """
    oiio = _oiio()
    arr = image.rgba if isinstance(image, DepthImage) else np.asarray(image, np.float32)
    if arr.ndim == 2:
        arr = np.repeat(arr[..., None], 3, axis=-1)
    rgb = np.array(arr[..., :3], np.float32)
    if arr.shape[-1] == 4 and background is not None:
        rgb += (1 - arr[..., 3:4]) * np.asarray(background, np.float32)
    rgb = np.nan_to_num(rgb, nan=0.0, posinf=1.0, neginf=0.0)
    # Linear -> sRGB transfer function, then 8 bits
    rgb = np.clip(rgb, 0, 1)
    srgb = np.where(
        rgb <= 0.0031308, 12.92 * rgb, 1.055 * np.power(rgb, 1 / 2.4) - 0.055
    )
    data = np.rint(srgb * 255).astype(np.uint8)
    spec = oiio.ImageSpec(data.shape[1], data.shape[0], 3, oiio.UINT8)
    spec.attribute("oiio:ColorSpace", "sRGB")
    buf = oiio.ImageBuf(spec)
    buf.set_pixels(oiio.ROI(), np.ascontiguousarray(data))
    _check(buf, f"{path}")
    atomic_write(buf, path)
