"""Stages 1 and 2 of the shadow engine (:mod:`reshadow.shadows.engine`):
prepare each image's geometry and build its caster.

1. **prepare**: quantized depth de-terraced (:func:`geometry_depth`),
   casters segmented (:func:`caster_labels`);
2. **build** (:func:`build_caster`): downsampled to ``density``,
   reconstructed with its ``back`` and ``hidden`` completion, decimated,
   put in the backend's structure (a BVH for the ray cast).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .settings import ShadowSettings

__all__ = [
    "Caster",
    "build_caster",
    "caster_labels",
    "downsample_camera",
    "downsample_depth",
    "geometry_depth",
    "has_depth_jumps",
    "one_region",
    "ray_caster",
    "thickness",
]


# --------------------------------------------------------------------------
# 1. prepare


def geometry_depth(image) -> np.ndarray:
    """The depth to build shadow geometry from: de-terraced if quantized."""
    if not image.zstep:
        return image.z
    from ..surface import deterrace

    return deterrace(image.z, image.zstep).astype(np.float32)


def has_depth_jumps(image) -> bool:
    """Whether segmentation could split a depth image into several regions.

    False when its pixels with depth form one 4-connected region and no
    neighbour pair's relative depth change exceeds its slopes enough to seed
    a Canny edge: Canny's gradient is at most sqrt(2) times the largest pair
    excess (:func:`segmentation.jump_excess`), and an edge needs the high
    threshold (:data:`segmentation.DEFAULT_HIGH`); a 10 % margin covers the
    int16 rounding of the gradient. Segmentation then gives every pixel one
    label.
    """
    from segmentation import DEFAULT_HIGH
    from segmentation.canny_depth import largest_jump_of_valid

    from ..surface._kernels import several_components

    z = np.asarray(image.z)
    valid = np.isfinite(z) & (z > 0)
    if not valid.any():
        return False
    # 4-connected, as segmentation's regions (compiled passes: no cv2 to
    # load for a layer that needs no segmentation)
    if not valid.all() and several_components(valid, connectivity=4):
        return True
    big = largest_jump_of_valid(z)
    return bool(big * np.sqrt(2.0) >= 0.9 * float(np.log1p(DEFAULT_HIGH)))


def caster_labels(image, settings: ShadowSettings, labels=None, *, cull=True):
    """Region labels a caster is reconstructed with; None: one surface.

    `labels` given win. Else, by ``segment``: the image's ``segment.id``
    channel when it has one; else 'depth' its Canny depth segmentation,
    'ids' the objects of its Cryptomatte, 'both' the objects split by the
    depth edges, 'auto' what :func:`segmentation.segment_for_reshadow`
    picks (the ids where the image has Cryptomatte, else the depth edges);
    'none': None. With `cull`, an image without depth jumps is one region
    without running the segmentation (:func:`has_depth_jumps`: no triangle
    of one surface spans a jump, whatever objects it joins).

    Raises
    ------
    CryptomatteError
        With 'ids' or 'both', if the image has no Cryptomatte it can decode.
    """
    if labels is not None:
        return labels
    if settings.segment == "none" or not image.has_depth.any():
        return None
    from segmentation import SEGMENT_ID, segment_for_reshadow

    if cull and SEGMENT_ID not in image.channels and not has_depth_jumps(image):
        return one_region(image)
    return segment_for_reshadow(image, by=str(settings.segment))


def labels_never_fail(image, settings: ShadowSettings) -> bool:
    """Whether :func:`caster_labels` cannot raise for `image`: its depth
    segmentation alone ('depth', or 'auto' on an image without Cryptomatte
    or a ``segment.id`` channel), or none. Only such labels wait for the
    mesh's build (:func:`build_caster`): an invalid setting is reported up
    front whether or not a ray ever reaches the caster."""
    from segmentation import SEGMENT_ID

    segment = str(settings.segment)
    if segment == "none":
        return True
    if SEGMENT_ID in image.channels or segment not in ("depth", "auto"):
        return False
    if segment == "auto":
        from segmentation.cryptomatte import has_cryptomatte

        return not has_cryptomatte(image)
    return True


def one_region(image) -> np.ndarray:
    """The labels segmentation gives an image without depth jumps: one."""
    return (np.isfinite(image.z) & (image.z > 0)).astype(np.int32)


# --------------------------------------------------------------------------
# 2. build


def downsample_depth(depth, camera, factor: int, *, labels=None):
    """A depth image of every `factor`-th pixel, with its camera.

    Each block of ``factor x factor`` pixels becomes one pixel of a camera
    with the same projection (the block's centre is the new pixel's centre).
    A block with depth in at least half its pixels has depth: the harmonic
    mean of its depths (exact at the block centre for a plane seen with
    planar depth), over the pixels of its nearest pixel's label when
    `labels` are given (so that no depth mixes two objects). Without labels
    a block on a depth jump averages both sides, as the unlabelled
    reconstruction bridges them anyway. Blocks over the image's right and
    bottom edges average the pixels they have.

    Parameters
    ----------
    depth : ndarray of float32, shape (M, N)
        +inf: no depth.
    camera : Camera
    factor : int
        Block size, >= 1; 1 returns the inputs.
    labels : ndarray of int, shape (M, N), optional
        Region labels, taken at each block's nearest pixel.

    Returns
    -------
    depth : ndarray of float32, shape (ceil(M / f), ceil(N / f))
    camera : Camera
    labels : ndarray of int, or None
    """
    f = int(factor)
    if f != factor or f < 1:
        raise ValueError(f"`factor` must be an integer >= 1, got {factor}")
    z = np.asarray(depth, np.float32)
    if f == 1:
        return z, camera, labels
    from .backends._native_kernels import block_depth

    h, w = z.shape
    hh, ww = -(-h // f), -(-w // f)
    # One compiled pass per block (the numpy form's block copies and
    # temporaries are several times slower). Harmonic mean: 1/z is affine in
    # screen space on a plane, so the mean of 1/z is the plane's depth at the
    # block centre exactly (planar depth). Majority coverage: silhouettes
    # stay where they were on average
    out = np.empty((hh, ww), np.float32)
    lab = np.empty((hh, ww), np.int64)
    lbl = np.zeros((0, 0), np.int64) if labels is None else labels
    block_depth(z, f, np.ascontiguousarray(lbl, np.int64), out, lab)
    return out, downsample_camera(camera, f), (None if labels is None else lab)


def downsample_camera(camera, factor: int):
    """The camera of :func:`downsample_depth`'s image: one pixel per block.

    Parameters
    ----------
    camera : Camera
    factor : int
        Block size, >= 1; 1 returns `camera`.

    Returns
    -------
    Camera
        ``ceil(height / factor) x ceil(width / factor)`` pixels.
    """
    from ..camera import Camera

    f = int(factor)
    if f == 1:
        return camera
    w, h = camera.width, camera.height
    hh, ww = -(-h // f), -(-w // f)
    # Same projection over a window of f x f times fewer pixels: the padded
    # window spans (ww f / w) of the original NDC, so NDC scales by w / (ww f)
    s = np.diag([w / (ww * f), h / (hh * f), 1.0, 1.0])
    return Camera(
        camera.world_to_camera, camera.world_to_ndc @ s, ww, hh,
        camera.sampling, camera.depth,
    )  # fmt: skip


#: The contract's back-depth channel and thickness attribute.
ZBACK = "Zback"
THICKNESS = "reshadow:thickness"


def thickness(image) -> float | None:
    """The image's ``reshadow:thickness`` (scene units), or None.

    Raises
    ------
    DepthImageError
        If the attribute is not a finite number >= 0.
    """
    for name, _, value in image.attributes:
        if name != THICKNESS:
            continue
        try:
            t = float(value)
        except (TypeError, ValueError):
            t = float("nan")
        if not (t >= 0.0 and np.isfinite(t)):
            from ..errors import DepthImageError

            raise DepthImageError(
                f"{image.name}: {THICKNESS} must be a finite number >= 0, got {value!r}"
            )
        return t or None
    return None


@dataclass(frozen=True)
class Caster:
    """A caster image built for one backend.

    Attributes
    ----------
    name : str
        The image's name, for messages.
    method : str
        The backend it was built for.
    obj : ShadowCaster, Mesh or DepthCaster
        What the backend's ``fraction`` takes.
    is_empty : bool
        It has no surface: it shadows nothing.
    reach : Reach or None
        Its extent along its flattest axis, for the test that no shadow ray
        can meet it (:mod:`reshadow.shadows.reach`); None: not known.
    """

    name: str
    method: str
    obj: object
    is_empty: bool
    reach: object = None


def build_caster(
    image, settings: ShadowSettings, *, labels=None, points=None
) -> Caster:
    """Build a caster image for `settings`' backend.

    Parameters
    ----------
    image : DepthImage
        With a camera.
    settings : ShadowSettings
    labels : ndarray of int, shape (M, N), or callable, optional
        From :func:`caster_labels`; a callable returning them is called
        only when they are needed: a deferred caster that no ray reaches
        never segments its image (at ``density`` 1, where the labels
        change the mesh but not the depth the proxy bounds).
    points : callable, optional
        Returns ``camera.points(geometry_depth(image))`` where it is made
        already (only read); the reconstruction of a caster at full
        ``density`` takes them instead of making its own.

    Returns
    -------
    Caster
    """
    from .backends import METHODS

    cam0 = image.require_camera("casting shadows")
    if callable(labels) and settings.density != 1:
        labels = labels()  # the blocks' depths follow the regions
    later = labels if callable(labels) else None
    if later is not None:
        labels = None  # at density 1 the depth is the same without them
    z, cam, lab = downsample_depth(
        geometry_depth(image), cam0, settings.density, labels=labels
    )
    if METHODS[settings.method].CASTER == "depth":
        from .backends.screenspace import DepthCaster

        return Caster(
            image.name, settings.method, DepthCaster(z, cam), not np.isfinite(z).any()
        )
    from ..surface import reconstruct

    zback = image.channels.get(ZBACK)
    if zback is not None:
        zback, _, _ = downsample_depth(zback, cam0, settings.density, labels=labels)

    def build():
        # the image's own points at full density (its depth and camera)
        pts = None if points is None or settings.density != 1 else points()
        return reconstruct(
            z, cam, labels=lab if later is None else later(),
            back=settings.back, hidden=settings.hidden,
            extrapolate=settings.extrapolate, zback=zback,
            thickness=thickness(image), points=pts,
        )  # fmt: skip

    if _deferrable(settings, cam) and np.count_nonzero(np.isfinite(z)) >= _defer_min():
        # Built when a shadow ray may meet it, if ever
        from .caster import ShadowCaster

        if settings.engine == "auto" and zback is None and thickness(image) is None:
            plane = _plane(z, cam, settings, lab if later is None else later, build)
            if plane is not None:
                return Caster(image.name, settings.method, *plane)
        proxy, reach = _proxy(z, cam, zback, thickness(image), settings.back)
        obj = ShadowCaster(build, engine=settings.engine, camera=cam, proxy=proxy)
        return Caster(image.name, settings.method, obj, proxy.is_empty, reach)
    from .reach import caster_reach

    mesh = build()
    if settings.decimate:
        mesh = _decimate(mesh, settings.decimate)
    obj = mesh
    if settings.method == "raycast":
        from .caster import ShadowCaster

        obj = ShadowCaster(mesh, engine=settings.engine, camera=cam)
    return Caster(image.name, settings.method, obj, mesh.is_empty,
                  None if mesh.is_empty else caster_reach(mesh.vertices))  # fmt: skip


def _deferrable(settings: ShadowSettings, cam) -> bool:
    """Whether the caster's mesh can wait for a ray: a ray cast through the
    heightfield of a centre-sampled front (and back) reconstruction, the
    surface :class:`~reshadow.shadows.ray._proxy.ProxyScene` bounds."""
    return (
        settings.method == "raycast"
        and settings.engine in ("auto", "heightfield")
        and cam.sampling == "center"
        and not settings.extrapolate
        and settings.hidden == "none"
        and not settings.decimate
    )


def _plane(z, cam, settings: ShadowSettings, labels, build):
    """(ShadowCaster, False, Reach) of a deferred caster that is one plane
    (:class:`~reshadow.shadows.ray._plane.PlaneScene`), or None.

    Only a reconstruction with no back off the plane is the plane: with no
    back asked for, or where 'auto' and 'slab' complete every segment by
    the slab of its one facet (:func:`_flat_backs`; `zback` and a
    thickness are ruled out by the caller). `labels`: the regions, or a
    callable giving them, called now where a back is asked for (a plane's
    are one region, in a pass), else for the first ray that meets the
    plane.
    """
    from .._constants import PLANE_TOL_REL
    from .caster import ShadowCaster
    from .ray._plane import PlaneScene
    from .reach import plane_reach

    if settings.back not in ("none", "auto", "slab"):
        return None
    found = plane_reach(z, cam, PLANE_TOL_REL)
    if found is None:
        return None
    reach, box = found
    if cam.is_perspective and not box[0, 2] > 0:
        return None  # a point on or behind the eye: no heightfield for it
    if settings.back != "none":
        labels = labels() if callable(labels) else labels
        if not _flat_backs(np.isfinite(z), labels):
            return None
    from ..surface import reconstruct

    def mesh(lab, mask=None):
        pts = None
        if mask is not None:
            # The points of the pixels in `mask` only, the others none: the
            # same mesh as from every pixel's, without a pass over them all
            from .._camera_kernels import points_at
            from ..arrays import nonzero_pixels

            pts = np.full((*z.shape, 3), np.nan)
            rows, cols = nonzero_pixels(mask)
            got = np.empty((len(rows), 3))
            points_at(np.asarray(z, np.float64), cam.ray_source(reads=len(rows)),
                      cam.depth == "planar", rows, cols, got)  # fmt: skip
            pts.reshape(-1, 3)[rows * z.shape[1] + cols] = got
        return reconstruct(z, cam, labels=lab, mask=mask, back="none", points=pts)

    scene = PlaneScene(
        z, cam, normal=reach.normal, extent=(reach.low, reach.high), bounds=box,
        mesh=mesh, labels=labels,
    )  # fmt: skip
    return ShadowCaster(build, camera=cam, scene=scene), False, reach


def _flat_backs(valid, labels) -> bool:
    """Whether every segment of a plane's pixels (8-connected, one label)
    has 3 pixels or more whose four neighbours are in it: then 'auto' and
    'slab' give each the slab of its one facet, no thicker than the
    points' own distance from the plane, or no back at all; a segment with
    fewer interior normals is mirrored, with a thickness of its own
    (:func:`reshadow.surface.back._twins`)."""
    from ..surface import segments
    from ..surface.back import interior

    seg = segments(valid, labels)
    counts = np.bincount(seg[interior(seg) & valid], minlength=int(seg.max()) + 1)[1:]
    return bool((counts >= 3).all())


def _defer_min() -> int:
    from .. import _constants

    return _constants.DEFER_MIN_PIXELS


def _proxy(z, cam, zback, thick, back):
    """The :class:`ProxyScene` of the reconstruction :func:`build_caster`
    defers, and its :class:`~reshadow.shadows.reach.Reach` (from the points
    and their points at the back's limit, which every vertex's hull is
    within: the proxy's own bound). Every pass makes each pixel's point
    from its ray as it reads it: no array of the points."""
    from .._camera_kernels import extent_along
    from ..surface import back_limit, planar_zback
    from .ray._proxy import ProxyScene
    from .reach import depth_reach

    z = np.asarray(z, np.float64)
    zdeep = None
    if back != "none":
        # The camera-space z range of the finite points (0 x + 0 y + z is
        # z exactly)
        zmin, zmax, _ = extent_along(z, cam.ray_source(reads=z.size),
                                     cam.depth == "planar", _Z_AXIS)  # fmt: skip
        if zmax >= zmin:
            zbp = None if zback is None else planar_zback(zback, z, cam)
            zdeep = back_limit(zmin, zmax, thickness=thick, zback=zbp)
    # Pixels without a finite point are skipped by every pass
    reach = depth_reach(z, cam, zdeep=zdeep)
    return ProxyScene(z, cam, zdeep=zdeep), reach


#: Camera space's z axis, along which extent_along gives the points' z.
_Z_AXIS = np.array([0.0, 0.0, 1.0])


def ray_caster(caster: Caster, image, settings: ShadowSettings, *, labels=None):
    """The :class:`~reshadow.shadows.caster.ShadowCaster` of a built caster,
    for rays of any direction (a dome's, :mod:`reshadow.shadows.dome`).

    The ray cast's own; a shadow map's mesh in a BVH; a screen-space
    caster (depth only) rebuilt for the ray cast from `image` with the same
    `settings` and `labels` (an array, or a callable returning it, called
    for the rebuild only). None when the caster is empty.
    """
    from .caster import ShadowCaster

    if caster.is_empty:
        return None
    if isinstance(caster.obj, ShadowCaster):
        return caster.obj
    from ..surface import Mesh

    if isinstance(caster.obj, Mesh):
        # The mesh was reconstructed in the image's camera downsampled to
        # `density` (build_caster)
        cam = downsample_camera(
            image.require_camera("casting shadows"), settings.density
        )
        return ShadowCaster(caster.obj, engine=settings.engine, camera=cam)
    from dataclasses import replace

    from .knobs import KNOBS

    # The same reconstruction for the ray cast: the other method's own knobs
    # (steps, thickness ...) have no meaning there
    own = {k.name: None for k in KNOBS if k.method == settings.method}
    ray = replace(settings, method="raycast", **own)
    rebuilt = build_caster(image, ray, labels=labels() if callable(labels) else labels)
    return None if rebuilt.is_empty else rebuilt.obj


def _decimate(mesh, fraction):
    from ..surface import Mesh

    try:
        import fast_simplification
    except ImportError:  # pragma: no cover - optional dependency
        raise ImportError(
            "`decimate` needs the optional dependency 'fast-simplification'; "
            "install with: pip install fast-simplification"
        ) from None
    if mesh.is_empty:
        return mesh
    v, f = fast_simplification.simplify(
        mesh.vertices.astype(np.float32), mesh.faces, target_reduction=float(fraction)
    )
    return Mesh(v.astype(np.float64), f)
