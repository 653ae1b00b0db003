"""Cryptomatte channels as renderers write them, for the reference renderer's
layers (:func:`cryptomatte_channels`, :func:`cryptomatte_id`)."""

from __future__ import annotations

import numpy as np

__all__ = ["CRYPTO_LAYER", "cryptomatte_id", "cryptomatte_channels"]


#: Name of the Cryptomatte layer :func:`render` writes.
CRYPTO_LAYER = "CryptoObject"


def _mmh3():
    try:
        import mmh3
    except ImportError:  # pragma: no cover - optional dependency
        raise ImportError(
            "Cryptomatte ids need the optional dependency 'mmh3' (MurmurHash3); "
            "install with: pip install mmh3"
        ) from None
    return mmh3


def cryptomatte_id(name: str) -> int:
    """The Cryptomatte id of an object name: its MurmurHash3_32 (seed 0).

    As the standard says, an id whose float32 reading would be a denormal,
    an infinity or NaN (exponent 0 or 255) has its lowest exponent bit
    flipped.

    >>> f"{cryptomatte_id('ball'):08x}"  # as Blender writes it
    '645d3bc4'
    """
    h = _mmh3().hash(str(name), seed=0, signed=False)
    exp = (h >> 23) & 0xFF
    if exp in (0, 0xFF):
        h ^= 1 << 23
    return int(h)


def cryptomatte_channels(coverage, names, *, layer: str = CRYPTO_LAYER):
    """Cryptomatte channels and metadata of per-object coverages.

    Parameters
    ----------
    coverage : ndarray of float, shape (K, H, W)
        Fraction of each pixel each of K objects covers.
    names : sequence of str, length K
        The objects' names (their ids are :func:`cryptomatte_id` of them).
    layer : str
        The layer name.

    Returns
    -------
    channels : dict of str to ndarray of float32, shape (H, W)
        ``<layer>00.R`` (id), ``.G`` (coverage), ``.B``, ``.A`` (the next
        rank) and as many more parts as the most objects in one pixel need;
        ranks best first, ids as float32 bits, 0 where no object is left.
    attributes : list of (name, type, value)
        ``cryptomatte/<key>/name``, ``hash``, ``conversion`` and
        ``manifest``, the key being the first 7 hex digits of the layer
        name's hash.
    """
    import json

    cov = np.asarray(coverage, np.float64)
    k, h, w = cov.shape
    ids = np.asarray([cryptomatte_id(n) for n in names], np.uint32)
    per_pixel = int((cov > 0).sum(axis=0).max()) if k else 0
    ranks = max(2, per_pixel + per_pixel % 2)
    order = np.argsort(-cov, axis=0, kind="stable")[:ranks]
    rank_cov = np.take_along_axis(cov, order, 0) if k else np.zeros((0, h, w))
    rank_id = ids[order] if k else np.zeros((0, h, w), np.uint32)
    rank_id = np.where(rank_cov > 0, rank_id, np.uint32(0)).astype(np.uint32)
    channels = {}
    for r in range(ranks):
        part, second = divmod(r, 2)
        c_id, c_cov = ("B", "A") if second else ("R", "G")
        have = r < len(rank_cov)
        idv = rank_id[r] if have else np.zeros((h, w), np.uint32)
        cv = rank_cov[r] if have else np.zeros((h, w))
        channels[f"{layer}{part:02d}.{c_id}"] = idv.view(np.float32).copy()
        channels[f"{layer}{part:02d}.{c_cov}"] = cv.astype(np.float32)
    key = f"{cryptomatte_id(layer):08x}"[:7]
    manifest = json.dumps({n: f"{int(i):08x}" for n, i in zip(names, ids, strict=True)})
    attrs = [
        (f"cryptomatte/{key}/name", "string", layer),
        (f"cryptomatte/{key}/hash", "string", "MurmurHash3_32"),
        (f"cryptomatte/{key}/conversion", "string", "uint32_to_float32"),
        (f"cryptomatte/{key}/manifest", "string", manifest),
    ]
    return channels, attrs
