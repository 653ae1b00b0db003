"""Reshadowing commands: --reshadow, --shadowmap, --reconstruct.

``reshadow A.exr B.exr --reshadow --zcomposite -o out.exr`` gives A and B
the shadows they cast on each other (thesis chapters 4-5), then composites
them by depth. Lights come from the files' ``reshadow:lights`` (each carried
into the shared camera space by its own file's ``worldToCamera``);
``light=`` adds lights and ``lights=`` replaces them, both as the contract's
JSON (an object or an array) in the world space of the first input::

    reshadow a.exr b.exr \\
        --reshadow:light='{"type":"point","position":[2,7,5]}' \\
        --zcomposite -o out.exr

(The JSON needs no extra quoting: a value that starts with ``{`` or ``[``
runs to its matching bracket, colons and all.)

``--reconstruct`` replaces the top image by its reconstructed surface; the
next ``-o`` writes that mesh (PLY, OBJ, glTF/GLB, STL, OFF by the file's
extension), through trimesh::

    reshadow a.exr --reconstruct:back=auto -o a.ply
"""

from __future__ import annotations

from .._options import CommandError, Option
from .._registry import command
from .._runtime import Image, check_buf, oiio

_SECTION = "Shadows"

_MESH_FORMATS = ("ply", "obj", "glb", "gltf", "stl", "off")


# --------------------------------------------------------------------------
# modifiers: the shadow knobs, declared once (reshadow.shadows.knobs)


def _shadow_options(*, skip=(), more=()):
    """The modifiers of a shadow command: quality=, every knob, the lights."""
    from reshadow.shadows.knobs import KNOBS, QUALITIES

    opts = [
        Option("quality", "choice", "default", "the preset every other knob "
               "starts from", choices=QUALITIES),
    ]  # fmt: skip
    for k in KNOBS:
        if k.name in skip:
            continue
        suffix = f" (method={k.method})" if k.method else ""
        opts.append(Option(k.name, k.kind, k.default, k.help + suffix,
                           choices=k.choices, min=k.lo, max=k.hi))  # fmt: skip
    opts += [
        Option("light", "json", None, "add lights: a contract light object or "
               "array, world space of the first input"),
        Option("lights", "json", None, "replace the lights (same form)"),
        *more,
    ]  # fmt: skip
    return tuple(opts)


def _settings(op):
    """The command's ShadowSettings: quality= and every knob given."""
    from reshadow.shadows.knobs import KNOBS, SettingsError
    from reshadow.shadows.settings import resolve

    names = {k.name for k in KNOBS}
    given = {k: v for k, v in op.options.given().items() if k in names}
    try:
        return resolve(op.options.get_str("quality"), **given)
    except SettingsError as exc:
        raise CommandError(f"invalid shadow settings: {exc}") from None


def _json_lights(op, name: str, camera):
    """Lights of modifier `name` in camera space; None when not given."""
    import json

    from reshadow.shadows.lights import lights_from_json

    try:
        data = op.options.value(name)
    except CommandError:
        raise
    except ValueError as exc:  # json.JSONDecodeError
        raise CommandError(
            f"Invalid value {op.options[name]!r} for modifier {name!r} (expected "
            f"a JSON light object or array: {exc})"
        ) from None
    if data is None:
        return None
    lights = lights_from_json(json.dumps(data), source=f"modifier {name!r}")
    if lights and camera is None:
        raise CommandError(
            f"modifier {name!r} needs the first input's camera (worldToCamera)"
        )
    return [light.transformed(camera.world_to_camera) for light in lights]


def _lights(op, images):
    """(lights in camera space, or None for the files' own; replaced, added)."""
    cam = images[0].camera
    added = _json_lights(op, "light", cam) or []
    replaced = _json_lights(op, "lights", cam)
    if replaced is None and not added:
        return None, None, []
    from reshadow.shadows.lights import union_lights

    if replaced is None:
        base = union_lights(*(im.camera_lights() for im in images))
    else:
        base = replaced
    return union_lights(base, added), replaced, added


def _with_lights(image, replaced, added):
    """`image` with the lights that lit it, in its own world space."""
    import numpy as np

    from reshadow.shadows.lights import union_lights

    if replaced is None and not added:
        return image
    to_world = np.linalg.inv(image.camera.world_to_camera)
    own = [] if replaced is None else [lt.transformed(to_world) for lt in replaced]
    more = [lt.transformed(to_world) for lt in added]
    base = image.lights if replaced is None else own
    image.lights = union_lights(base, more)
    return image


def _unlit_files(op, images) -> bool:
    """True when every image is a file whose header holds no light and no
    modifier adds any: known without reading a pixel."""
    if op.options.get("light") is not None or op.options.get("lights") is not None:
        return False
    for img in images:
        if not img.is_direct_read or img.scene is not None or img.layer is not None:
            return False
        spec = img.header()
        parts = spec.getattribute("oiio:subimages") or 1
        if not str(img.path).lower().endswith(".exr") or parts != 1:
            # TIFF keeps the lights in its description, a multi-part EXR on
            # any part: the reader knows where to look
            return False
        if spec.getattribute("worldToCamera") is None:
            return False  # the full path says that reshadowing needs a camera
        text = spec.getattribute("reshadow:lights")
        if text is None:
            continue
        if not isinstance(text, str) or text.strip() not in ("", "[]"):
            return False  # lights, or something for the reader to judge
    return True


