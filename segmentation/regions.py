"""Regions of a depth image bounded by its depth jumps.

The thesis (section 4.2.1) asks for "each pixel in an image belonging to a
known object" so that each object can be reconstructed on its own, and no
triangle joins an object to the one behind it (the curtain of fig. 4.1 that
casts false shadows). Depth alone cannot give objects: two objects that
touch with no depth jump between them (a box standing on the floor, along
its contact line) are one surface to it. What it can give, and what the
reconstruction needs, are the pieces of surface that no jump cuts: a
triangle inside one of them spans no occlusion. So a "region" here is a
connected piece of surface bounded by occlusion edges (OCCLUDING and
OCCLUDED pixels of :func:`segmentation.classify_edges`); creases
(HIGH_CURVATURE) do not split: the thesis' prism ridge stays one region.

Labels are int32 (H, W): 0 where there is no depth, 1..K otherwise; every
pixel with depth has a label. In a :class:`reshadow.image.DepthImage` they
travel as the float32 channel ``segment.id`` (integers held exactly up to
2^24), the edge classes as ``segment.edge``.
"""

from __future__ import annotations

import copy
from dataclasses import replace
from typing import Literal

import numpy as np

from reshadow.arrays import nonzero_pixels
from reshadow.parallel import Beside
from reshadow.validation import check_depth, validate_method

from .canny_depth import _Jumps

__all__ = [
    "segment_depth",
    "depth_ratio_labels",
    "segment_for_reshadow",
    "add_segment_channels",
    "labels_from_channel",
    "SEGMENT_ID",
    "SEGMENT_EDGE",
    "DEFAULT_RATIO",
    "MIN_SIZE_FRACTION",
    "SOURCES",
    "AUTO_WITH_IDS",
]

#: Channel names of the labels and the edge classes in a DepthImage.
SEGMENT_ID = "segment.id"
SEGMENT_EDGE = "segment.edge"

#: Default depth ratio of :func:`depth_ratio_labels`: 4-neighbours whose
#: depths differ by more than 5 % are not joined. Measured with
#: ``python examples/segmentation_experiments.py --sweep``: 1.05 has the best
#: mean object IoU of the ratios tried at 160x120, 320x240 and 640x480
#: (0.896, 0.918, 0.927); 1.01 and 1.02 cut surfaces seen at a slant into
#: strips at the smaller sizes, 1.1 and above merge objects whose
#: silhouettes meet at shallow jumps (0.855 at 320x240).
DEFAULT_RATIO = 1.05

#: Default smallest region, as a fraction of the image's pixels (with a floor
#: of 4 pixels): ~41 pixels at 1920x1080, 4 at 320x240. Smaller regions are
#: merged into a neighbour (see :func:`segment_depth`).
MIN_SIZE_FRACTION = 2e-5

# 4-neighbour offsets (dr, dc)
_OFFSETS = ((0, 1), (0, -1), (1, 0), (-1, 0))


def _neighbour_values(a: np.ndarray, r, c, fill):
    """Values of the four neighbours of pixels (r, c): shape (4, n)."""
    h, w = a.shape[:2]
    out = []
    for dr, dc in _OFFSETS:
        rr, cc = r + dr, c + dc
        ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
        v = np.full(len(r), fill, dtype=a.dtype)
        v[ok] = a[rr[ok], cc[ok]]
        out.append(v)
    return np.stack(out)


def _assign_jump_pixels(labels: np.ndarray, jumps: _Jumps) -> np.ndarray:
    """Give each jump pixel the label of the 4-neighbour nearest in depth.

    A neighbour is accepted only when it is nearer in log depth than the
    pixel's own jump, less half its excess (``J - E / 2``): the near pixel of
    a jump joins the near surface, the far one the far surface, and a pixel
    isolated by jumps on all sides (a one-pixel-wide pole) is left to become
    a region of its own. Repeated until no pixel changes, so a jump two or
    more pixels thick is filled from both sides.
    """
    ld = np.where(np.isfinite(jumps.ld), jumps.ld, np.inf).astype(np.float32)
    r, c = nonzero_pixels(jumps.jump_pixels & (labels == 0))
    if len(r) == 0:
        return labels
    # The pixel's own jump: the pair of largest excess and its |difference|
    k, best = jumps.best_pair_at(r, c)
    # Same order as _Jumps.best_pair_at: right, left, down, up
    dr = np.array([o[0] for o in _OFFSETS])
    dc = np.array([o[1] for o in _OFFSETS])
    h, w = labels.shape
    r2 = np.clip(r + dr[k], 0, h - 1)
    c2 = np.clip(c + dc[k], 0, w - 1)
    jump = np.abs(ld[r2, c2] - ld[r, c])
    jump = np.where(np.isfinite(jump), jump, np.inf)
    limit = jump - 0.5 * best
    nb_ld = _neighbour_values(ld, r, c, np.inf)
    dl = np.abs(nb_ld - ld[r, c][None])
    dl = np.where(np.isfinite(dl), dl, np.inf)
    todo = np.ones(len(r), bool)
    while todo.any():
        nb = _neighbour_values(labels, r[todo], c[todo], 0)
        d = np.where((nb > 0) & (dl[:, todo] < limit[todo][None]), dl[:, todo], np.inf)
        best = np.argmin(d, axis=0)
        ok = np.isfinite(d[best, np.arange(len(best))])
        if not ok.any():
            break
        idx = np.nonzero(todo)[0][ok]
        labels[r[idx], c[idx]] = nb[best[ok], np.nonzero(ok)[0]]
        todo[idx] = False
    return labels


