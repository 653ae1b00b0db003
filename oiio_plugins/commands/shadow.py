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

from .._options import CommandError
from .._registry import command
from .._runtime import Image, check_buf, oiio

_SECTION = "Shadows"

_BACKS = ("none", "mirror", "slab", "auto")
_HIDDEN = ("none", "extend")
_DOUBLES = ("channel", "selfmap", "none")
_FILTERS = ("weighted", "box", "gaussian", "bilateral", "none")
_MESH_FORMATS = ("ply", "obj", "glb", "gltf", "stl", "off")

_COMMON_HELP = (
    "filter=none|weighted|box|gaussian|bilateral; samples: rays per area light; "
    "light= adds and lights= replaces lights (JSON object or array, world space "
    "of the first input); back=auto|mirror|slab|none completes each caster's "
    "hidden back; segment=1 reconstructs the regions of segmentation."
    "segment_for_reshadow (or the segment.id channel) separately"
)


# --------------------------------------------------------------------------
# modifiers


def _choice(op, name: str, default: str, choices) -> str:
    value = op.options.get_str(name, default)
    if value not in choices:
        raise CommandError(
            f"Invalid value {value!r} for modifier {name!r} "
            f"(expected one of {', '.join(choices)})"
        )
    return value


def _raw_json(token: str, name: str) -> str | None:
    """The text of modifier `name` when it is an unquoted JSON value.

    oiiotool's grammar ends an unquoted value at the next ``:``, which JSON
    is full of; a value that starts with ``{`` or ``[`` runs to its matching
    bracket instead (brackets inside JSON strings do not count).
    """
    key = f":{name}="
    start = token.find(key)
    if start < 0:
        return None
    i = start + len(key)
    if i >= len(token) or token[i] not in "{[":
        return None
    depth, in_str, esc = 0, False, False
    for j in range(i, len(token)):
        c = token[j]
        if in_str:
            if esc:
                esc = False
            elif c == "\\":
                esc = True
            elif c == '"':
                in_str = False
        elif c == '"':
            in_str = True
        elif c in "{[":
            depth += 1
        elif c in "}]":
            depth -= 1
            if depth == 0:
                return token[i : j + 1]
    return token[i:]  # unbalanced: json.loads says where


def _json_lights(op, name: str, camera):
    """Lights of modifier `name` in camera space; None when not given."""
    import json

    from reshadow.lights import lights_from_json

    text = _raw_json(op.token, name)
    if text is None:
        text = op.options.get_str(name)
    if text is None:
        return None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CommandError(
            f"Invalid value {text!r} for modifier {name!r} (expected a JSON light "
            f"object or array: {exc})"
        ) from None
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
    from reshadow.reshade import union_lights

    if replaced is None:
        base = union_lights(*(im.camera_lights() for im in images))
    else:
        base = replaced
    return union_lights(base, added), replaced, added


def _with_lights(image, replaced, added):
    """`image` with the lights that lit it, in its own world space."""
    import numpy as np

    from reshadow.reshade import union_lights

    if replaced is None and not added:
        return image
    to_world = np.linalg.inv(image.camera.world_to_camera)
    own = [] if replaced is None else [lt.transformed(to_world) for lt in replaced]
    more = [lt.transformed(to_world) for lt in added]
    base = image.lights if replaced is None else own
    image.lights = union_lights(base, more)
    return image


def _labels(op, image, default: bool):
    """Region labels of a caster for ``segment=1``; None when off or empty."""
    if not op.options.get_bool("segment", default) or not image.has_depth.any():
        return None
    from segmentation import segment_for_reshadow

    return segment_for_reshadow(image)


def _common(op, *, filter_default: str) -> dict:
    opts = op.options
    width = opts.get_int("width", 1)
    samples = opts.get_int("samples", 1)
    if width < 1:
        raise CommandError(
            f"Invalid value {width} for modifier 'width' (expected >= 1)"
        )
    if samples < 1:
        raise CommandError(
            f"Invalid value {samples} for modifier 'samples' (expected >= 1)"
        )
    return dict(
        filter=_choice(op, "filter", filter_default, _FILTERS),
        width=width,
        samples=samples,
        back=_choice(op, "back", "auto", _BACKS),
        engine=opts.get_str("engine", "auto"),
        extrapolate=opts.get_bool("extrapolate", False),
    )


#: Backend and cost knobs of --reshadow, by type (reshadow.shadow_methods).
_INT_KNOBS = (
    "density",
    "receiver_density",
    "supersample",
    "resolution",
    "pcf",
    "steps",
)
_FLOAT_KNOBS = ("decimate", "bias", "thickness", "edge_threshold")


def _method_options(op) -> dict:
    """quality=, method= and the knobs actually given (none: exact rays)."""
    from reshadow.presets import QUALITIES

    opts, out = op.options, {}
    if "quality" in opts:
        out["quality"] = _choice(op, "quality", "default", tuple(QUALITIES))
    if "method" in opts:
        method = _choice(
            op, "method", "raycast", ("raycast", "shadowmap", "screenspace")
        )
        if method != "raycast":
            out["method"] = method
    for name in _INT_KNOBS:
        if name in opts:
            out[name] = opts.get_int(name, 0)
    for name in _FLOAT_KNOBS:
        if name in opts:
            out[name] = opts.get_float(name, 0.0)
    return out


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


# --------------------------------------------------------------------------
# --reshadow