def _say(op, message: str) -> None:
    """A -v message: what the command did not do, and why."""
    if op.ctx.verbose:
        op.ctx.print(f"reshadow: {op.name} : {message}")


def _require_view(a, b):
    from reshadow.camera import require_same_view

    require_same_view(
        a.require_camera("reshadowing"),
        b.require_camera("reshadowing"),
        (a.name, b.name),
    )


#: Knobs of applying a shadow, which a shadow map does not do.
_NOT_FOR_MAPS = ("strength", "double", "mutual")


# --------------------------------------------------------------------------
# --reshadow


@command(
    "--reshadow",
    ninputs=2,
    section=_SECTION,
    help="Shadow A and B (the top two images, A first read) by each other; pops "
    "both and pushes both reshadowed, A then B. quality= is a preset; each "
    "modifier given replaces the preset's value",
    options=_shadow_options(),
)
def _reshadow(op, a_img, b_img):
    names = f"{a_img.name}, {b_img.name}"
    settings = _settings(op)  # the modifiers are checked whatever the files
    if _unlit_files(op, (a_img, b_img)):
        # Nothing to cast: the files stay unread for the composite to stream
        _say(op, f"no lights in {names} or the modifiers: passed through unchanged")
        return a_img, b_img
    b_img.start_depth()  # read while the engine loads and A is read
    from reshadow.shadows.engine import reshadow_pair

    a, b = a_img.depth(), b_img.depth()
    _require_view(a, b)
    lights, replaced, added = _lights(op, (a, b))
    if not (lights if lights is not None else a.lights or b.lights):
        _say(op, f"no lights in {names} or the modifiers: passed through unchanged")
        return a_img, b_img
    if not a.has_depth.any():
        _say(op, f"{a_img.name} has no depth: it casts no shadow on {b_img.name}")
    if settings.mutual and not b.has_depth.any():
        _say(op, f"{b_img.name} has no depth: it casts no shadow on {a_img.name}")
    a2, b2 = reshadow_pair(a, b, settings=settings, lights=lights)
    out = []
    for img, res in ((a_img, a2), (b_img, b2)):
        if res is img.depth():
            if replaced is None and not added:
                out.append(img)  # unchanged: keeps its file and formats
                continue
            from dataclasses import replace

            res = replace(res)  # the modifiers' lights on a copy, not the input
        res = _with_lights(res, replaced, added)
        out.append(
            Image(depth=res, name=f"reshadow({img.name})", max_pixels=img.max_pixels)
        )
    return tuple(out)


# --------------------------------------------------------------------------
# --shadowmap


@command(
    "--shadowmap",
    ninputs=2,
    section=_SECTION,
    help="Replace a receiver and a caster (the top two images, receiver first "
    "read) by the shadow map the caster casts on the receiver: channel "
    "'shadowmap', 1 lit .. 0 shadowed (1 where the receiver has no depth), "
    "lights weighted by their share; quality= and the knobs as for --reshadow",
    options=_shadow_options(
        skip=_NOT_FOR_MAPS,
        more=(Option("perlight", bool, False, "one channel shadowmap.<i> per light"),),
    ),
)
def _shadowmap(op, recv_img, cast_img):
    import numpy as np

    from reshadow.shadows.engine import cast_shadow_maps
    from reshadow.shadows.lights import light_shares

    cast_img.start_depth()  # read while the receiver is
    recv, caster = recv_img.depth(), cast_img.depth()
    _require_view(recv, caster)
    settings = _settings(op)
    lights, _, _ = _lights(op, (recv, caster))
    if lights is None and not (recv.lights or caster.lights):
        _say(op, f"no lights in {recv_img.name}, {cast_img.name} or the modifiers")
    if not caster.has_depth.any():
        _say(op, f"{cast_img.name} has no depth: it casts no shadow")
    maps, used = cast_shadow_maps(recv, caster, settings=settings, lights=lights)
    maps = np.where(np.isfinite(maps), maps, 1.0).astype(np.float32)
    if op.options.get_bool("perlight"):
        names = [f"shadowmap.{i}" for i in range(len(used))]
        if not names:
            names, maps = ["shadowmap"], np.ones((1, *recv.shape), np.float32)
    else:
        names = ["shadowmap"]
        if used:
            share = light_shares(used).astype(np.float32)
            maps = (1.0 - np.tensordot(share, 1.0 - maps, axes=1))[None]
        else:
            maps = np.ones((1, *recv.shape), np.float32)
    # ImageBuf.set_pixels takes contiguous pixels only
    return _map_buf(recv_img, np.ascontiguousarray(np.moveaxis(maps, 0, -1)), names)


