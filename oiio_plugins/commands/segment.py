"""Segmentation by depth edges: --segment, --depthedges.

``reshadow in.exr --segment -o seg.exr`` adds the channels ``segment.id``
(region labels, float holding integers; 0 = no depth: the objects of the
file's Cryptomatte split by its depth jumps where it has one, else the
regions between the jumps; ``--segment:by=depth|ids|both`` chooses) and
``segment.edge``
(edge classes: 0 none, 1 occluding, 2 occluded, 3 high curvature, 4 next to
no depth) to the image, so that later commands (``--reshadow`` reads
``segment.id``) and oiiotool (``--ch segment.id``) carry them.
``--depthedges`` pushes the edge-class image itself (see
:mod:`segmentation.canny_depth`).
"""

from __future__ import annotations

from .._options import CommandError, Option
from .._registry import command
from .._runtime import Image, check_buf, oiio

_SECTION = "Segmentation"

#: segmentation.canny_depth.SIGMA_MAX (not imported: it loads numpy at start-up)
_SIGMA_MAX = 32.0

_METHODS = ("canny", "ratio")

#: Where --segment's labels come from (segmentation.regions.SOURCES).
_BY = ("auto", "depth", "ids", "both")

#: Display colours of the edge classes for ``--depthedges:visual=1`` (linear
#: RGB): none black, occluding red, occluded green, high curvature magenta,
#: next to no depth cyan.
_CLASS_RGB = (
    (0.0, 0.0, 0.0),
    (1.0, 0.0, 0.0),
    (0.0, 1.0, 0.0),
    (1.0, 0.0, 1.0),
    (0.0, 1.0, 1.0),
)


#: The modifiers of both commands: the edge detection.
_EDGE_OPTIONS = (
    Option(
        "method",
        str,
        "canny",
        "Canny on the relative depth jumps, or every depth ratio over 1 + high",
        choices=_METHODS,
    ),
    Option(
        "low",
        float,
        None,
        "weak relative depth jump per pixel, 0.02 = 2% (default: segmentation's)",
    ),
    Option(
        "high",
        float,
        None,
        "strong relative depth jump per pixel (default: segmentation's)",
    ),
    Option(
        "sigma",
        float,
        None,
        "sigma in pixels of an edge-preserving smoothing of the depth (default: none)",
        min=0.0,
        max=_SIGMA_MAX,
    ),
    Option("rgb", bool, False, "add colour edges where the depth also jumps"),
    Option(
        "crease",
        float,
        None,
        "turn in degrees that makes a high-curvature edge (default: segmentation's)",
    ),
)


def _kwargs(op) -> dict:
    """Segmentation keywords from the command's modifiers (None: defaults)."""
    opts = op.options
    kw = {
        "low": opts.get_float("low"),
        "high": opts.get_float("high"),
        "sigma": opts.get_float("sigma"),
        "method": opts.get_str("method"),
    }
    crease = opts.get_float("crease")
    if crease is not None:
        kw["crease_angle"] = crease
    return kw


def _rgb(op, image):
    """The image's own colour when ``rgb=1`` (colour-seeded edges), else None."""
    if not op.options.get_bool("rgb"):
        return None
    return image.rgba[..., :3]


@command(
    "--segment",
    ninputs=1,
    section=_SECTION,
    help="Add region labels (channel segment.id) and edge classes (segment.edge) "
    "from the depth's jumps or the image's Cryptomatte",
    options=(
        Option(
            "by",
            str,
            "auto",
            "labels from depth edges, Cryptomatte objects (ids), the objects "
            "split by depth edges (both), or both where the image has "
            "Cryptomatte else depth (auto)",
            choices=_BY,
        ),
        *_EDGE_OPTIONS,
        Option(
            "min_size",
            int,
            None,
            "regions of fewer pixels merge into a neighbour (default: "
            "segmentation's, by the image size)",
        ),
        Option(
            "ratio",
            float,
            None,
            "depth ratio of method=ratio (default: 1 + high if high= is "
            "given, else segmentation's)",
        ),
    ),
)
def _segment(op, img):
    # the file is read into its depth image in the background (one
    # ImageInput read) while numpy, OpenCV and the segmentation load
    img.start_depth()
    import cv2  # noqa: F401 - loaded here, while the pixels are read

    import reshadow.io.read  # noqa: F401
    import segmentation.creases  # noqa: F401
    from reshadow.errors import CryptomatteError
    from reshadow.io.write import DepthImageStrips
    from segmentation.regions import add_segment_channels

    image = img.depth()
    kw = _kwargs(op)
    kw["min_size"] = op.options.get_int("min_size")
    ratio = op.options.get_float("ratio")
    if ratio is not None:
        kw["ratio"] = ratio
    rgb = _rgb(op, image)
    if rgb is not None:
        kw["rgb"] = rgb
    try:
        out = add_segment_channels(image, by=op.options.get_str("by"), **kw)
    except CryptomatteError as exc:
        raise CommandError(str(exc)) from None
    # Written strip by strip (each compressed while the next is assembled)
    # unless a later command needs the whole ImageBuf
    return Image(
        depth=out,
        source=DepthImageStrips(out),
        name=f"segment({img.name})",
        max_pixels=op.ctx.settings["maxpixels"],
    )


@command(
    "--depthedges",
    ninputs=1,
    section=_SECTION,
    help="Replace the top image by its depth-edge classes: one channel "
    "segment.edge (0 none, 1 occluding, 2 occluded, 3 high curvature, 4 next to "
    "no depth)",
    options=(
        *_EDGE_OPTIONS,
        Option(
            "visual",
            bool,
            False,
            "RGBA colours instead (red occluding, "
            "green occluded, magenta crease, cyan no-depth border)",
        ),
    ),
)
def _depthedges(op, img):
    import numpy as np

    from segmentation import classify_edges

    image = img.depth()
    kw = _kwargs(op)
    rgb = _rgb(op, image)
    classes = classify_edges(image.z, camera=image.camera, rgb=rgb, **kw)
    o = oiio()
    h, w = classes.shape
    if op.options.get_bool("visual"):
        colours = np.asarray(_CLASS_RGB, np.float32)[classes]
        alpha = (classes > 0).astype(np.float32)[..., None]
        pixels = np.concatenate([colours, alpha], axis=-1)
        spec = o.ImageSpec(w, h, 4, o.FLOAT)
        spec.channelnames = ("R", "G", "B", "A")
        spec.alpha_channel = 3
    else:
        pixels = classes.astype(np.float32)[..., None]
        spec = o.ImageSpec(w, h, 1, o.FLOAT)
        spec.channelnames = ("segment.edge",)
    # Keep the input's metadata (camera matrices, lights): the classes belong
    # to that view
    for attr in img.header().extra_attribs:
        spec.attribute(attr.name, attr.type, attr.value)
    buf = o.ImageBuf(spec)
    if not buf.set_pixels(o.ROI(0, w, 0, h, 0, 1, 0, spec.nchannels), pixels):
        check_buf(buf, f"{img.name}: --depthedges")
    return check_buf(buf, f"{img.name}: --depthedges")