@command(
    "--reshadow",
    ninputs=2,
    section=_SECTION,
    help="Shadow A and B (the top two images, A first read) by each other; "
    "pops both and pushes both reshadowed, A then B "
    "(options: mutual=1, strength=0.5, filter=box, width=1, samples=1, "
    "light=, lights=, back=auto, double=channel, engine=auto, extrapolate=0, "
    "segment=1, hidden=extend, quality=, method=raycast, density=, "
    "receiver_density=, supersample=, resolution=, bias=, pcf=, steps=, "
    "thickness=) "
    "quality=draft|default|final: a measured preset; method=raycast|shadowmap|"
    "screenspace: the shadow backend, with its knobs; "
    "mutual=0 shadows B only; strength: fraction of "
    "the colour a full shadow removes; double=channel|selfmap|none: the remedy "
    "against shadowing twice; hidden=extend|none: continue each caster region "
    "behind the nearer regions that hide part of it; " + _COMMON_HELP,
)
def _reshadow(op, a_img, b_img):
    from reshadow.reshade import reshadow_pair

    a, b = a_img.depth(), b_img.depth()
    _require_view(a, b)
    kw = _common(op, filter_default="box")
    strength = op.options.get_float("strength", 0.5)
    if not 0.0 <= strength <= 1.0:
        raise CommandError(
            f"Invalid value {strength} for modifier 'strength' (expected 0..1)"
        )
    mutual = op.options.get_bool("mutual", True)
    double = _choice(op, "double", "channel", _DOUBLES)
    # hidden=extend by default: examples/reshadow_accuracy.py measures it
    # within 0.001 of none on every example scene with segmentation
    # (occluding 0.988 both, yard_1080p 0.955 vs 0.956) and better where the
    # segmentation misses an occlusion (occluding unsegmented: 0.795 vs 0.735)
    hidden = _choice(op, "hidden", "extend", _HIDDEN)
    lights, replaced, added = _lights(op, (a, b))
    names = f"{a_img.name}, {b_img.name}"
    if not (lights if lights is not None else a.lights or b.lights):
        _say(op, f"no lights in {names} or the modifiers: passed through unchanged")
        return a_img, b_img
    if not a.has_depth.any():
        _say(op, f"{a_img.name} has no depth: it casts no shadow on {b_img.name}")
    if mutual and not b.has_depth.any():
        _say(op, f"{b_img.name} has no depth: it casts no shadow on {a_img.name}")
    extra = _method_options(op)
    a2, b2 = reshadow_pair(
        a,
        b,
        mutual=mutual,
        strength=strength,
        double=double,
        lights=lights,
        labels_a=_labels(op, a, True),
        labels_b=_labels(op, b, True) if mutual else None,
        **({} if extra else {"hidden": hidden}),
        **kw,
        **extra,
    )
    out = []
    for img, res in ((a_img, a2), (b_img, b2)):
        if res is img.depth():
            out.append(img)  # unchanged: keeps its file and formats
            continue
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
    "lights weighted by their share; perlight=1: one channel shadowmap.<i> per "
    "light (options: filter=none, width=1, samples=1, light=, lights=, back=auto, "
    "engine=auto, extrapolate=0, segment=1, perlight=0, quality=, method=raycast, "
    "density=, receiver_density=, supersample=, resolution=, bias=, pcf=, "
    "steps=, thickness=) quality= and method= as for --reshadow; " + _COMMON_HELP,
)
def _shadowmap(op, recv_img, cast_img):
    import numpy as np

    from reshadow.lights import light_shares
    from reshadow.reshade import cast_shadow_maps

    recv, caster = recv_img.depth(), cast_img.depth()
    _require_view(recv, caster)
    kw = _common(op, filter_default="none")
    lights, _, _ = _lights(op, (recv, caster))
    if lights is None and not (recv.lights or caster.lights):
        _say(op, f"no lights in {recv_img.name}, {cast_img.name} or the modifiers")
    if not caster.has_depth.any():
        _say(op, f"{cast_img.name} has no depth: it casts no shadow")
    maps, used = cast_shadow_maps(
        recv,
        caster,
        lights=lights,
        labels=_labels(op, caster, True),
        **kw,
        **_method_options(op),
    )
    maps = np.where(np.isfinite(maps), maps, 1.0).astype(np.float32)
    if op.options.get_bool("perlight", False):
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
    return _map_buf(recv_img, np.moveaxis(maps, 0, -1), names)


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
    ".stl or .off (no image is pushed) "
    "(options: back=none, extrapolate=0, segment=0, world=0) back=auto|mirror|"
    "slab closes each segment's hidden back; segment=1 keeps regions apart; "
    "world=1 writes world coordinates (default: the contract's camera space)",
)
def _reconstruct(op, img):
    import numpy as np

    from reshadow.surface import Mesh, reconstruct

    image = img.depth()
    cam = image.require_camera("--reconstruct")
    mesh = reconstruct(
        image.z,
        cam,
        extrapolate=op.options.get_bool("extrapolate", False),
        labels=_labels(op, image, False),
        back=_choice(op, "back", "none", _BACKS),
    )
    if mesh.is_empty:
        _say(op, f"{img.name} has no depth: the mesh is empty")
    if op.options.get_bool("world", False):
        v = np.asarray(cam.to_world(mesh.vertices), np.float64)
        # Camera space is left-handed: keep the faces outward in world space
        flip = np.linalg.det(cam.world_to_camera[:3, :3]) < 0
        mesh = Mesh(v, mesh.faces[:, ::-1] if flip else mesh.faces)
    _say(op, f"{len(mesh.faces)} triangles, {len(mesh.vertices)} vertices")
    return MeshItem(mesh, f"reconstruct({img.name})")