def _map_buf(like: Image, pixels, names):
    """A float ImageBuf of `pixels` (H, W, C) with `like`'s metadata."""
    o = oiio()
    h, w, c = pixels.shape
    spec = o.ImageSpec(w, h, c, o.FLOAT)
    spec.channelnames = tuple(names)
    # The camera matrices and lights: the map belongs to the receiver's view
    for attr in like.header().extra_attribs:
        spec.attribute(attr.name, attr.type, attr.value)
    buf = o.ImageBuf(spec)
    buf.set_pixels(o.ROI(0, w, 0, h, 0, 1, 0, c), pixels)
    return check_buf(buf, f"{like.name}: --shadowmap")


# --------------------------------------------------------------------------
# --reconstruct


class _MeshSpec:
    """What ``-o`` and ``--printinfo`` read of a mesh's "spec"."""

    def __init__(self, n_faces: int):
        self.width = self.height = self.nchannels = 0
        self.x = self.y = self.full_x = self.full_y = 0
        self.full_width = self.full_height = 0
        self.channelnames = ()
        self.channelformats = ()
        self.extra_attribs = []
        self.format = f"mesh of {n_faces} triangles"


class _MeshWriter:
    """Stands in for an ImageBuf where ``-o`` writes: exports the mesh."""

    def __init__(self, mesh):
        self.mesh = mesh
        self.has_error = False
        self._error = ""

    def spec(self):
        return _MeshSpec(len(self.mesh.faces))

    def set_write_format(self, formats) -> None:  # -d and :type= do not apply
        pass

    def geterror(self) -> str:
        return self._error

    def write(self, path, fileformat: str = "") -> bool:
        kind = (fileformat or str(path).rsplit(".", 1)[-1]).lower()
        if kind not in _MESH_FORMATS:
            self.has_error = True
            self._error = (
                f"a mesh (from --reconstruct) is written as "
                f"{', '.join('.' + f for f in _MESH_FORMATS)}, not .{kind}"
            )
            return False
        try:
            self.mesh.to_trimesh().export(str(path), file_type=kind)
        except (ValueError, OSError) as exc:
            self.has_error = True
            self._error = str(exc)
            return False
        return True


class MeshItem(Image):
    """A reconstructed mesh on the stack: only ``-o`` takes it (as a file).

    Parameters
    ----------
    mesh : reshadow.surface.Mesh
    name : str
    """

    def __init__(self, mesh, name: str):
        super().__init__(name=name)
        self.mesh = mesh
        self._writer = _MeshWriter(mesh)

    def write_to(self, path) -> None:
        """Write the mesh to `path` (format by extension), atomically."""
        self.mesh.export(path)

    def header(self):
        return self._writer.spec()

    @property
    def buf(self):
        return self._writer

    @property
    def is_direct_read(self) -> bool:  # -o: no pixel formats to carry over
        return True

    @property
    def channel_names(self) -> list[str]:
        return []

    @property
    def has_z(self) -> bool:
        return False

    def depth(self):
        raise CommandError(
            f"{self.name} is a mesh (from --reconstruct), not an image: write it "
            "with -o FILE.ply (or .obj, .glb)"
        )

    def __repr__(self) -> str:
        return f"MeshItem({self.name!r}, {len(self.mesh.faces)} faces)"


@command(
    "--reconstruct",
    ninputs=1,
    section=_SECTION,
    help="Replace the top image by its reconstructed visible surface (thesis "
    "4.1), a triangle mesh that the next -o writes as .ply, .obj, .glb/.gltf, "
    ".stl or .off (no image is pushed)",
    options=(
        Option(
            "back",
            "choice",
            "none",
            "close each segment's hidden back",
            choices=("none", "mirror", "slab", "auto"),
        ),
        Option(
            "extrapolate",
            bool,
            False,
            "extrapolated silhouette corners (thesis fig. 4.7)",
        ),
        Option("segment", bool, False, "reconstruct the depth segments apart"),
        Option(
            "world",
            bool,
            False,
            "write world coordinates (default: the contract's camera space)",
        ),
    ),  # fmt: skip
)
def _reconstruct(op, img):
    import numpy as np

    from reshadow.surface import Mesh, reconstruct

    image = img.depth()
    cam = image.require_camera("--reconstruct")
    labels = None
    if op.options.get_bool("segment") and image.has_depth.any():
        from segmentation import segment_for_reshadow

        labels = segment_for_reshadow(image)
    mesh = reconstruct(
        image.z,
        cam,
        extrapolate=op.options.get_bool("extrapolate"),
        labels=labels,
        back=op.options.get_str("back"),
    )
    if mesh.is_empty:
        _say(op, f"{img.name} has no depth: the mesh is empty")
    if op.options.get_bool("world"):
        v = np.asarray(cam.to_world(mesh.vertices), np.float64)
        # Camera space is left-handed: keep the faces outward in world space
        flip = np.linalg.det(cam.world_to_camera[:3, :3]) < 0
        mesh = Mesh(v, mesh.faces[:, ::-1] if flip else mesh.faces)
    _say(op, f"{len(mesh.faces)} triangles, {len(mesh.vertices)} vertices")
    return MeshItem(mesh, f"reconstruct({img.name})")
