"""ImageBufAlgo-style functions for the project's own operations.

Each function comes in OpenImageIO's two forms::

    R = zcomposite(A, B, filter="auto")        # returns a new ImageBuf
    ok = zcomposite(dst, A, B, filter="auto")  # writes into dst, returns bool

As in ``ImageBufAlgo``, the first form raises nothing for bad *pixels*: it
raises :class:`reshadow.errors.DepthImageError` / ``ValueError`` for inputs that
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
    from reshadow.image import DepthImage
    from reshadow.io import from_imagebuf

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
    from reshadow.errors import OIIOError

    if roi is None or not roi.defined:
        return buf
    out = _oiio().ImageBufAlgo.crop(buf, roi)
    if out.has_error:
        raise OIIOError(f"crop to {roi}: {out.geterror()}")
    return out


def _check_pair(a, b) -> None:
    from reshadow.camera import require_same_view
    from reshadow.errors import DepthImageError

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
    from reshadow.image import DepthImage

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
# zcomposite on plain ImageBufs without numba: the point test's winner,
# copied, and the few pixels where the core differs from it
# (reshadow.composite.zover_fixes)

#: Channels of the images the plain path takes (the contract's plain layout).
_PLAIN = ("R", "G", "B", "A", "Z")


def plain_depth_spec(spec) -> bool:
    """True for a float RGBAZ image (no other channels) at the origin.

    Such images composite on the plain path of :func:`zcomposite_bufs`; others
    (extra channels, half or integer pixels, data windows) take the numpy
    path through :class:`reshadow.image.DepthImage`.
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

    from reshadow.errors import DepthImageError
    from reshadow.io import read as rio
    from reshadow.shadows.lights import LightError, lights_from_json

    attrs = rio._attr_dict(spec)
    head = rio._header_json(attrs)
    camera = rio._camera_from(attrs, head, source, spec.width, spec.height)
    try:
        lights = lights_from_json(
            rio._get(attrs, head, "reshadow:lights"), source=source
        )
    except LightError as exc:
        raise DepthImageError(str(exc)) from None
    h, w = spec.height, spec.width
    return SimpleNamespace(
        name=source, camera=camera, lights=lights, shape=(h, w), width=w, height=h
    )


#: Rows of one strip of :class:`ZcompositeStrips` (a multiple of the
#: candidate search's tile and of the 16-row chunks of zip-compressed EXR).
_STRIP_ROWS = 128


