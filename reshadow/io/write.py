"""Writing depth images by the contract: EXR, quantized TIFF/PNG, previews.

See :mod:`reshadow.io` for the file forms.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

import numpy as np

from .._log import debug
from ..errors import OIIOError
from ..image import _QUANTIZED_EXT, DepthImage
from ..shadows.lights import lights_to_json
from ._common import _check, _oiio, filename
from .atomic import _discard, _write_buf, atomic_write, commit, temporary_file
from .quantized import depth_sidecar, quantize_depth

__all__ = ["write_depth_image", "write_preview_png", "to_imagebuf", "DepthImageStrips"]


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


def _spec(img: DepthImage, names: list[str], fmt, attrs: dict, fileformat: str):
    """The header of `img` written with channels `names` of type `fmt`: the
    source file's attributes, then the contract's (and `attrs`)."""
    oiio = _oiio()
    h, w = img.shape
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
    return spec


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
    spec = _spec(img, names, fmt, attrs, fileformat)
    buf = oiio.ImageBuf(spec)
    _check(buf, "creating image")
    if not buf.set_pixels(oiio.ROI(), np.ascontiguousarray(data)):
        raise OIIOError(f"setting pixels: {buf.geterror()}")
    if half and zbytes is None:
        buf.set_write_format(
            tuple([oiio.HALF] * 4 + [oiio.FLOAT] + [oiio.HALF] * len(extra_names))
        )
    return buf


#: Rows of one strip of :class:`DepthImageStrips` (a multiple of the 16-row
#: chunks of zip-compressed EXR).
_STRIP_ROWS = 128


class DepthImageStrips:
    """A DepthImage as the float32 pixels of :func:`to_imagebuf`, strip by strip.

    A writer can compress each strip while the next one is assembled
    (:func:`reshadow.io.atomic_write_strips`), and no image-sized
    interleaved copy is made: the result of a command that computed a
    DepthImage goes to an EXR file as :func:`to_imagebuf` would give it.

    Parameters
    ----------
    img : DepthImage
    rows : int, optional
        Rows per strip (a multiple of 16); by default 128.

    Attributes
    ----------
    spec : ImageSpec
        The header :func:`to_imagebuf` gives `img` (float channels R, G, B,
        A, Z and the extra channels, in their order).
    """

    def __init__(self, img: DepthImage, *, rows: int | None = None):
        rows = _STRIP_ROWS if rows is None else int(rows)
        if rows < 16 or rows % 16:
            raise ValueError(f"`rows` must be a multiple of 16, got {rows}")
        self.img = img
        self.rows = rows
        self.names = ["R", "G", "B", "A", "Z", *img.channels]
        self.spec = _spec(img, self.names, _oiio().FLOAT, {}, "exr")

    def strips(self):
        """Yield ``(y0, y1, pixels)``: rows y0..y1, top to bottom, float32
        arrays of shape (y1 - y0, W, nchannels) (fresh for each strip)."""
        img = self.img
        h, w = img.shape
        extra = [img.channels[n] for n in self.names[5:]]
        for y0 in range(0, h, self.rows):
            y1 = min(h, y0 + self.rows)
            px = np.empty((y1 - y0, w, len(self.names)), np.float32)
            px[..., :4] = img.rgba[y0:y1]
            px[..., 4] = img.z[y0:y1]
            for k, c in enumerate(extra):
                px[..., 5 + k] = c[y0:y1]
            yield y0, y1, px

    def to_buf(self):
        """All of it as an ImageBuf: :func:`to_imagebuf` of the image."""
        return to_imagebuf(self.img)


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
    path = Path(filename(path))  # DepthImageError for a name that is not UTF-8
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
    # Both files carry one id of this write: a reader that finds two ids
    # knows the colour and the depth are from different writes
    pair = os.urandom(8).hex()
    for b in (rgba, depth):
        for a in full.spec().extra_attribs:
            b.specmod().attribute(a.name, a.type, a.value)
        b.specmod().attribute(PAIR_ATTRIBUTE, pair)
        if b.spec().getattribute("DateTime") is None:
            b.specmod().attribute("DateTime", "")  # as atomic_write
    side = depth_sidecar(path)
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise OIIOError(f"{path}: directory {directory} does not exist")
    # Both written in full to temporaries first; then both renamed in place,
    # depth first, colour last, with this process's writers of pairs in
    # that directory kept out and interrupts held until both are in place
    tmps = []
    try:
        for b, target in ((depth, side), (rgba, path)):
            tmps.append(temporary_file(target))
            _write_buf(b, tmps[-1], target, "png")
        with _pair_commit(directory):
            commit(tmps[0], side)
            commit(tmps[1], path)
    except BaseException:
        for tmp in tmps:
            _discard(tmp)
        raise


#: Metadata of both files of a PNG pair: the same random id, per write.
PAIR_ATTRIBUTE = "reshadow:pair"


@contextlib.contextmanager
def _pair_commit(directory: Path):
    """The two renames of a PNG pair as one step: other processes' pair
    writes in `directory` wait (an advisory lock on the directory itself,
    which leaves no lock file), and SIGINT/SIGTERM are held until both
    files are in place (in the main thread, where Python receives them)."""
    import signal
    import threading

    fd = None
    try:
        fd = os.open(directory, os.O_RDONLY)
        import fcntl

        fcntl.flock(fd, fcntl.LOCK_EX)
    except (OSError, ImportError):  # no locks here (Windows, some mounts)
        if fd is not None:
            os.close(fd)
        fd = None
    held = (signal.SIGINT, signal.SIGTERM)
    mask = hasattr(signal, "pthread_sigmask") and (
        threading.current_thread() is threading.main_thread()
    )
    if mask:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        if mask:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
        if fd is not None:
            os.close(fd)  # and the lock with it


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