def _merge_small(labels: np.ndarray, ld: np.ndarray, min_size: int) -> np.ndarray:
    """Merge regions under `min_size` pixels into their nearest-depth neighbour."""
    from ._segment_kernels import label_components

    # No depth is +inf: gaps to it are inf (or NaN, dropped by lexsort last)
    ld = np.where(np.isfinite(ld), ld, np.inf)
    for _ in range(16):
        n = int(labels.max()) + 1
        sizes = np.bincount(labels.ravel(), minlength=n)
        small = sizes < min_size
        small[0] = False
        if not small.any():
            break
        # Boundary pairs between two labelled regions, with their depth gap
        a = np.concatenate([labels[:, :-1].ravel(), labels[:-1, :].ravel()])
        b = np.concatenate([labels[:, 1:].ravel(), labels[1:, :].ravel()])
        with np.errstate(invalid="ignore"):
            gap = np.concatenate(
                [
                    np.abs(ld[:, 1:] - ld[:, :-1]).ravel(),
                    np.abs(ld[1:] - ld[:-1]).ravel(),
                ]
            )
        m = (a != b) & (a > 0) & (b > 0)
        a, b, gap = a[m], b[m], gap[m]
        a, b = np.concatenate([a, b]), np.concatenate([b, a])
        gap = np.concatenate([gap, gap])
        keep = small[a]
        a, b, gap = a[keep], b[keep], gap[keep]
        if len(a) == 0:
            break  # small regions with no labelled neighbour are kept
        # Each small region's nearest-depth neighbour
        order = np.lexsort((gap, a))
        a, b = a[order], b[order]
        first = np.ones(len(a), bool)
        first[1:] = a[1:] != a[:-1]
        a, b = a[first], b[first]
        # Chains (small into small) resolve to the largest region of each group
        comp = label_components(a, b, n)
        order = np.lexsort((-sizes, comp))
        head = np.ones(n, bool)
        head[1:] = comp[order][1:] != comp[order][:-1]
        rep = np.empty(n, np.int64)
        rep[comp[order][head]] = order[head]
        mapping = rep[comp]
        mapping[0] = 0
        new = mapping[labels]
        if np.array_equal(new, labels):
            break
        labels = new
    return labels


def _renumber(labels: np.ndarray) -> np.ndarray:
    """Labels 1..K, in the order of the old ones; 0 stays 0."""
    present = np.bincount(labels.ravel()) > 0
    present[0] = False
    mapping = np.zeros(len(present), np.int32)
    mapping[present] = np.arange(1, int(present.sum()) + 1, dtype=np.int32)
    return mapping[labels]


def _default_min_size(shape) -> int:
    return max(4, int(round(shape[0] * shape[1] * MIN_SIZE_FRACTION)))


def _regions(jumps: _Jumps, min_size: int | None) -> np.ndarray:
    """Regions bounded by the jump pixels of `jumps` (see segment_depth)."""
    import cv2

    # Connected components of the surface between the jumps (4-connected:
    # an 8-connected edge curve separates 4-connected regions)
    interior = jumps.valid & ~jumps.jump_pixels
    # int32 as OpenCV gives them (every later step keeps the values; the
    # result is renumbered to int32)
    _, labels = cv2.connectedComponents(
        interior.astype(np.uint8), connectivity=4, ltype=cv2.CV_32S
    )
    # Jump pixels join the side they belong to; isolated ones form regions
    labels = _assign_jump_pixels(labels, jumps)
    left = jumps.valid & (labels == 0)
    if left.any():
        n_left, extra = cv2.connectedComponents(
            left.astype(np.uint8), connectivity=4, ltype=cv2.CV_32S
        )
        labels = np.where(left, extra + labels.max(), labels)
    # Small regions into their nearest-depth neighbour
    size = _default_min_size(jumps.shape) if min_size is None else int(min_size)
    if size < 0:
        raise ValueError(f"`min_size` must be >= 0, got {min_size}")
    if size > 1:
        labels = _merge_small(labels, jumps.ld, size)
    return _renumber(labels)


