"""Depth effects: --fog, --dof, --glow (reshadow.effects).

Each pops one image with depth and pushes the result; depth, camera, lights
and extra channels are kept. Lens and glow sizes in scene units need the
image's camera (``worldToNDC``) for the pixel scale, or ``focal_px``.
"""

from __future__ import annotations

from .._options import CommandError
from .._registry import command

_SECTION = "Depth effects"


def _vec3(op, name: str, default):
    text = op.options.get_str(name)
    if text is None:
        return default
    try:
        v = [float(x) for x in text.replace(" ", "").split(",")]
    except ValueError:
        v = []
    if len(v) == 1:
        v = v * 3
    if len(v) != 3:
        raise CommandError(
            f"Invalid value {text!r} for modifier {name!r} (expected r,g,b or one "
            "number)"
        )
    return tuple(v)


def _result(img, rgba):
    from dataclasses import replace

    return replace(img, rgba=rgba.astype("float32"))


def _run(op, fn, img, **kw):
    try:
        return _result(img, fn(img.rgba, img.z, **kw))
    except ValueError as exc:
        raise CommandError(str(exc)) from None


@command(
    "--fog",
    ninputs=1,
    section=_SECTION,
    help="Fog from depth (Duff 1985): fog colour over each surface, "
    "opacity 1-exp(-density*(d-near)) (exp), its square (exp2) or "
    "(d-near)/(far-near) (linear); d is the eye-ray distance when the image "
    "has a camera (options: color=0.5, density=, near=0, far=, mode=exp, "
    "background=none) density= empty: half fog at the median distance; "
    "far= empty: the largest distance; background=fog fills pixels without "
    "depth (and uncovered parts) with the fog seen to infinity",
)
def _fog(op, a):
    from reshadow.effects import fog

    img = a.depth()
    return _run(
        op,
        fog,
        img,
        color=_vec3(op, "color", (0.5, 0.5, 0.5)),
        density=op.options.get_float("density", None),
        near=op.options.get_float("near", 0.0),
        far=op.options.get_float("far", None),
        mode=op.options.get_str("mode", "exp"),
        background=op.options.get_str("background", "none"),
        camera=img.camera,
    )


@command(
    "--dof",
    ninputs=1,
    section=_SECTION,
    help="Depth of field (Potmesil & Chakravarty): thin-lens circle of "
    "confusion (focal/fstop)*|1/focus - 1/z|*focal_px from the focal length "
    "and focus distance in scene units, the pixel scale from the camera; "
    "depth-ordered layered gather, no sharp foreground bleeds into a "
    "blurred background (options: focal=0.05, fstop=2.8, focus=, "
    "maxcoc=32, step=1, focal_px=, scatter=0) focus= empty: the median "
    "depth; maxcoc: largest diameter in pixels; step: radius step between "
    "layers in pixels; scatter=1: the slow per-pixel splat reference",
)
def _dof(op, a):
    import numpy as np

    from reshadow.effects import depth_of_field, depth_of_field_scatter

    img = a.depth()
    focus = op.options.get_float("focus", None)
    if focus is None:
        z = img.z[np.isfinite(img.z)]
        if not z.size:
            raise CommandError(f"{a.name} has no depth to focus on (give focus=)")
        focus = float(np.median(z))
    kw = dict(
        focal_length=op.options.get_float("focal", 0.05),
        fstop=op.options.get_float("fstop", 2.8),
        focus=focus,
        camera=img.camera,
        focal_px=op.options.get_float("focal_px", None),
        max_coc=op.options.get_float("maxcoc", 32.0),
    )
    if img.camera is None and kw["focal_px"] is None:
        raise CommandError(
            f"{a.name} has no camera: give the focal length in pixels (focal_px=)"
        )
    if op.options.get_bool("scatter", False):
        return _run(op, depth_of_field_scatter, img, **kw)
    return _run(op, depth_of_field, img, step=op.options.get_float("step", 1.0), **kw)


@command(
    "--glow",
    ninputs=1,
    section=_SECTION,
    help="Glow around objects from their depths: emitters' colour spread in "
    "a Gaussian halo at their depth, hidden by nearer surfaces, added to the "
    "colour (alpha unchanged) (options: radius=, radius_px=, intensity=1, "
    "threshold=, id=, color=, bins=8, focal_px=) radius: halo sigma in scene "
    "units (needs the camera); radius_px: in pixels (default 1% of the "
    "diagonal); threshold: emit where luminance reaches it; id: emit from "
    "the pixels of this object id (id channel); color: tint r,g,b",
)
def _glow(op, a):
    import numpy as np

    from reshadow.effects import glow

    img = a.depth()
    mask = None
    oid = op.options.get_int("id", None)
    if oid is not None:
        if "id" not in img.channels:
            raise CommandError(f"{a.name} has no 'id' channel for id={oid}")
        mask = np.rint(img.channels["id"]) == oid
    return _run(
        op,
        glow,
        img,
        radius=op.options.get_float("radius", None),
        radius_px=op.options.get_float("radius_px", None),
        intensity=op.options.get_float("intensity", 1.0),
        threshold=op.options.get_float("threshold", None),
        mask=mask,
        color=_vec3(op, "color", None),
        camera=img.camera,
        focal_px=op.options.get_float("focal_px", None),
        bins=op.options.get_int("bins", 8),
    )
