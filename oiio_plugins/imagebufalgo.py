"""ImageBufAlgo-style functions for the project's own operations.

Each function comes in OpenImageIO's two forms::

    R = zcomposite(A, B, filter="auto")        # returns a new ImageBuf
    ok = zcomposite(dst, A, B, filter="auto")  # writes into dst, returns bool

As in ``ImageBufAlgo``, the first form raises nothing for bad *pixels*: it
raises :class:`reshadow.io.DepthImageError` / ``ValueError`` for inputs that
are not depth images by the contract (missing Z, negative depth, different
views ...). The second form returns False instead and leaves the message for
:func:`geterror` (OpenImageIO's Python binding has no way to set an
ImageBuf's own error message).

The pixels are computed by the numpy core (:mod:`reshadow.composite`) on the
images converted by :mod:`reshadow.io`; the result keeps the first input's
metadata (its camera, header attributes and lights; the second input's lights
are carried into the first one's world space and added). ``roi`` restricts
the result's data window (the whole image is computed); ``nthreads`` is
accepted for signature compatibility and ignored (the core picks its own).
"""

from __future__ import annotations

import threading

__all__ = [
    "geterror",
    "porter_duff",
    "porter_duff_images",
    "position",
    "position_channels",
    "zcomposite",
    "zcomposite_images",
    "zmerge",
]

_state = threading.local()


def geterror(clear: bool = True) -> str:
    """The error of the last failed ``dst`` form call in this thread ('' if none)."""
    msg = getattr(_state, "error", "")
    if clear:
        _state.error = ""
    return msg


def _oiio():
    import OpenImageIO

    return OpenImageIO


def _name(buf, default: str) -> str:
    name = getattr(buf, "name", "") or ""
    return str(name) or default


def _as_depth(buf_or_image, default: str, zeroisinf: bool = False):
    """A DepthImage from an ImageBuf (validated) or a DepthImage as it is."""
    from reshadow.io import DepthImage, from_imagebuf

    if isinstance(buf_or_image, DepthImage):
        return buf_or_image
    return from_imagebuf(
        buf_or_image, source=_name(buf_or_image, default), zeroisinf=zeroisinf
    )


def _dispatch(args, nin: int, compute, roi):
    """Run `compute(*inputs)` in OIIO's return form or its ``dst`` form."""
    if len(args) == nin:
        return _finish(compute(*args), roi)
    if len(args) != nin + 1:
        raise TypeError(
            f"expected {nin} input images (or dst and {nin}), got {len(args)}"
        )
    dst, *inputs = args
    try:
        result = _finish(compute(*inputs), roi)
    except (ValueError, RuntimeError) as exc:
        _state.error = str(exc)
        return False
    dst.swap(result)
    return True


def _finish(buf, roi):
    from reshadow.io import OIIOError

    if roi is None or not roi.defined:
        return buf
    out = _oiio().ImageBufAlgo.crop(buf, roi)
    if out.has_error:
        raise OIIOError(f"crop to {roi}: {out.geterror()}")
    return out


def _check_pair(a, b) -> None:
    from reshadow.camera import require_same_view
    from reshadow.io import DepthImageError

    if a.shape != b.shape:
        raise DepthImageError(
            f"{a.name} is {a.width}x{a.height} but {b.name} is {b.width}x{b.height}"
        )
    if a.camera is not None and b.camera is not None:
        require_same_view(a.camera, b.camera, names=(a.name, b.name))


def _merged_lights(a, b) -> list:
    """A's lights, then B's carried into A's world (through the shared camera)."""
    import numpy as np

    lights = list(a.lights)
    if not b.lights:
        return lights
    if a.camera is not None and b.camera is not None:
        # world_B -> camera (B's worldToCamera) -> world_A (A's inverse)
        m = b.camera.world_to_camera @ np.linalg.inv(a.camera.world_to_camera)
        extra = [light.transformed(m) for light in b.lights]
    else:
        extra = list(b.lights)
    for light in extra:
        if not any(_same_light(light, known) for known in lights):
            lights.append(light)
    return lights


def _same_light(p, q) -> bool:
    import numpy as np

    dp, dq = p.to_dict(), q.to_dict()
    if dp.keys() != dq.keys():
        return False
    for key, value in dp.items():
        other = dq[key]
        if isinstance(value, list | float | int) and not isinstance(value, bool):
            if not np.allclose(value, other, rtol=1e-6, atol=1e-9):
                return False
        elif value != other:
            return False
    return True