def segment_depth(
    depth,
    *,
    camera=None,
    rgb=None,
    min_size: int | None = None,
    low: float | None = None,
    high: float | None = None,
    sigma: float | None = None,
    method: Literal["canny", "ratio"] = "canny",
    ratio: float | None = None,
) -> np.ndarray:
    """Label the pieces of surface that no depth jump cuts.

    Parameters
    ----------
    depth : array_like of shape (M, N)
        Depth, planar or ray; +inf, NaN and 0 mean no depth.
    camera : Camera, optional
        Not needed: jumps are relative depth changes between pixels. Accepted
        for a uniform signature.
    rgb : array_like of shape (M, N, 3) or (M, N, 4), optional
        Colour image. Its Canny edges (luminance gradient of 5 %/10 % per
        pixel) are added to the depth edges where the depth also jumps by at
        least a quarter of `low` in excess of its slopes: two objects that
        touch at nearly equal depth (the thesis' "slightly sloped ramp on a
        desk") and differ in colour are split. Colour alone never splits:
        texture and shading would shatter every object.
    min_size : int, optional
        Regions smaller than this (pixels) are merged into the neighbouring
        region nearest in depth across their common boundary (a region
        surrounded by no depth is kept). Merging rather than dropping keeps
        every pixel with depth in the reconstruction: a dropped region would
        cast no shadow at all. If None, :data:`MIN_SIZE_FRACTION` of the
        pixels, at least 4. 0 or 1: no merging.
    low, high, sigma : float, optional
        As :func:`segmentation.depth_edges`.
    method : {'canny', 'ratio'}
        'canny': regions bounded by Canny depth edges. 'ratio': the plain
        baseline :func:`depth_ratio_labels` (with `ratio`; no small-region
        merging).
    ratio : float, optional
        Depth ratio of the 'ratio' method; if None, ``1 + high`` when `high`
        is given, else :data:`DEFAULT_RATIO`.

    Returns
    -------
    labels : ndarray of int32, shape (M, N)
        0 where there is no depth, 1..K elsewhere. Two objects that touch
        with no depth jump between them share a label: depth alone cannot
        tell them apart.

    Raises
    ------
    ValueError
        If `depth` is not a non-empty 2-D array, holds negative values, or a
        threshold is out of range.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.full((8, 8), 10.0, np.float32); z[2:6, 2:6] = 1.0; z[0, 0] = np.inf
    >>> lab = segment_depth(z)
    >>> int(lab.max()), int(lab[0, 0]), int(lab[3, 3]) != int(lab[7, 7])
    (2, 0, True)
    """
    method = validate_method(method, ("canny", "ratio"))
    if method == "ratio":
        if ratio is None:
            ratio = DEFAULT_RATIO if high is None else 1.0 + float(high)
        return depth_ratio_labels(depth, ratio=ratio)
    jumps = _Jumps(depth, low=low, high=high, sigma=sigma, method="canny", rgb=rgb)
    return _regions(jumps, min_size)


