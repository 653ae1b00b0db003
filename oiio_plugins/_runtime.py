"""What commands see when they run: stack images, the op, the run context.

An :class:`Image` on the stack holds an OpenImageIO ``ImageBuf``, a
:class:`reshadow.image.DepthImage`, or both, and converts on demand: a file name
pushes an image that is read only when a command needs its pixels, through
``reshadow.io.read_depth_image`` when the command wants a depth image and as
an ``ImageBuf`` for plain oiiotool-style ops.

Nothing here imports OpenImageIO or numpy at import time.
"""

from __future__ import annotations

import math
import os
import sys
import threading

from reshadow._constants import MAX_PIXELS_DEFAULT

from ._options import Options

__all__ = ["Context", "Image", "Op", "check_buf", "oiio"]

#: Depth channel names (the contract's, as OIIO's ``spec.z_channel``).
Z_NAMES = ("Z", "depth.Z", "depth")


def oiio():
    """The OpenImageIO module (imported on first use: start-up stays fast)."""
    import OpenImageIO

    return OpenImageIO


def check_buf(buf, what: str):
    """Return `buf`, or raise OIIOError with OIIO's message if it has an error."""
    from reshadow.errors import OIIOError

    if buf is None:
        raise OIIOError(f"{what}: no result")
    if buf.has_error:
        raise OIIOError(f"{what}: {buf.geterror()}")
    return buf