def _merged_channels(a, b, a_front) -> dict:
    """Extra channels of the nearer image at each pixel (0 where it lacks one)."""
    import numpy as np

    out = {}
    for name in list(a.channels) + [n for n in b.channels if n not in a.channels]:
        va = a.channels.get(name)
        vb = b.channels.get(name)
        va = np.zeros(a.shape, np.float32) if va is None else va
        vb = np.zeros(b.shape, np.float32) if vb is None else vb
        out[name] = np.where(a_front, va, vb).astype(np.float32)
    return out


def zcomposite_images(
    a,
    b,
    *,
    filter: str = "auto",
    epsilon: float | None = None,
    zeroisinf: bool = False,
    supersample: int | None = None,
):
    """Depth-composite two DepthImages: A where it is nearer, antialiased.

    Parameters
    ----------
    a, b : DepthImage
        The same view (checked when both carry a camera) and size.
    filter : {'auto', 'none', 'corner', 'center'}
        See :func:`reshadow.composite.zcomposite`; 'none' is oiiotool's
        ``--zover``.
    epsilon : float, optional
        Tie tolerance (None: the core's default).
    zeroisinf : bool
        Depth 0 means no depth in the inputs (the result writes +inf).
    supersample : int, optional
        The n of the n x n sub-sample grid the inputs' minimum depths were
        taken over (see :func:`reshadow.composite.zcomposite`).

    Returns
    -------
    DepthImage
        A's camera, attributes and source; the union of the lights. Extra
        channels (``shadow``, ``id`` ...) are those of the nearer input at
        each pixel (the point test), 0 where that input lacks the channel.
    """
    from reshadow.composite import zcomposite as _core
    from reshadow.io import DepthImage

    _check_pair(a, b)
    camera = a.camera if a.camera is not None else b.camera
    za, zb = a.z, b.z
    if zeroisinf:
        import numpy as np

        za = np.where(za == 0, np.inf, za).astype(np.float32)
        zb = np.where(zb == 0, np.inf, zb).astype(np.float32)
    rgba, z = _core(
        a.rgba,
        za,
        b.rgba,
        zb,
        filter=filter,
        epsilon=epsilon,
        sampling=camera.sampling if camera is not None else None,
        supersample=supersample,
    )
    channels = {}
    if a.channels or b.channels:
        channels = _merged_channels(a, b, ~(zb < za))  # A wins ties, as the core
    return DepthImage(
        rgba,
        z,
        camera,
        _merged_lights(a, b),
        channels,
        list(a.attributes),
        a.source,
    )


# ---------------------------------------------------------------------------
# zcomposite on ImageBufs without leaving OpenImageIO: zover in C++, then the
# few pixels where it differs from the core (reshadow.composite.zover_fixes)

#: Channels of the images the C++ path takes (the contract's plain layout).
_PLAIN = ("R", "G", "B", "A", "Z")
#: Tile edge of the rectangles the fixed pixels are read and written in.
_RECT = 8


def plain_depth_spec(spec) -> bool:
    """True for a float RGBAZ image (no other channels) at the origin.

    Such images composite on the C++ path of :func:`zcomposite_bufs`; others
    (extra channels, half or integer pixels, data windows) take the numpy
    path through :class:`reshadow.io.DepthImage`.
    """
    o = _oiio()
    fmts = list(spec.channelformats) or [spec.format] * spec.nchannels
    full = (spec.full_x, spec.full_y, spec.full_width, spec.full_height)
    return (
        tuple(spec.channelnames) == _PLAIN
        and all(f.basetype == o.FLOAT for f in fmts)
        and (spec.x, spec.y, spec.z, spec.depth) == (0, 0, 0, 1)
        and full in ((0, 0, 0, 0), (0, 0, spec.width, spec.height))
        and not spec.deep
    )


def _header(spec, source: str):
    """Camera and lights of a depth image's header, as reshadow.io reads them."""
    from types import SimpleNamespace

    from reshadow import io as rio
    from reshadow.lights import LightError, lights_from_json

    attrs = rio._attr_dict(spec)
    head = rio._header_json(attrs)
    camera = rio._camera_from(attrs, head, source, spec.width, spec.height)
    try:
        lights = lights_from_json(
            rio._get(attrs, head, "reshadow:lights"), source=source
        )
    except LightError as exc:
        raise rio.DepthImageError(str(exc)) from None
    h, w = spec.height, spec.width
    return SimpleNamespace(
        name=source, camera=camera, lights=lights, shape=(h, w), width=w, height=h
    )