def depth_ratio_labels(depth, *, ratio: float = DEFAULT_RATIO) -> np.ndarray:
    """Baseline: components of 4-neighbours whose depth ratio is at most `ratio`.

    Plain depth-ratio culling, the rule a reconstruction applies when it
    drops every triangle whose corners' depths differ by more than a ratio:
    two 4-neighbours are joined when ``max(z) / min(z) <= ratio``, and the
    labels are the connected components of that graph. Slopes count as much
    as jumps (a grazing plane is cut into strips) and one joined pair along a
    silhouette merges two objects.

    Parameters
    ----------
    depth : array_like of shape (M, N)
        +inf, NaN and 0 mean no depth.
    ratio : float
        > 1.

    Returns
    -------
    labels : ndarray of int32, shape (M, N)
        0 where there is no depth, 1..K elsewhere.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.array([[1.0, 1.01, 2.0, 2.02]])
    >>> depth_ratio_labels(z, ratio=1.05).tolist()
    [[1, 1, 2, 2]]
    """
    from ._segment_kernels import label_components

    ratio = float(ratio)
    if not (np.isfinite(ratio) and ratio > 1):
        raise ValueError(f"`ratio` must be a finite number > 1, got {ratio}")
    z = check_depth(depth)
    valid = np.isfinite(z) & (z > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ld = np.log(np.where(valid, z, np.nan))
    h, w = z.shape
    idx = np.arange(h * w).reshape(h, w)
    t = np.log(ratio)
    # Joined pairs: both ends have depth and the ratio is within `ratio`
    jx = np.abs(ld[:, 1:] - ld[:, :-1]) <= t
    jy = np.abs(ld[1:] - ld[:-1]) <= t
    rows = np.concatenate([idx[:, :-1][jx], idx[:-1][jy]])
    cols = np.concatenate([idx[:, 1:][jx], idx[1:][jy]])
    comp = label_components(rows, cols, h * w)
    labels = np.where(valid, comp.reshape(h, w) + 1, 0)
    return _renumber(labels)


def labels_from_channel(channel, depth=None) -> np.ndarray:
    """int32 labels from a float ``segment.id`` (or ``id``) channel.

    Parameters
    ----------
    channel : array_like of shape (M, N)
        Integer-valued floats; NaN or negative count as no label.
    depth : array_like of shape (M, N), optional
        Where given, pixels with no depth get label 0.

    Returns
    -------
    labels : ndarray of int32, shape (M, N)
    """
    ch = np.asarray(channel, np.float64)
    if ch.ndim != 2 or ch.size == 0:
        raise ValueError(
            f"`channel` must be a non-empty 2-D array, got shape {ch.shape}"
        )
    lab = np.where(np.isfinite(ch) & (ch > 0), np.rint(ch), 0).astype(np.int32)
    if depth is not None:
        z = check_depth(depth)
        if z.shape != lab.shape:
            raise ValueError(
                f"`depth` has shape {z.shape}, expected {lab.shape} to match"
            )
        lab[~(np.isfinite(z) & (z > 0))] = 0
    return lab


#: Where :func:`segment_for_reshadow` takes its labels from (the values of
#: the ``segment`` shadow knob other than 'none').
SOURCES = ("auto", "depth", "ids", "both")

#: What ``by='auto'`` uses on an image with Cryptomatte. Measured with
#: ``python examples/segmentation_experiments.py`` (its summary: the six
#: scenes at their own sizes, 2 x 2 supersampled, reshadowed with back='auto'):
#: 'both' has the best shadows (mean shadow IoU 0.986, 579 false shadow
#: pixels; 'depth' 0.986 and 584, 'ids' 0.980 and 1056) and region scores
#: next to the ids' (mean object IoU 0.999, worst object 0.997; 'ids' 1.000,
#: 'depth' 0.915 and 0.116). The ids alone lose at silhouettes, where a
#: pixel's depth is the nearer object's but most of its coverage the farther
#: one's: the pixel joins the wrong surface and spans the jump.
AUTO_WITH_IDS = "both"


def _ids_labels(image, depth_labels, *, split: bool) -> np.ndarray:
    """Cryptomatte labels; pixels with depth but no id from `depth_labels`.

    With `split`, each object is cut further along the depth regions (a
    label per (object, region) pair that occurs).
    """
    from .cryptomatte import cryptomatte_labels

    ids = cryptomatte_labels(image).labels.astype(np.int64)
    dep = np.asarray(depth_labels, np.int64)
    valid = dep > 0
    n_ids = int(ids.max()) + 1
    if split:
        # (object, region) pairs; depth pixels without an id keep the region
        out = np.where(ids > 0, ids + n_ids * dep, n_ids * dep)
    else:
        out = np.where(ids > 0, ids, n_ids + dep)
    return _renumber(np.where(valid, out, 0))


def segment_for_reshadow(
    image,
    *,
    reuse: bool = True,
    by: Literal["auto", "depth", "ids", "both"] = "auto",
    **kw,
) -> np.ndarray:
    """The labels the reshadow pipeline gives :func:`reshadow.surface.reconstruct`.

    Parameters
    ----------
    image : reshadow.image.DepthImage
    reuse : bool
        If the image already carries a ``segment.id`` channel (written by
        ``reshadow --segment``, or a renderer's object ids copied there),
        use it instead of segmenting again, whatever `by` says.
    by : {'auto', 'depth', 'ids', 'both'}
        'depth': regions bounded by depth jumps (:func:`segment_depth`).
        'ids': the objects of the image's Cryptomatte
        (:func:`segmentation.cryptomatte.cryptomatte_labels`), pixels with
        depth and no id labelled by their depth region. 'both': each
        object split further by the depth jumps (an object that occludes
        itself, a silhouette pixel whose depth is another object's). 'auto':
        :data:`AUTO_WITH_IDS` ('both', measured best) where the image
        declares Cryptomatte, else 'depth'.
    **kw
        Passed to :func:`segment_depth` (``low``, ``high``, ``min_size``,
        ``rgb``, ``method`` ...).

    Returns
    -------
    labels : ndarray of int32, shape (H, W)
        0 where there is no depth.

    Raises
    ------
    CryptomatteError
        With 'ids' or 'both', if the image has no Cryptomatte layer or it
        cannot be decoded.

    Notes
    -----
    Cost is a few passes of numpy over the image plus one ``cv2.Canny`` and
    one ``cv2.connectedComponents``; examples/segmentation_experiments.py
    ``--time`` measures it at 1920x1080.
    """
    by = validate_method(by, SOURCES, "by")
    if reuse and SEGMENT_ID in image.channels:
        return labels_from_channel(image.channels[SEGMENT_ID], image.z)
    return _labels_by(image, by, segment_depth(image.z, camera=image.camera, **kw))


def _labels_by(image, by: str, depth_labels: np.ndarray) -> np.ndarray:
    """The labels of source `by` (validated) given the depth regions."""
    if by == "auto":
        from .cryptomatte import has_cryptomatte

        by = AUTO_WITH_IDS if has_cryptomatte(image) else "depth"
    if by == "depth":
        return depth_labels
    return _ids_labels(image, depth_labels, split=by == "both")


#: The keywords of add_segment_channels that shape the jumps.
_JUMP_KW = ("low", "high", "sigma", "rgb")


def _one_jumps(kw: dict) -> bool:
    """True if the labels and the classes of `kw` come from the same jumps:
    the Canny method and only add_segment_channels' own keywords."""
    known = {*_JUMP_KW, "min_size", "method", "ratio", "crease_angle"}
    return set(kw) <= known and kw.get("method", "canny") == "canny"


def add_segment_channels(image, *, labels=None, classes=None, by="depth", **kw):
    """A copy of `image` with the ``segment.id`` and ``segment.edge`` channels.

    Parameters
    ----------
    image : reshadow.image.DepthImage
    labels : ndarray of int, shape (H, W), optional
        If None, :func:`segment_for_reshadow` of the image by `by` (with
        `kw`; an existing ``segment.id`` channel is not reused).
    classes : ndarray of uint8, shape (H, W), optional
        If None, :func:`segmentation.classify_edges` of the image (same `kw`
        where they apply).
    by : {'auto', 'depth', 'ids', 'both'}
        Where the labels come from (:func:`segment_for_reshadow`).
    **kw
        ``low``, ``high``, ``sigma``, ``min_size``, ``method``, ``rgb``,
        ``ratio``, ``crease_angle``.

    Returns
    -------
    image : reshadow.image.DepthImage
        New image (sharing `image`'s arrays: write neither in place); both
        channels float32 holding integers.
    """
    from .creases import classify_edges

    edge_kw = {
        k: kw[k] for k in ("low", "high", "sigma", "rgb", "crease_angle") if k in kw
    }
    if kw.get("method") == "ratio":
        edge_kw["method"] = "ratio"
        if "high" not in edge_kw:
            r = kw.get("ratio")
            edge_kw["high"] = (DEFAULT_RATIO if r is None else float(r)) - 1.0
            edge_kw["low"] = edge_kw["high"]
    seg_kw = {k: v for k, v in kw.items() if k != "crease_angle"}
    if labels is None and classes is None and _one_jumps(kw):
        # Labels and classes from the same jumps: found once
        from .creases import _check_angle, _classes

        angle = _check_angle(kw.get("crease_angle"))
        by = validate_method(by, SOURCES, "by")
        jumps = _Jumps(image.z, **{k: kw.get(k) for k in _JUMP_KW}, method="canny")
        # The edge classes beside the regions: both only read the jumps,
        # and their compiled steps and OpenCV's release the interpreter
        edges = Beside(_classes, jumps, image.camera, angle, thread_name="classes")
        labels = _labels_by(image, by, _regions(jumps, kw.get("min_size")))
        classes = edges.result()
    if labels is None:
        labels = segment_for_reshadow(image, reuse=False, by=by, **seg_kw)
    if classes is None:
        classes = classify_edges(image.z, camera=image.camera, **edge_kw)
    # The image's own arrays with the two channels added (the library never
    # writes a DepthImage's arrays once made), its lists copied
    channels = dict(image.channels)
    channels[SEGMENT_ID] = np.asarray(labels).astype(np.float32)
    channels[SEGMENT_EDGE] = np.asarray(classes).astype(np.float32)
    return replace(image, channels=channels, lights=list(image.lights),
                   attributes=copy.deepcopy(image.attributes))  # fmt: skip