class Image:
    """One image on the stack.

    Parameters
    ----------
    buf : ImageBuf, optional
    depth : DepthImage, optional
    path : str, optional
        The file it is read from (read lazily).
    name : str, optional
        For messages; the path when read from a file.
    zeroisinf : bool
        Read Z = 0 as no depth (``-i:zeroisinf=1``).
    depth_path : str, optional
        A depth-only image to pair with an RGBA file (``-i:depth=FILE``).
    layer : str, optional
        The view layer of a multi-layer file (``-i:layer=NAME``).
    scene : (str, str or None, int or None), optional
        A USD stage (``--scene``) whose camera and lights the image takes
        where its file carries none, the camera prim to use
        (``--scene:camera=``; None: the stage's only camera), and the frame
        of a sequence (None: the file's ``Frame`` attribute, as Blender
        writes it, else the stage's earliest time samples).
    max_pixels : int, optional
        Largest accepted image (``--maxpixels``).
    source : object, optional
        A result still to be computed: its ``spec`` (the header), ``strips()``
        (the pixels, strip by strip, for a writer that takes them as they
        come) and ``to_buf()`` (all of them, when a command needs the pixels).
    """

    def __init__(
        self,
        *,
        buf=None,
        depth=None,
        path: str | None = None,
        name: str | None = None,
        zeroisinf: bool = False,
        depth_path: str | None = None,
        layer: str | None = None,
        scene: tuple | None = None,
        max_pixels: int | None = None,
        source=None,
    ):
        self._buf = buf
        self._source = source
        self._depth = depth
        self.path = path
        self.name = name or path or getattr(depth, "source", None) or "<image>"
        self.zeroisinf = zeroisinf
        self.depth_path = depth_path
        self.layer = layer
        self.scene = scene
        self.max_pixels = max_pixels
        #: The representation that is authoritative ('buf' or 'depth').
        self.primary = "depth" if depth is not None and buf is None else "buf"
        self._header = None
        self._reader = None
        self._making = None  # the DepthImage being made in the background

    # construction ---------------------------------------------------------
    @classmethod
    def from_file(cls, path: str, **kw) -> Image:
        """Push a file: check it exists and its header reads; pixels later."""
        from reshadow.io._common import filename

        path = filename(path)  # a name OpenImageIO can be given, or the error
        problem = None
        if not os.path.exists(path):
            problem = "no such file"
        elif os.path.isdir(path):
            problem = "is a directory, not an image"
        elif os.path.getsize(path) == 0:
            problem = "empty file"
        if problem is not None:
            # imported here: reshadow.io loads numpy, which a valid file's
            # header does not need (start_read overlaps it with the pixels)
            from reshadow.errors import DepthImageError

            raise DepthImageError(f"{path}: {problem}")
        img = cls(path=path, **kw)
        img.header()  # unknown formats and bad headers fail here, naming the file
        return img

    def header(self):
        """The ImageSpec (from the file header when not yet read)."""
        if self._buf is not None:
            return self._buf.spec()
        if self._source is not None:
            return self._source.spec
        if self._header is None and self.path is not None:
            o = oiio()
            buf = o.ImageBuf(self.path)
            if not buf.init_spec(self.path, 0, 0) or buf.has_error:
                from reshadow.errors import OIIOError

                msg = buf.geterror() or o.geterror() or "unknown format"
                raise OIIOError(f"{self.path}: cannot read: {msg}")
            spec = buf.spec()
            _check_header(self.path, spec, self.max_pixels)
            self._header = spec
        if self._header is None:
            return self.buf.spec()
        return self._header

    # representations -----------------------------------------------------
    @property
    def buf(self):
        """The image as an ImageBuf (read or converted on first use)."""
        if self._buf is None:
            if self._source is not None:
                self._buf = self._source.to_buf()
                self._source = None
            elif self._depth is not None or (
                self._making is not None and not self._making.is_current()
            ):
                from reshadow.io import to_imagebuf

                # the DepthImage made, or being made, with its stage's camera
                # and lights: converted, not read again
                self._buf = to_imagebuf(self.depth())
            else:
                self._buf = self._read_buf()
        return self._buf

    @property
    def pending(self):
        """The result still to be computed (see `source`), or None."""
        return self._source if self._buf is None else None

    def start_read(self) -> None:
        """Start reading the pixels as an ImageBuf in a background thread.

        OpenImageIO releases the GIL while it reads, so the caller can import
        or compute meanwhile; :attr:`buf` waits for the read and raises its
        error, if any. Nothing happens unless the pixels are still unread.
        """
        if self._buf is not None or self._depth is not None or self.path is None:
            return
        if self._reader is None:
            self.header()  # a bad header fails here, in the caller's thread
            self._reader = _Reader(self.path)

    def _read_buf(self):
        reader = self._reader
        if reader is None:
            self.header()
            reader = _Reader(self.path, background=False)
        self._reader = None
        buf, message = reader.result()
        if buf is None:
            from reshadow.errors import OIIOError

            raise OIIOError(f"{self.path}: cannot read: {message}")
        return buf

    def start_depth(self) -> None:
        """Start making :meth:`depth` in a background thread.

        OpenImageIO releases the GIL while it reads: a command that needs
        several inputs' pixels reads one while it imports and reads another.
        :meth:`depth` waits for it and raises its error, if any, in the
        caller's thread. Nothing happens unless the file is still unread.
        """
        if self._depth is not None or self._making is not None or self.path is None:
            return
        if self._buf is not None or self._reader is not None:
            return  # the pixels are read, or being read, as an ImageBuf
        self.header()  # a bad header fails here, in the caller's thread
        if self.scene is not None:
            self._read_stage()
        self._making = _InThread(self._make_depth, f"read {self.path}")

    def _read_stage(self) -> None:
        """Read the ``--scene`` stage now, in the caller's thread, before the
        reading thread starts: USD's libraries and plug-ins load at a
        stage's first read (dlopens), and one while another thread reads,
        holding the loader's lock and waiting for the GIL that an
        OpenImageIO call of that thread holds while it waits for the same
        lock, waits for ever. :meth:`depth` takes the stage from the cache
        (its time and size from the header, as the image will give them);
        an error is said there, where the stage is needed (a file with its
        own camera and lights needs none)."""
        from reshadow.errors import SceneDescriptionError

        scene, camera, frame = self.scene
        spec = self.header()
        time = frame
        if time is None:
            try:
                time = float(spec.getattribute("Frame"))
            except (TypeError, ValueError):
                time = None
        try:
            _shot(scene, camera, time, spec.full_width, spec.full_height)
        except (ImportError, SceneDescriptionError):
            pass

    def depth(self):
        """The image as a DepthImage, validated by the contract; with the
        camera and lights of its ``--scene`` stage where the file has none."""
        making, self._making = self._making, None
        made = making.result() if making is not None else None
        if self._depth is None:
            image, from_file = made if made is not None else self._make_depth()
            if from_file and self.scene is not None:
                # The stage is read here, in the caller's thread, never in
                # the reading thread: USD's libraries load at its first use
                # (a dlopen), and one in that thread, holding the loader's
                # lock and waiting for the GIL, waits for ever for this
                # thread's OpenImageIO calls, which hold the GIL and wait
                # for that lock
                image = _with_shot(image, *self.scene)
            self._depth = image
        return self._depth

    def _make_depth(self):
        """(the image's own DepthImage, whether it is read from its file);
        kept by :meth:`depth` (it may run in the reading thread)."""
        from reshadow.io import from_imagebuf, read_depth_image, reads_as_imagebuf

        if self.path is None or self._buf is not None:
            image = from_imagebuf(
                self.buf,
                source=self.name,
                zeroisinf=self.zeroisinf,
                max_pixels=self.max_pixels,
            )
            return image, False
        if (
            self._reader is not None
            and self.depth_path is None
            and self.layer is None
            and reads_as_imagebuf(self.path)
        ):
            # the ImageBuf being read in the background (start_read) is
            # the file's DepthImage: converted, not read again
            image = from_imagebuf(
                self.buf,
                source=self.path,
                zeroisinf=self.zeroisinf,
                max_pixels=self.max_pixels,
            )
        else:
            image = read_depth_image(
                self.path,
                zeroisinf=self.zeroisinf,
                depth_path=self.depth_path,
                layer=self.layer,
                max_pixels=self.max_pixels,
            )
        return image, True

    @property
    def is_direct_read(self) -> bool:
        """True while the image is the unmodified content of its file."""
        return self.path is not None

    @property
    def channel_names(self) -> list[str]:
        """Channel names (from the header when not yet read)."""
        if self.primary == "depth" and self._buf is None:
            return ["R", "G", "B", "A", "Z", *self._depth.channels]
        return list(self.header().channelnames)

    @property
    def has_z(self) -> bool:
        """True if the image has a depth channel."""
        return self.primary == "depth" or any(n in Z_NAMES for n in self.channel_names)

    def __repr__(self) -> str:
        return f"Image({self.name!r})"