def _rect_runs(idx, w, h):
    """Rectangles (y0, y1, x0, x1) of runs of 8-pixel tiles holding `idx`,
    and for each pixel of `idx` its rectangle's number."""
    import numpy as np

    t = _RECT
    ntx = -(-w // t)
    r, c = np.divmod(idx, w)
    key = (r // t) * ntx + c // t
    tiles, which = np.unique(key, return_inverse=True)
    tb, tt = np.divmod(tiles, ntx)
    # a new run where the band changes or a tile is skipped
    start = np.r_[True, (np.diff(tb) != 0) | (np.diff(tt) != 1)]
    run_of_tile = np.cumsum(start) - 1
    first = np.flatnonzero(start)
    last = np.r_[first[1:], tiles.size] - 1
    y0 = tb[first] * t
    rects = np.stack(
        [y0, np.minimum(y0 + t, h), tt[first] * t, np.minimum((tt[last] + 1) * t, w)],
        axis=1,
    )
    return rects, run_of_tile[which], r, c


#: Below this many pixels OIIO copies pixels on the calling thread, without
#: its thread pool (``parallel_image``'s default ``minitems``).
_OIIO_SERIAL_PIXELS = 16384


def _alpha_depth(buf, name, alpha, z):
    """Read the depth plane of a plain RGBAZ `buf` into `z`, its alpha into `alpha`.

    Returns True, with `alpha` left unwritten (its pages never touched), when
    every alpha is exactly 1: the common opaque layer.

    In bands of rows small enough for OIIO to copy them on this thread: in
    its thread pool they would queue behind a concurrent ``zover``. Each
    band's array is reused memory (one for the whole image would be fresh,
    each page of it faulted in on first touch) and stays in cache.
    """
    import numpy as np

    o = _oiio()
    h, w = z.shape
    rows = max(1, (_OIIO_SERIAL_PIXELS - 1) // w)
    band = np.empty((rows, w), np.float32)
    opaque = True
    for y0 in range(0, h, rows):
        y1 = min(y0 + rows, h)
        # all five channels: OIIO copies whole pixels as one block per row,
        # twice as fast as picking out two channels
        p = buf.get_pixels(o.FLOAT, o.ROI(0, w, y0, y1, 0, 1, 0, 5))
        if p is None or buf.has_error:
            from reshadow.io import OIIOError

            raise OIIOError(f"{name}: could not read pixels: {buf.geterror()}")
        p = p.reshape(y1 - y0, w, 5)
        z[y0:y1] = p[..., 4]
        if opaque:
            a = band[: y1 - y0]
            np.copyto(a, p[..., 3])
            if a.min() == 1 == a.max():  # NaN fails both
                continue
            opaque = False
            alpha[:y0] = 1  # every alpha above was exactly 1
        alpha[y0:y1] = p[..., 3]
    return opaque


def _gather(buf, rects, rect_of, r, c, nch):
    """Pixels (r, c) of `buf` (n, nch), read one rectangle at a time."""
    import numpy as np

    o = _oiio()
    out = np.empty((r.size, nch), np.float32)
    order = np.argsort(rect_of, kind="stable")
    bounds = np.searchsorted(rect_of[order], np.arange(len(rects) + 1))
    for k, (y0, y1, x0, x1) in enumerate(rects.tolist()):
        sel = order[bounds[k] : bounds[k + 1]]
        px = buf.get_pixels(o.FLOAT, o.ROI(x0, x1, y0, y1, 0, 1, 0, nch))
        out[sel] = px.reshape(y1 - y0, x1 - x0, nch)[r[sel] - y0, c[sel] - x0]
    return out


def _scatter(buf, rects, rect_of, r, c, values):
    """Write `values` (n, nch) at pixels (r, c) of `buf`, by rectangles."""
    import numpy as np

    o = _oiio()
    nch = values.shape[1]
    order = np.argsort(rect_of, kind="stable")
    bounds = np.searchsorted(rect_of[order], np.arange(len(rects) + 1))
    for k, (y0, y1, x0, x1) in enumerate(rects.tolist()):
        sel = order[bounds[k] : bounds[k + 1]]
        roi = o.ROI(x0, x1, y0, y1, 0, 1, 0, nch)
        px = buf.get_pixels(o.FLOAT, roi).reshape(y1 - y0, x1 - x0, nch)
        px[r[sel] - y0, c[sel] - x0] = values[sel]
        if not buf.set_pixels(roi, px):
            from reshadow.io import OIIOError

            raise OIIOError(f"writing pixels: {buf.geterror()}")


#: Row bands of :class:`ZoverJob` (each one call of ``zover``).
_ZOVER_BANDS = 16


class ZoverJob:
    """``ImageBufAlgo.zover(A, B)`` in a thread of its own (OIIO releases the GIL).

    Row band by row band: on one thread while the caller computes on the
    other cores (the pixels to fix), on OIIO's whole pool once the caller
    waits for it. The result is ``zover(A, B)``'s: the same pixels, A's
    metadata.

    Parameters
    ----------
    a, b : ImageBuf or callable
        The inputs, or functions returning them (None: not read), called in
        the job's thread (to wait for reads under way).
    """

    def __init__(self, a, b):
        self._sources = (a, b)
        self._alone = threading.Event()
        self.inputs = None
        self.buf = None
        self._thread = threading.Thread(target=self._run, name="zover")
        self._thread.start()

    def _run(self) -> None:
        o = _oiio()
        bufs = tuple(x() if callable(x) else x for x in self._sources)
        if None in bufs:  # a failed read is reported by its reader
            return
        a, b = bufs
        self.inputs = bufs
        spec = a.spec()
        w, h = spec.width, spec.height
        # every pixel is written below: no zeroing pass
        dst = o.ImageBuf(spec, False)
        for k in range(_ZOVER_BANDS):
            y0, y1 = h * k // _ZOVER_BANDS, h * (k + 1) // _ZOVER_BANDS
            if y0 == y1:
                continue
            roi = o.ROI(
                spec.x, spec.x + w, spec.y + y0, spec.y + y1, 0, 1, 0, spec.nchannels
            )
            n = 0 if self._alone.is_set() else 1
            if not o.ImageBufAlgo.zover(dst, a, b, roi=roi, nthreads=n):
                return  # result() gives None: the caller's own zover says why
        self.buf = dst

    def result(self, a, b):
        """Wait for the composite; None if it failed or is not of `a` and `b`."""
        self._alone.set()
        self._thread.join()
        inputs = self.inputs
        if inputs is None or inputs[0] is not a or inputs[1] is not b:
            return None
        return self.buf


def load_zcomposite() -> None:
    """Import what :func:`zcomposite_bufs` needs (numpy, the core), ahead of time.

    For callers that can overlap it with something else (reading the inputs).
    """
    import reshadow.composite  # noqa: F401
    import reshadow.io  # noqa: F401
    import reshadow.lights  # noqa: F401


def zcomposite_bufs(
    a,
    b,
    *,
    filter: str = "auto",
    epsilon: float | None = None,
    supersample: int | None = None,
    names: tuple[str, str] = ("A", "B"),
    zover=None,
):
    """Depth composite of two plain float RGBAZ ImageBufs, mostly in C++.

    ``ImageBufAlgo.zover`` composites every pixel by the point test; the
    pixels where :func:`reshadow.composite.zcomposite` differs (crossings for
    'auto', near-ties, NaN depth, partly covered pixels, pixels neither layer
    covers) are found from the alpha and depth planes alone
    (:func:`reshadow.composite.zover_fixes`) and rewritten. The result equals
    :func:`zcomposite_images` on the same images bit for bit (the core's
    default engine), and it never imports numba.

    Parameters
    ----------
    a, b : ImageBuf
        Images for which :func:`plain_depth_spec` holds, of the same size and
        view (checked when both carry a camera).
    filter : {'auto', 'none'}
    epsilon : float, optional
    supersample : int, optional
        As for :func:`reshadow.composite.zcomposite`.
    names : (str, str)
        The inputs' names, for messages.
    zover : ZoverJob, optional
        ``zover`` of `a` and `b` already under way (started as soon as
        they were read); by default it starts here.

    Returns
    -------
    ImageBuf
        A's metadata (as ``zover`` copies it), with B's lights added.

    Raises
    ------
    ValueError
        Negative depth (``reshadow.io`` names the file instead: callers may
        fall back to :func:`zcomposite_images` for its message), options.
    DepthImageError, ViewMismatchError
        Depth NaN at every pixel; different sizes or views.
    """
    import numpy as np

    from reshadow.composite import zover_fixes
    from reshadow.lights import lights_to_json

    o = _oiio()
    ha = _header(a.spec(), names[0])
    hb = _header(b.spec(), names[1])
    _check_pair(ha, hb)
    camera = ha.camera if ha.camera is not None else hb.camera
    h, w = ha.shape
    # the depth planes' pages are faulted in at once (page faults of two
    # threads of a process contend); an alpha plane is touched only for a
    # layer not opaque everywhere
    planes = np.empty((2, 2, h, w), np.float32)
    planes[:, 1].fill(0)
    # zover in C++ (it releases the GIL) while numpy finds the pixels to fix
    if zover is None:
        zover = ZoverJob(a, b)
    state = {}

    def colours(idx):
        state["rects"] = rects = _rect_runs(idx, w, h)
        return _gather(a, *rects, 4), _gather(b, *rects, 4)

    try:
        layers = []
        for buf, name, (alpha, z) in zip((a, b), names, planes, strict=True):
            # alpha and depth only (the colour is read at the fixed pixels), as
            # contiguous planes, the layout the candidate search reduces fastest
            if _alpha_depth(buf, name, alpha, z):
                alpha = np.broadcast_to(np.float32(1), (h, w))  # no memory
            if np.isnan(z[0, 0]) and np.isnan(z).all():
                from reshadow.io import DepthImageError

                raise DepthImageError(f"{name}: depth is NaN at every pixel")
            layers += [alpha, z]
        idx, rgba, z = zover_fixes(
            *layers, colours,
            filter=filter, epsilon=epsilon, supersample=supersample,
            sampling=camera.sampling if camera is not None else None,
        )  # fmt: skip
    finally:
        result = zover.result(a, b)
    if result is None:  # not these inputs', or it failed: OIIO says why
        result = o.ImageBufAlgo.zover(a, b)
    if result.has_error:
        from reshadow.io import OIIOError

        raise OIIOError(f"zover of {names[0]}, {names[1]}: {result.geterror()}")
    if idx.size:
        _scatter(result, *state["rects"], np.concatenate([rgba, z[:, None]], 1))
    if hb.lights:
        lights = _merged_lights(ha, hb)
        if len(lights) > len(ha.lights):
            result.specmod().attribute("reshadow:lights", lights_to_json(lights))
    return result


def zcomposite(
    *args,
    filter: str = "auto",
    epsilon: float | None = None,
    zeroisinf: bool = False,
    supersample: int | None = None,
    roi=None,
    nthreads: int = 0,
):
    """Antialiased depth composite of two ImageBufs (RGBA + Z, by the contract).

    ``zcomposite(A, B, ...) -> ImageBuf`` or ``zcomposite(dst, A, B, ...) -> bool``.
    See :func:`zcomposite_images` for the parameters; `roi` crops the result.
    Plain float RGBAZ images take :func:`zcomposite_bufs` (OIIO's ``zover``
    in C++ and a few fixed pixels), others the numpy core; the pixels are the
    same.

    Raises
    ------
    DepthImageError
        (return form) An input is not a depth image, or the views differ.
    """

    def compute(A, B):
        from reshadow.io import to_imagebuf

        fast = _fast_pair(A, B, filter, zeroisinf)
        if fast is not None:
            return fast(epsilon=epsilon, supersample=supersample)
        a = _as_depth(A, "A", zeroisinf)
        b = _as_depth(B, "B", zeroisinf)
        return to_imagebuf(
            zcomposite_images(
                a, b, filter=filter, epsilon=epsilon, supersample=supersample
            )
        )

    return _dispatch(args, 2, compute, roi)


def _fast_pair(A, B, filter, zeroisinf, names=("A", "B")):
    """A call of :func:`zcomposite_bufs` for A and B, or None where it does not
    apply (then the DepthImage path runs, and gives its own messages)."""
    o = _oiio()
    if zeroisinf or filter not in ("auto", "none"):
        return None
    for buf in (A, B):
        if not isinstance(buf, o.ImageBuf) or not plain_depth_spec(buf.spec()):
            return None
    names = (_name(A, names[0]), _name(B, names[1]))

    def run(zover=None, **kw):
        from reshadow.io import DepthImageError

        try:
            return zcomposite_bufs(A, B, filter=filter, names=names, zover=zover, **kw)
        except DepthImageError:
            raise
        except ValueError as exc:
            if "negative depth" not in str(exc):
                raise
            return None  # reshadow.io names the file: let it say so

    def call(zover=None, **kw):
        result = run(zover, **kw)
        if result is None:
            from reshadow.io import from_imagebuf, to_imagebuf

            a = from_imagebuf(A, source=names[0])
            b = from_imagebuf(B, source=names[1])
            return to_imagebuf(zcomposite_images(a, b, filter=filter, **kw))
        return result

    return call


def porter_duff_images(a, b, op: str = "over"):
    """A Porter–Duff composite of two DepthImages (colour and depth).

    Colour is :func:`reshadow.composite.porter_duff`. Depth is the nearer
    depth of the inputs that contribute to each pixel (input X contributes
    where its factor times its alpha is positive), +inf where none does.
    Extra channels are those of the nearer contributing input.
    """
    import numpy as np

    from reshadow.composite import PORTER_DUFF, PORTER_DUFF_ALIASES
    from reshadow.composite import porter_duff as _core
    from reshadow.io import DepthImage

    _check_pair(a, b)
    rgba = _core(op, a.rgba, b.rgba)
    (pa, qa), (pb, qb) = PORTER_DUFF[PORTER_DUFF_ALIASES.get(op, op)]
    alpha_a = np.clip(a.rgba[..., 3], 0, 1)
    alpha_b = np.clip(b.rgba[..., 3], 0, 1)
    # Who contributes: F_A * alpha_A > 0 (and likewise for B), per pixel
    za = np.where((pa + qa * alpha_b) * alpha_a > 0, a.z, np.inf)
    zb = np.where((pb + qb * alpha_a) * alpha_b > 0, b.z, np.inf)
    z = np.minimum(za, zb).astype(np.float32)
    channels = {}
    if a.channels or b.channels:
        channels = _merged_channels(a, b, ~(zb < za))
    camera = a.camera if a.camera is not None else b.camera
    return DepthImage(
        rgba, z, camera, _merged_lights(a, b), channels, list(a.attributes), a.source
    )


def porter_duff(*args, op: str = "over", roi=None, nthreads: int = 0):
    """Porter–Duff composite of two ImageBufs (RGBA + Z).

    ``porter_duff(A, B, op="in") -> ImageBuf`` or ``porter_duff(dst, A, B, op=...)
    -> bool``. `op` is one of :data:`reshadow.composite.PORTER_DUFF_OPS` or an
    alias; see :func:`porter_duff_images` for the depth of the result.
    """

    def compute(A, B):
        from reshadow.io import to_imagebuf

        return to_imagebuf(
            porter_duff_images(_as_depth(A, "A"), _as_depth(B, "B"), op=op)
        )

    return _dispatch(args, 2, compute, roi)


def position_channels(a):
    """World-space position of every pixel of a DepthImage, (H, W, 3) float32.

    NaN where the pixel has no depth. Needs the camera (worldToCamera and
    worldToNDC); raises DepthImageError naming the file otherwise.
    """
    import numpy as np

    camera = a.require_camera("a position pass")
    points = camera.points(a.z)  # camera space, NaN where no depth
    world = camera.to_world(points)
    world[~np.isfinite(a.z)] = np.nan
    return np.asarray(world, np.float32)


def position(*args, roi=None, nthreads: int = 0):
    """World-space position pass ``P.X, P.Y, P.Z`` of a depth ImageBuf.

    ``position(A) -> ImageBuf`` or ``position(dst, A) -> bool``. Channels are
    named as Nuke and Blender name a position pass; NaN where A has no depth.
    The result carries A's metadata.
    """

    def compute(A):
        import numpy as np

        o = _oiio()
        p = position_channels(_as_depth(A, "A"))
        spec = o.ImageSpec(p.shape[1], p.shape[0], 3, o.FLOAT)
        spec.channelnames = ("P.X", "P.Y", "P.Z")
        out = o.ImageBuf(spec)
        if isinstance(A, o.ImageBuf):
            out.copy_metadata(A)
        else:
            from reshadow.io import to_imagebuf

            out.copy_metadata(to_imagebuf(A))
        out.set_pixels(o.ROI(), np.ascontiguousarray(p))
        if out.has_error:
            from reshadow.io import OIIOError

            raise OIIOError(f"position pass: {out.geterror()}")
        return out

    return _dispatch(args, 1, compute, roi)


def zmerge(*args, zeroisinf: bool = False, roi=None, nthreads: int = 0):
    """Attach a depth-only image (one channel) to an RGBA image.

    ``zmerge(rgba, depth) -> ImageBuf`` (RGBA + Z by the contract, the RGBA
    image's metadata) or ``zmerge(dst, rgba, depth) -> bool``.
    """

    def compute(A, D):
        from reshadow.io import from_imagebuf, to_imagebuf

        img = from_imagebuf(A, source=_name(A, "A"), depth_buf=D, zeroisinf=zeroisinf)
        return to_imagebuf(img)

    return _dispatch(args, 2, compute, roi)