class ZcompositeStrips:
    """The depth composite of two plain float RGBAZ ImageBufs, strip by strip.

    The point test (the nearer layer's pixel) and the depth composite agree
    away from the pixels that :func:`reshadow.composite.zover_fixes` finds (near
    crossings for 'auto', near-ties, NaN depth, partly covered pixels, pixels
    neither layer covers). So each strip of rows is the winning layer's
    pixels, copied (the hidden layer is not read, as in the core), with those
    pixels computed exactly. The pixels equal :func:`zcomposite_images`'s bit
    for bit (the core's default engine), and no numba is imported.

    A strip is read, searched and assembled while its rows are in cache (8
    rows at a time from OpenImageIO), with one tile row of halo above and
    below: the search's tile bounds and the estimate's neighbours are then
    those of the whole image. A writer can take each strip while the next
    one is computed (:func:`reshadow.io.atomic_write_strips`).

    Parameters
    ----------
    a, b : ImageBuf or callable
        Images for which :func:`plain_depth_spec` holds, of the same size and
        view (checked when both carry a camera), or functions returning them
        (images still being read).
    spec_a, spec_b : ImageSpec
        Their headers (checked here, before any pixel is read).
    filter, epsilon, supersample
        As for :func:`reshadow.composite.zcomposite` ('auto' or 'none').
    names : (str, str)
        The inputs' names, for messages.
    rows : int, optional
        Rows per strip (a multiple of 16); by default ``_STRIP_ROWS``.

    Attributes
    ----------
    spec : ImageSpec
        The result's header: A's (as ``zover`` keeps it), with B's lights added.

    Raises
    ------
    ValueError
        Options (here).
    NegativeDepthError
        Negative depth (from :meth:`strips`), counted in a strip and named
        by the core's argument (``a_z``, ``b_z``): ``reshadow.io`` names the
        file and counts its pixels, so callers may fall back to
        :func:`zcomposite_images` for its message.
    DepthImageError, ViewMismatchError
        Different sizes or views (here); depth NaN at every pixel (from
        :meth:`strips`, after the last strip).
    """

    def __init__(self, a, b, spec_a, spec_b, *, filter="auto", epsilon=None,
                 supersample=None, names=("A", "B"), rows=None):  # fmt: skip
        from reshadow.composite.api import _settings
        from reshadow.shadows.lights import lights_to_json

        if filter not in ("auto", "none"):
            raise ValueError(f"`filter` must be 'auto' or 'none', got {filter!r}")
        ha = _header(spec_a, names[0])
        hb = _header(spec_b, names[1])
        _check_pair(ha, hb)
        camera = ha.camera if ha.camera is not None else hb.camera
        self.sampling = camera.sampling if camera is not None else None
        _settings(filter, epsilon, self.sampling, "min", supersample)  # options
        rows = _STRIP_ROWS if rows is None else int(rows)
        if rows < 16 or rows % 16:
            raise ValueError(f"`rows` must be a multiple of 16, got {rows}")
        self._sources = (a, b)
        self.names = names
        self.options = dict(filter=filter, epsilon=epsilon, supersample=supersample)
        self.rows = rows
        self.height, self.width = ha.shape
        spec = _oiio().ImageSpec(spec_a)
        if hb.lights:
            lights = _merged_lights(ha, hb)
            if len(lights) > len(ha.lights):
                spec.attribute("reshadow:lights", lights_to_json(lights))
        self.spec = spec

    def inputs(self):
        """The two ImageBufs (waiting for reads under way)."""
        return tuple(x() if callable(x) else x for x in self._sources)

    def strips(self):
        """Yield ``(y0, y1, pixels)``: rows y0..y1 of the result, top to bottom,
        as float32 arrays of shape (y1 - y0, W, 5) (fresh for each strip)."""
        import numpy as np

        from reshadow.composite import zover_fixes
        from reshadow.composite._sparse import _TILE

        a, b = self.inputs()
        h, w = self.height, self.width
        t = _TILE
        ntiles = -(-h // t)
        per = self.rows // t
        bands = _Bands((a, b), self.names, h, w, t)
        # the planes of one strip and its halo, reused from strip to strip
        most = min(h, (per + 2) * t)
        planes = np.empty((4, most, w), np.float32)
        seen = [False, False]  # a depth that is not NaN, per layer
        for k0 in range(0, ntiles, per):
            k1 = min(k0 + per, ntiles)
            w0, w1 = max(0, k0 - 1), min(ntiles, k1 + 1)  # one tile row of halo
            y0, y1 = k0 * t, min(k1 * t, h)
            wy0, wy1 = w0 * t, min(w1 * t, h)
            n = wy1 - wy0
            aa, za, ab, zb = planes[:, :n]
            opaque = [all(bands.opaque(k, i) for k in range(w0, w1)) for i in (0, 1)]
            for k in range(w0, w1):
                r0, r1 = k * t - wy0, min((k + 1) * t, h) - wy0
                band_za, band_zb, band_aa, band_ab = bands.planes(k)
                za[r0:r1] = band_za
                zb[r0:r1] = band_zb
                if not opaque[0]:  # else alpha is not read: see `layers`
                    aa[r0:r1] = band_aa
                if not opaque[1]:
                    ab[r0:r1] = band_ab
            for i in (0, 1):
                if not seen[i]:
                    z = (za, zb)[i][y0 - wy0 : y1 - wy0]
                    seen[i] = not np.isnan(z).all()
            # an opaque layer's alpha is a constant: the search skips its tests
            one = np.broadcast_to(np.float32(1), (n, w))
            layers = (one if opaque[0] else aa, za, one if opaque[1] else ab, zb)

            def colours(idx, wy0=wy0):
                return bands.colours(idx, wy0)

            idx, rgba, z = zover_fixes(
                *layers, colours, **self.options, sampling=self.sampling,
                rows=(y0 - wy0, y1 - wy0),
            )  # fmt: skip
            out = np.empty((y1 - y0, w, 5), np.float32)
            for k in range(k0, k1):
                r0, r1 = k * t - y0, min((k + 1) * t, h) - y0
                _winner(out[r0:r1], *bands.get(k), *bands.planes(k),
                        bands.opaque(k, 0) and bands.opaque(k, 1))  # fmt: skip
            if idx.size:  # the strip's own pixels: `rows` keeps the search to them
                flat = idx - (y0 - wy0) * w
                out.reshape(-1, 5)[flat, :4] = rgba
                out.reshape(-1, 5)[flat, 4] = z
            bands.drop_below(k1 - 1)
            yield y0, y1, out
        for i in (0, 1):
            if not seen[i]:
                from reshadow.errors import DepthImageError

                raise DepthImageError(f"{self.names[i]}: depth is NaN at every pixel")

    def to_buf(self):
        """The whole result as an ImageBuf (A's metadata, B's lights added)."""
        return strips_to_buf(self.spec, self.strips())


def strips_to_buf(spec, strips):
    """An ImageBuf of header `spec` from ``(y0, y1, pixels)`` strips of all rows."""
    o = _oiio()
    result = o.ImageBuf(spec, False)  # every pixel is written below
    for y0, y1, px in strips:
        roi = o.ROI(0, spec.width, y0, y1, 0, 1, 0, spec.nchannels)
        if not result.set_pixels(roi, px):
            from reshadow.errors import OIIOError

            raise OIIOError(f"writing pixels: {result.geterror()}")
    return result


def _winner(out, pa, pb, za, zb, alpha_a, alpha_b, opaque):
    """The point test's result where it is the core's: the nearer layer's
    pixel (A on ties), plus the farther one's where the nearer covers nothing.

    `out`, `pa`, `pb`: (r, W, 5) result and layers; `za`, `zb`, `alpha_a`,
    `alpha_b`: (r, W) their depths and alphas, as contiguous planes.
    Partly covered pixels, ties and NaN are the search's; here every alpha is
    <= 0 (uncovered) or >= 1 (opaque, the hidden layer not read).
    """
    import numpy as np

    with np.errstate(invalid="ignore"):
        b_front = ~(za <= zb)
    _select(out, pa, pb, b_front)
    if opaque:
        return
    with np.errstate(invalid="ignore"):
        a_bare = ~(alpha_a > 0)
        b_bare = ~(alpha_b > 0)
    # a nearer layer that covers nothing lets the farther one through whole:
    # colour A + B (one rounding, as the core's), depth the covering layer's
    for bare, front_z, back, back_bare, back_z in (
        (a_bare & ~b_front, za, pb, b_bare, zb),
        (b_bare & b_front, zb, pa, a_bare, za),
    ):
        if not bare.any():
            continue
        with np.errstate(invalid="ignore", over="ignore"):  # as the kernel
            _add(out, back, bare)  # whole pixels: the depth is set below
        np.copyto(out[..., 4], front_z, where=bare)
        np.copyto(out[..., 4], back_z, where=bare & ~back_bare)


#: Most runs of pixels in a band copied (added) run by run; past it a masked
#: operation is faster (a mask that changes at every few pixels).
_MAX_RUNS = 256


def _runs(mask):
    """(start, stop) of the runs of True in `mask` (row-major), or None when
    there are more than ``_MAX_RUNS``."""
    import numpy as np

    flat = mask.reshape(-1)
    edges = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    if edges.size > 2 * _MAX_RUNS:
        return None
    bounds = [0, *edges.tolist(), flat.size]
    first = 0 if flat[0] else 1
    return list(zip(bounds[first:-1:2], bounds[first + 1 :: 2], strict=True))


def _select(out, pa, pb, take_b):
    """``out = where(take_b, pb, pa)`` over whole pixels: (r, W, C) arrays,
    (r, W) mask. Runs of pixels in row-major order are copied as slices:
    several times faster than a masked copy, whose mask broadcasts over C."""
    import numpy as np

    np.copyto(out, pb if take_b.all() else pa)
    if not take_b.any() or take_b.all():
        return
    runs = _runs(take_b)
    if runs is None:
        np.copyto(out, pb, where=take_b[..., None])
        return
    n = out.shape[-1]
    o, b = out.reshape(-1, n), pb.reshape(-1, n)
    for i, j in runs:
        o[i:j] = b[i:j]


def _add(out, other, mask):
    """``out[mask] += other[mask]`` over whole pixels, run by run (as
    :func:`_select`)."""
    import numpy as np

    n = out.shape[-1]
    o, b = out.reshape(-1, n), other.reshape(-1, n)
    runs = _runs(mask)
    if runs is None:
        idx = np.flatnonzero(mask)
        o[idx] += b[idx]
        return
    for i, j in runs:
        o[i:j] += b[i:j]


class _Bands:
    """Tile rows (8 rows of whole pixels) of two ImageBufs, read once each,
    with their depth and alpha as contiguous planes."""

    def __init__(self, bufs, names, h, w, t):
        self.bufs, self.names, self.h, self.w, self.t = bufs, names, h, w, t
        self._rows = {}

    def _fetch(self, k):
        import numpy as np

        o = _oiio()
        y0, y1 = k * self.t, min((k + 1) * self.t, self.h)
        roi = o.ROI(0, self.w, y0, y1, 0, 1, 0, 5)
        pixels, planes, opaque = [], [], []
        for buf, name in zip(self.bufs, self.names, strict=True):
            # all five channels: OIIO copies whole pixels as one block per
            # row, twice as fast as picking out two channels
            p = buf.get_pixels(o.FLOAT, roi)
            if p is None or buf.has_error:
                from reshadow.errors import OIIOError

                raise OIIOError(f"{name}: could not read pixels: {buf.geterror()}")
            p = p.reshape(y1 - y0, self.w, 5)
            # contiguous copies: reductions over them run several times faster
            # than over a channel of interleaved pixels
            z, alpha = np.ascontiguousarray(p[..., 4]), np.ascontiguousarray(p[..., 3])
            pixels.append(p)
            planes += [z, alpha]
            opaque.append(bool(alpha.min() == 1 == alpha.max()))  # NaN fails both
        # (pa, pb), (za, zb, alpha_a, alpha_b), (opaque_a, opaque_b)
        return pixels, [planes[0], planes[2], planes[1], planes[3]], opaque

    def get(self, k):
        """Tile row k of both images: two (rows, W, 5) float32 arrays."""
        got = self._rows.get(k)
        if got is None:
            got = self._rows[k] = self._fetch(k)
        return got[0]

    def planes(self, k):
        """Depth and alpha of tile row k: ``(za, zb, alpha_a, alpha_b)``."""
        self.get(k)
        return self._rows[k][1]

    def opaque(self, k, i):
        """True if every alpha of tile row k of image i is exactly 1."""
        self.get(k)
        return self._rows[k][2][i]

    def drop_below(self, k):
        for key in [key for key in self._rows if key < k]:
            del self._rows[key]

    def colours(self, idx, wy0):
        """RGBA of both images at sorted flat indices `idx` of rows from ``wy0``."""
        import numpy as np

        r, c = np.divmod(idx, self.w)
        r = r + wy0
        k = r // self.t
        out = np.empty((2, idx.size, 4), np.float32)
        # `idx` is sorted: each tile row's pixels are one run (np.unique would
        # import numpy.ma, ~10 ms of a command's start-up)
        starts = np.flatnonzero(np.diff(k)) + 1
        bounds = [0, *starts.tolist(), idx.size]
        for i0, i1 in zip(bounds[:-1], bounds[1:], strict=True):
            kk = int(k[i0])
            rr, cc = r[i0:i1] - kk * self.t, c[i0:i1]
            for i, band in enumerate(self.get(kk)):
                out[i, i0:i1] = band[rr, cc, :4]
        return out[0], out[1]


def load_zcomposite() -> None:
    """Import what :class:`ZcompositeStrips` needs (numpy, the core), ahead of time.

    For callers that can overlap it with something else (reading the inputs).
    """
    import reshadow.composite.api  # noqa: F401
    import reshadow.io.read  # noqa: F401
    import reshadow.shadows.lights  # noqa: F401


def zcomposite_bufs(
    a,
    b,
    *,
    filter: str = "auto",
    epsilon: float | None = None,
    supersample: int | None = None,
    names: tuple[str, str] = ("A", "B"),
):
    """Depth composite of two plain float RGBAZ ImageBufs, without numba.

    :class:`ZcompositeStrips` computed whole: the result equals
    :func:`zcomposite_images` on the same images bit for bit (the core's
    default engine).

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

    Returns
    -------
    ImageBuf
        A's metadata (as ``zover`` keeps it), with B's lights added.

    Raises
    ------
    ValueError
        Options.
    NegativeDepthError
        Negative depth, as :class:`ZcompositeStrips` raises it (callers may
        fall back to :func:`zcomposite_images` for the file's message).
    DepthImageError, ViewMismatchError
        Depth NaN at every pixel; different sizes or views.
    """
    strips = ZcompositeStrips(
        a, b, a.spec(), b.spec(), filter=filter, epsilon=epsilon,
        supersample=supersample, names=names,
    )  # fmt: skip
    return strips.to_buf()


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
    Plain float RGBAZ images take :func:`zcomposite_bufs` (the point test's
    winner and a few pixels computed exactly, strip by strip), others the
    numpy core; the pixels are the same.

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

    def run(**kw):
        from reshadow.errors import NegativeDepthError

        try:
            return zcomposite_bufs(A, B, filter=filter, names=names, **kw)
        except NegativeDepthError:
            return None  # reshadow.io names the file: let it say so

    def call(**kw):
        result = run(**kw)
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
    from reshadow.image import DepthImage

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
            from reshadow.errors import OIIOError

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
