"""Deep images read as the contract's flat ones (:func:`flatten_deep`)."""

from __future__ import annotations

import numpy as np

from ..errors import DepthImageError, OIIOError
from ._common import Z_NAMES, _check, _oiio

__all__ = ["flatten_deep"]


def flatten_deep(buf, source: str):
    """A deep image as the contract's flat one.

    Colour and the other channels are composited front to back (``over``,
    premultiplied, by the samples' ``A``); ``Z`` is the nearest sample's
    depth; ``Zback``, where the file has it, is the back of the surface
    entered there: the nearest sample and every sample that starts before its
    back (overlapping or touching samples are one volume). Pixels without
    samples have no depth (+inf) and no colour.

    OpenImageIO's ``flatten`` gives the pixels of zero or one sample; the
    pixels of several are composited here, in depth order (``flatten`` takes
    the samples in the order stored, and averages their depths).

    Raises
    ------
    DepthImageError
        If the deep image has no ``Z`` channel.
    OIIOError
        If OpenImageIO fails to read or flatten the samples.
    """
    oiio = _oiio()
    spec = buf.spec()
    names = list(spec.channelnames)
    zs = [i for i, n in enumerate(names) if n in Z_NAMES]
    if len(zs) != 1:
        raise DepthImageError(
            f"{source}: deep image with {'no' if not zs else 'more than one'} depth "
            f"channel (looked for {', '.join(Z_NAMES)}; channels: {', '.join(names)})"
        )
    zc = zs[0]
    zb = names.index("Zback") if "Zback" in names else None
    ac = names.index("A") if "A" in names else None
    deep = buf.deepdata()
    _check(buf, source)
    w, h, nc = spec.width, spec.height, spec.nchannels
    flat = oiio.ImageBufAlgo.flatten(buf)
    _check(flat, f"{source}: flattening the deep samples")
    pixels = np.array(flat.get_pixels(oiio.FLOAT), np.float32).reshape(w * h, nc)
    _check(flat, source)
    counts = np.array([deep.samples(p) for p in range(w * h)])
    pixels[counts == 0] = 0.0
    pixels[counts == 0, zc] = np.inf
    if zb is not None:
        pixels[counts == 0, zb] = np.inf
    multi = np.flatnonzero(counts > 1)
    if multi.size:
        pixels[multi] = _composite_samples(deep, multi, counts[multi], nc, zc, zb, ac)
    out_spec = flat.spec().copy()
    out_spec.set_format(oiio.FLOAT)
    result = oiio.ImageBuf(out_spec)
    if not result.set_pixels(oiio.ROI(), pixels.reshape(h, w, nc)):
        raise OIIOError(f"{source}: flattening the deep samples: {result.geterror()}")
    return result


def _composite_samples(deep, where, counts, nc, zc, zb, ac) -> np.ndarray:
    """The flat pixels `where` (each of `counts` > 1 samples) of `deep`.

    Samples in depth order (NaN last); colour composited front to back by
    ``A`` (without ``A``, the nearest sample's); ``Z`` the nearest depth;
    ``Zback`` the farthest back of the samples that each start before the
    back so far. Returns float32 of shape (len(where), nc).
    """
    values = [
        deep.deep_value(p, c, s)
        for p, n in zip(where.tolist(), counts.tolist(), strict=True)
        for s in range(n)
        for c in range(nc)
    ]
    v = np.asarray(values, np.float64).reshape(-1, nc)
    owner = np.repeat(np.arange(where.size), counts)
    front = v[:, zc]
    v = v[np.lexsort((np.where(np.isnan(front), np.inf, front), owner))]
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    if ac is None:
        out = v[starts].copy()  # no alpha: the nearest sample covers the pixel
    else:
        out = np.zeros((where.size, nc))
        clear = np.ones(where.size)  # the part of each pixel not yet covered
        for k in range(int(counts.max())):
            m = counts > k
            rows = v[starts[m] + k]
            out[m] += clear[m, None] * rows
            clear[m] *= 1.0 - np.clip(rows[:, ac], 0.0, 1.0)
    out[:, zc] = v[starts, zc]
    if zb is not None:
        end = v[starts, zb].copy()
        going = np.ones(where.size, bool)
        for k in range(1, int(counts.max())):
            going &= counts > k
            rows = v[starts[going] + k]
            more = rows[:, zc] <= end[going]
            idx = np.flatnonzero(going)
            end[idx[more]] = np.maximum(end[idx[more]], rows[more, zb])
            going[idx[~more]] = False
        out[:, zb] = end
    return out.astype(np.float32)