def _check_header(path: str, spec, max_pixels: int | None) -> None:
    """Refuse a header whose sizes are empty or too large, before any read.

    Both windows count: the data window is what the file stores, the display
    window what a depth image is placed into (reshadow.io), so a 320x240 file
    with a 100000x100000 display window would allocate 10^10 pixels.
    """
    from reshadow import _budget
    from reshadow.errors import DepthImageError

    w, h, c = spec.width, spec.height, spec.nchannels
    if w <= 0 or h <= 0 or c <= 0:
        raise DepthImageError(f"{path}: zero-size image ({w}x{h}, {c} channels)")
    fw, fh = spec.full_width, spec.full_height
    if fw <= 0 or fh <= 0:
        fw, fh = w, h
    limit = MAX_PIXELS_DEFAULT if max_pixels is None else max_pixels
    for window, (x, y) in (("", (w, h)), ("a display window of ", (fw, fh))):
        if x * y > limit:
            raise DepthImageError(
                f"{path}: header claims {window}{x}x{y} = {x * y} pixels, over "
                f"the limit of {limit} (raise it with --maxpixels)"
            )
    # float32 pixels as read, and the colour, depth and other channels of the
    # depth image placed in the display window
    nbytes = 4.0 * (w * h * c + fw * fh * max(c, 5))
    shown = f"{w}x{h}" if (fw, fh) == (w, h) else f"{w}x{h} in {fw}x{fh}"
    _budget.check_memory(nbytes, f"{path}: {shown} pixels of {c} channels")


class _InThread:
    """``fn()`` run in a thread of its own; :meth:`result` waits for it and
    returns its value or raises its exception."""

    def __init__(self, fn, name: str):
        self._fn = fn
        self._value = self._error = None
        self._thread = threading.Thread(target=self._run, name=name)
        self._thread.start()

    def _run(self) -> None:
        try:
            self._value = self._fn()
        except BaseException as exc:  # raised by result(), in the caller's thread
            self._error = exc

    def is_current(self) -> bool:
        """Whether the caller runs in this thread (its result not yet made)."""
        return threading.current_thread() is self._thread

    def result(self):
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._value


class _Reader:
    """One file read into an ImageBuf, in a background thread or at once."""

    def __init__(self, path: str, background: bool = True):
        self.path = path
        self.buf = None
        self.message = None
        self._thread = None
        if background:
            self._thread = threading.Thread(target=self._run, name=f"read {path}")
            self._thread.start()
        else:
            self._run()

    def _run(self) -> None:
        try:
            buf = oiio().ImageBuf(self.path)
            if not buf.read(0, 0, force=True) or buf.has_error:
                self.message = buf.geterror()
            else:
                self.buf = buf
        except Exception as exc:  # reported by result(), in the caller's thread
            self.message = str(exc)

    def result(self):
        """``(buf, None)``, or ``(None, OpenImageIO's message)`` if it failed."""
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        return self.buf, self.message


class Context:
    """The state of one run of the command line (one frame).

    Parameters
    ----------
    command_line : str
        For error messages.
    settings : dict
        Run-wide flags (``-v``, ``--frames`` ...).
    out, err : file, optional
        Standard output and error (``sys.stdout``, ``sys.stderr``).
    frame : int, optional
        The frame number of a sequence.
    """

    # a plain class, like Command: no dataclasses import at start-up
    def __init__(
        self,
        command_line: str,
        settings: dict,
        out=None,
        err=None,
        frame: int | None = None,
    ):
        self.command_line = command_line
        self.settings = settings
        #: The image stack (the top is the last item).
        self.stack: list = []
        self.out = sys.stdout if out is None else out
        self.err = sys.stderr if err is None else err
        self.frame = frame
        #: -d: 'half', 'float' or another OIIO type name; None = as read.
        self.output_format: str | None = None
        #: Thresholds of --diff (oiiotool's defaults).
        self.diff = {
            "fail": 1e-6,
            "failpercent": 0.0,
            "hardfail": math.inf,
            "warn": 1e-6,
            "warnpercent": 0.0,
            "hardwarn": math.inf,
        }
        #: The first image read: its per-channel formats are the default output.
        self.first_input: Image | None = None
        #: The steps after the one running (a command may defer its work to
        #: an output that follows it).
        self.later_steps: list = []
        #: --runstats: the run's RunStats, which times each command; or None.
        self.stats = None
        self.rc = 0

    @property
    def verbose(self) -> bool:
        return bool(self.settings.get("verbose")) and not self.settings.get("quiet")

    def print(self, text: str = "") -> None:
        """Write a line to standard output (not in quiet mode)."""
        if not self.settings.get("quiet"):
            self.out.write(text + "\n")

    def warning(self, command: str, message: str) -> None:
        """``reshadow WARNING: -cmd : message`` on standard error."""
        self.err.write(_printable(f"reshadow WARNING: {command} : {message}\n"))

    def error(self, command: str, message: str) -> None:
        """oiiotool's error format, with the full command line."""
        self.err.write(
            _printable(
                f"reshadow ERROR: {command} : {message}\n"
                f"Full command line was:\n> {self.command_line}\n"
            )
        )


def _printable(text: str) -> str:
    """`text` with the bytes of a name that is not UTF-8 (the surrogates
    ``os.fsdecode`` makes of them) shown as ``\\xff``, so that any stream can
    write it."""
    return text.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")


class Op:
    """One command as invoked: its arguments, modifiers and the run context."""

    __slots__ = ("command", "token", "args", "options", "ctx")

    def __init__(self, command, token: str, args: list, options: Options, ctx):
        self.command = command
        self.token = token
        self.args = args
        self.options = options
        self.ctx = ctx

    @property
    def name(self) -> str:
        """One-dash display name (``-zcomposite``)."""
        return self.command.display

    def warn(self, message: str) -> None:
        """``reshadow WARNING: -cmd : message`` (the run goes on)."""
        self.ctx.warning(self.name, message)


def _with_shot(image, scene: str, camera: str | None, frame: int | None):
    """`image` with the stage's camera and lights where the file has none.

    The file's own attributes describe the image and win where both exist
    (the contract). The stage is evaluated at `frame`, else at the file's
    ``Frame`` attribute (Blender writes the frame it rendered), else at its
    earliest time samples.
    """
    if image.camera is not None and image.lights:
        return image
    from dataclasses import replace

    time = frame if frame is not None else _frame_attribute(image)
    shot = _shot(scene, camera, time, image.width, image.height)
    return replace(
        image,
        camera=image.camera if image.camera is not None else shot.camera,
        lights=list(image.lights) or list(shot.lights),
    )


def _frame_attribute(image) -> float | None:
    """The header's ``Frame`` as a number (Blender writes ``"001"``), or None."""
    for name, _type, value in image.attributes:
        if name == "Frame":
            try:
                return float(value)
            except (TypeError, ValueError):
                return None
    return None


def _shot(scene: str, camera: str | None, time, width: int, height: int):
    """The stage read once for each image size and time (again if the file
    changes)."""
    try:
        stamp = os.stat(scene).st_mtime_ns
    except OSError:
        stamp = None  # read_shot says what is wrong with the path
    key = (scene, stamp, camera, time, width, height)
    with _SHOTS_LOCK:  # each stage read once, whichever thread asks first
        if key not in _SHOTS:
            from reshadow.io import read_shot

            _SHOTS[key] = read_shot(
                scene, camera=camera, time=time, width=width, height=height
            )
        return _SHOTS[key]


#: Stages read by --scene, by (file, its mtime, camera, time, width, height).
_SHOTS: dict = {}
_SHOTS_LOCK = threading.Lock()
