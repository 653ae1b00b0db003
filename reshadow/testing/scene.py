"""Scenes for the reference renderer: TOML files of camera, lights and objects.

A scene file is read with :mod:`tomllib`. Its tables are::

    description = "free text"            # optional
    ambient = 0.2                        # float or [r, g, b]; default 0.1
    shading = "lambert"                  # or "flat"; default "lambert"

    [camera]
    eye = [0, 3, 9]
    target = [0, 0.5, 0]
    up = [0, 1, 0]                       # default [0, 1, 0]
    fov = 45                             # horizontal, degrees
    width = 320
    height = 240
    sampling = "center"                  # or "corner"
    depth = "planar"                     # or "ray"

    [[lights]]                           # the contract's light objects,
    type = "point"                       # world space
    position = [2.5, 7, 5]
    color = [1, 1, 1]
    intensity = 1.0
    samples = 16                         # area lights (sphere, rect) only

    [[objects]]
    name = "ball"
    type = "sphere"                      # sphere | box | plane | quad | mesh
    center = [0, 1, 0]
    radius = 1
    color = [0.8, 0.3, 0.2]              # diffuse albedo
    layer = "ball"                       # default: the object's name
    rotate_per_frame = [0, 15, 0]        # optional, degrees (see [animation])

    [animation]
    frames = 24

Object geometry, by type (all in world space):

* ``sphere``: ``center``, ``radius``.
* ``box``: ``center``, ``size`` (a number or three edge lengths), optional
  ``rotation``.
* ``plane``: ``point``, ``normal``; infinite unless ``size`` (a number or
  ``[w, h]``) makes it a rectangle centred on ``point``, with its first edge
  along ``axis`` (projected into the plane; default: world x, or world z for
  planes facing along x); optional ``rotation`` about ``point``.
* ``quad``: ``corner``, edge vectors ``u`` and ``v`` (a parallelogram);
  optional ``rotation`` about its centre.
* ``mesh``: ``mesh = "file.obj"`` (OBJ, PLY, glTF ... anything
  :func:`trimesh.load` reads; relative to the scene file), or inline
  ``vertices`` and ``faces``; then ``scale`` (number or three), ``rotation``,
  ``translate`` and ``transform`` (a 4x4 row-vector matrix, ``p' = p @ M``, as
  the contract's matrices), applied in that order.

Rotations are ``[rx, ry, rz]`` degrees about the world x, y and z axes,
applied in that order (``R = Rz @ Ry @ Rx`` for column vectors). A box, plane
or quad ``rotation`` turns it about its own centre (the plane's ``point``); a
mesh's turns it about the origin of its file's coordinates, before
``translate``. Animation turns objects about their pivot: the sphere's or
box's centre, the plane's point, the quad's centre or the mesh's bounding-box
centre, unless ``pivot`` names another point.

Animation: frame ``k`` turns each object by ``k * rotate_per_frame`` (the same
rotation convention, about its pivot) and moves it by ``k * move_per_frame``,
starting from the file's pose (frame 0); see :meth:`Scene.at_frame`.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..camera import Camera
from ..shadows.lights import Light, LightError

__all__ = [
    "DEFAULT_SCENE",
    "EXAMPLE_SCENES",
    "Scene",
    "SceneError",
    "SceneObject",
    "default_scene",
    "load_scene",
    "rotation_matrix",
]

#: The embedded default scene (a ball over a plane, one point light).
DEFAULT_SCENE = Path(__file__).parent / "data" / "ball_over_plane.toml"

#: The example scenes of the source tree (absent in an installed package).
EXAMPLE_SCENES = Path(__file__).resolve().parents[2] / "examples" / "scenes"

_KINDS = ("sphere", "box", "plane", "quad", "mesh")
_COMMON = ("name", "type", "color", "layer", "rotate_per_frame", "move_per_frame")
_GEOMETRY_KEYS = {
    "sphere": ("center", "radius", "pivot"),
    "box": ("center", "size", "rotation", "pivot"),
    "plane": ("point", "normal", "size", "axis", "rotation", "pivot"),
    "quad": ("corner", "u", "v", "rotation", "pivot"),
    "mesh": (
        "mesh",
        "vertices",
        "faces",
        "scale",
        "rotation",
        "translate",
        "transform",
        "pivot",
    ),
}
_CAMERA_KEYS = ("eye", "target", "up", "fov", "width", "height", "sampling", "depth")
_TOP_KEYS = ("description", "camera", "lights", "objects", "ambient", "shading")
_TOP_KEYS += ("animation",)

#: Default shadow-ray samples of an area light without ``samples``.
DEFAULT_AREA_SAMPLES = 16


class SceneError(ValueError):
    """A scene description that is not valid (names the file and the key)."""


def rotation_matrix(degrees) -> np.ndarray:
    """Rotation by ``[rx, ry, rz]`` degrees about x, then y, then z.

    Returns
    -------
    R : ndarray of shape (3, 3)
        For column vectors (``p' = R @ p``); ``R = Rz @ Ry @ Rx``.
    """
    rx, ry, rz = (math.radians(float(a)) for a in degrees)
    cx, sx, cy, sy = math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry)
    cz, sz = math.cos(rz), math.sin(rz)
    mx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    my = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    mz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return mz @ my @ mx


@dataclass(frozen=True)
class SceneObject:
    """One object of a scene, with its geometry resolved to world space.

    Parameters
    ----------
    name : str
    type : {'sphere', 'box', 'plane', 'quad', 'mesh'}
    color : (3,) floats
        Diffuse albedo.
    layer : str
    geometry : dict of str to ndarray
        World-space geometry: sphere ``center``, ``radius``; box ``center``,
        ``half`` (half edge lengths), ``axes`` (3x3, rows are the box's local
        x, y, z in world space); infinite plane ``point``, ``normal``; quad
        and finite plane ``corner``, ``u``, ``v``; mesh ``vertices`` (V, 3),
        ``faces`` (F, 3).
    pivot : (3,) floats
        Centre of the object's rotations.
    rotate_per_frame, move_per_frame : (3,) floats
        Animation, degrees and scene units per frame.
    """

    name: str
    type: str
    color: tuple[float, float, float]
    layer: str
    geometry: dict = field(compare=False)
    pivot: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotate_per_frame: tuple[float, float, float] = (0.0, 0.0, 0.0)
    move_per_frame: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def is_infinite(self) -> bool:
        """True for an infinite plane (no tessellation covers it)."""
        return self.type == "plane" and "normal" in self.geometry

    @property
    def is_animated(self) -> bool:
        """True when the object moves from frame to frame."""
        return any(self.rotate_per_frame) or any(self.move_per_frame)

    def moved(self, rotation: np.ndarray, translation) -> SceneObject:
        """This object turned by `rotation` (3x3) about its pivot, then moved."""
        rot = np.asarray(rotation, np.float64)
        piv = np.asarray(self.pivot, np.float64)
        move = np.asarray(translation, np.float64)
        g = self.geometry

        def point(p):
            return (np.asarray(p) - piv) @ rot.T + piv + move

        def vector(v):
            return np.asarray(v) @ rot.T

        new: dict = dict(g)
        if self.type == "sphere":
            new["center"] = point(g["center"])
        elif self.type == "box":
            new["center"] = point(g["center"])
            new["axes"] = vector(g["axes"])
        elif "normal" in g:
            new["point"] = point(g["point"])
            new["normal"] = vector(g["normal"])
        elif self.type in ("quad", "plane"):
            new["corner"] = point(g["corner"])
            new["u"], new["v"] = vector(g["u"]), vector(g["v"])
        else:
            new["vertices"] = point(g["vertices"])
        pivot = tuple(float(x) for x in piv + move)
        return replace(self, geometry=new, pivot=pivot)

    def to_trimesh(self, *, subdivisions: int = 4, extent: float = 1e3):
        """The object as one :class:`trimesh.Trimesh` in world space.

        Parameters
        ----------
        subdivisions : int
            Icosphere subdivisions of a sphere (4: 5120 faces).
        extent : float
            Half-size of the square that stands in for an infinite plane.
        """
        import trimesh

        g = self.geometry
        if self.type == "sphere":
            m = trimesh.creation.icosphere(subdivisions=subdivisions)
            return trimesh.Trimesh(
                m.vertices * float(g["radius"]) + g["center"], m.faces, process=False
            )
        if self.type == "box":
            m = trimesh.creation.box(extents=2 * np.asarray(g["half"]))
            v = m.vertices @ g["axes"] + g["center"]
            return trimesh.Trimesh(v, m.faces, process=False)
        if self.is_infinite:
            n = np.asarray(g["normal"])
            e1 = _default_axis(n)
            e2 = np.cross(n, e1)
            corner = g["point"] - extent * (e1 + e2)
            u, v = 2 * extent * e1, 2 * extent * e2
        elif self.type in ("quad", "plane"):
            corner, u, v = g["corner"], g["u"], g["v"]
        else:
            return trimesh.Trimesh(g["vertices"], g["faces"], process=False)
        verts = np.array([corner, corner + u, corner + u + v, corner + v])
        return trimesh.Trimesh(verts, [[0, 1, 2], [0, 2, 3]], process=False)


@dataclass(frozen=True)
class Scene:
    """A scene: camera, world-space lights, objects, ambient light, shading.

    Parameters
    ----------
    camera : Camera
    lights : list of Light
        World space, as the contract stores them.
    objects : list of SceneObject
        Object id ``k`` (the renderer's ``id`` channel) is ``objects[k - 1]``.
    ambient : (3,) floats
        Ambient light, multiplied by each object's albedo.
    shading : {'lambert', 'flat'}
    light_samples : tuple of int
        Shadow-ray samples per light (1 for point and directional lights).
    frames : int
        Frames of the animation (1 when the scene does not move).
    frame : int
        The frame this scene is posed at.
    camera_spec : dict or None
        The look-at parameters of the camera, to rebuild it at another size.
    source : str or None
        File the scene came from, for messages.
    base_dir : Path or None
        Directory that relative mesh paths were resolved against.
    """

    camera: Camera
    lights: list[Light] = field(default_factory=list)
    objects: list[SceneObject] = field(default_factory=list)
    ambient: tuple[float, float, float] = (0.1, 0.1, 0.1)
    shading: str = "lambert"
    light_samples: tuple[int, ...] = ()
    frames: int = 1
    frame: int = 0
    camera_spec: dict | None = field(default=None, compare=False)
    source: str | None = None
    base_dir: Path | None = field(default=None, compare=False)
    _base: Any = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        if self.shading not in ("lambert", "flat"):
            raise SceneError(
                f"{self.name}: `shading` must be one of 'lambert', 'flat', "
                f"got {self.shading!r}"
            )
        samples = tuple(self.light_samples)
        if len(samples) != len(self.lights):
            samples = tuple(
                DEFAULT_AREA_SAMPLES if light.is_area else 1 for light in self.lights
            )
        object.__setattr__(self, "light_samples", samples)
        object.__setattr__(self, "lights", list(self.lights))
        object.__setattr__(self, "objects", list(self.objects))

    @property
    def name(self) -> str:
        """The source file, or '<scene>'."""
        return self.source or "<scene>"

    @property
    def layers(self) -> list[str]:
        """Layer names in the order of their first object."""
        return list(dict.fromkeys(o.layer for o in self.objects))

    def object_ids(self, layers=None) -> list[int]:
        """1-based ids of the objects in `layers` (all when None).

        Raises
        ------
        ValueError
            If a named layer has no object.
        """
        if layers is None:
            return list(range(1, len(self.objects) + 1))
        if isinstance(layers, str):
            layers = [layers]
        layers = list(layers)
        unknown = [name for name in layers if name not in self.layers]
        if unknown:
            raise SceneError(
                f"{self.name}: no layer {unknown[0]!r}; the scene has "
                f"{', '.join(map(repr, self.layers)) or 'no layers'}"
            )
        return [i + 1 for i, o in enumerate(self.objects) if o.layer in layers]

    def at_frame(self, frame: int) -> Scene:
        """The scene posed at animation frame `frame` (0 = the file's pose).

        Frame ``k`` turns every object by ``k * rotate_per_frame`` degrees
        about its pivot and moves it by ``k * move_per_frame``.
        """
        frame = int(frame)
        base = self._base if self._base is not None else self
        if frame == base.frame:
            return replace(base, camera=self.camera, camera_spec=self.camera_spec)
        objs = [
            o.moved(
                rotation_matrix(frame * np.asarray(o.rotate_per_frame)),
                frame * np.asarray(o.move_per_frame),
            )
            if o.is_animated
            else o
            for o in base.objects
        ]
        return replace(
            base,
            camera=self.camera,
            camera_spec=self.camera_spec,
            objects=objs,
            frame=frame,
            _base=base,
        )

    def with_camera(
        self,
        *,
        width: int | None = None,
        height: int | None = None,
        sampling: str | None = None,
        depth: str | None = None,
    ) -> Scene:
        """The scene with another image size, sampling or depth convention.

        Giving only `width` or only `height` keeps the aspect ratio. A look-at
        camera keeps its horizontal field of view; a camera given as matrices
        keeps its projection (:meth:`Camera.with_size`).
        """
        cam = self.camera
        if width is None and height is None:
            w, h = cam.width, cam.height
        elif height is None:
            w, h = int(width), max(1, round(int(width) * cam.height / cam.width))
        elif width is None:
            h, w = int(height), max(1, round(int(height) * cam.width / cam.height))
        else:
            w, h = int(width), int(height)
        sampling = cam.sampling if sampling is None else sampling
        depth = cam.depth if depth is None else depth
        if (w, h, sampling, depth) == (cam.width, cam.height, cam.sampling, cam.depth):
            return self
        if w < 1 or h < 1:
            raise ValueError(f"image size must be positive, got {w}x{h}")
        spec = self.camera_spec
        if spec is not None:
            cam = Camera.look_at(
                spec["eye"],
                spec["target"],
                spec["up"],
                fov=spec["fov"],
                width=w,
                height=h,
                sampling=sampling,
                depth=depth,
            )
        else:
            cam = replace(cam.with_size(w, h), sampling=sampling, depth=depth)
        return replace(self, camera=cam)

    def meshes(self, *, subdivisions: int = 4, extent: float = 1e3) -> list:
        """Every object as a :class:`trimesh.Trimesh`, in scene order."""
        return [
            o.to_trimesh(subdivisions=subdivisions, extent=extent) for o in self.objects
        ]


def default_scene() -> Scene:
    """The embedded default scene (:data:`DEFAULT_SCENE`)."""
    return load_scene(DEFAULT_SCENE)


# ---------------------------------------------------------------------------
# parsing


class _Ctx:
    """Where in which file a value came from, for error messages."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, where: str, msg: str):
        raise SceneError(f"{self.source}: {where}: {msg}")

    def table(self, value, where: str) -> dict:
        if not isinstance(value, dict):
            self.fail(where, f"must be a table, got {value!r}")
        return value

    def keys(self, d: dict, allowed, where: str):
        for key in d:
            if key not in allowed:
                self.fail(
                    where,
                    f"unknown key {key!r} (expected one of {', '.join(allowed)})",
                )

    def vec(self, value, where: str, n: int = 3) -> np.ndarray:
        if isinstance(value, bool) or not isinstance(value, (list, tuple)):
            self.fail(where, f"must be a list of {n} numbers, got {value!r}")
        try:
            v = np.array([float(x) for x in value if not isinstance(x, bool)])
        except (TypeError, ValueError):
            self.fail(where, f"must be a list of {n} numbers, got {value!r}")
        if v.shape != (n,) or not np.all(np.isfinite(v)):
            self.fail(where, f"must be {n} finite numbers, got {value!r}")
        return v

    def num(self, value, where: str, *, positive=False, nonneg=False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(where, f"must be a number, got {value!r}")
        v = float(value)
        if not math.isfinite(v):
            self.fail(where, f"must be finite, got {value!r}")
        if positive and not v > 0:
            self.fail(where, f"must be > 0, got {value!r}")
        if nonneg and v < 0:
            self.fail(where, f"must be >= 0, got {value!r}")
        return v

    def integer(self, value, where: str, *, minimum: int = 1) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(where, f"must be an integer, got {value!r}")
        if value < minimum:
            self.fail(where, f"must be >= {minimum}, got {value!r}")
        return int(value)

    def scalar_or_vec(self, value, where: str, n: int = 3, **kw) -> np.ndarray:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return np.full(n, self.num(value, where, **kw))
        v = self.vec(value, where, n)
        if kw.get("positive") and not np.all(v > 0):
            self.fail(where, f"must be > 0, got {value!r}")
        if kw.get("nonneg") and not np.all(v >= 0):
            self.fail(where, f"must be >= 0, got {value!r}")
        return v

    def choice(self, value, where: str, choices) -> str:
        if value not in choices:
            self.fail(
                where,
                f"must be one of {', '.join(map(repr, choices))}, got {value!r}",
            )
        return value

    def unit(self, value, where: str) -> np.ndarray:
        v = self.vec(value, where)
        n = np.linalg.norm(v)
        if not n > 0:
            self.fail(where, "must not be the zero vector")
        return v / n


def load_scene(scene, *, base_dir=None) -> Scene:
    """Read a scene from a TOML file, TOML text or a dict.

    Parameters
    ----------
    scene : str, path-like or dict
        A path to a ``.toml`` file, the TOML text itself (a string that is not
        an existing file and contains ``=`` or a newline), or the parsed
        tables as a dict. A :class:`Scene` is returned unchanged.
    base_dir : path-like, optional
        Directory for relative mesh paths. If None, the scene file's
        directory (the working directory for text and dicts).

    Returns
    -------
    Scene

    Raises
    ------
    SceneError (a ValueError)
        Naming the file and the key, when the scene is not valid.
    FileNotFoundError
        If `scene` names a file that does not exist.
    """
    if isinstance(scene, Scene):
        return scene
    if isinstance(scene, dict):
        data, source, here = scene, "<dict>", Path.cwd()
    elif isinstance(scene, (str, os.PathLike)):
        text_like = isinstance(scene, str) and ("\n" in scene or "=" in scene)
        if text_like and not _is_file(scene):
            source, here = "<string>", Path.cwd()
            try:
                data = tomllib.loads(scene)
            except tomllib.TOMLDecodeError as exc:
                raise SceneError(f"{source}: not valid TOML ({exc})") from None
        else:
            path = Path(scene)
            if not path.is_file():
                raise FileNotFoundError(f"scene file {str(path)!r} does not exist")
            source, here = str(path), path.resolve().parent
            try:
                data = tomllib.loads(path.read_text(encoding="utf-8"))
            except tomllib.TOMLDecodeError as exc:
                raise SceneError(f"{source}: not valid TOML ({exc})") from None
            except UnicodeDecodeError as exc:
                raise SceneError(f"{source}: not UTF-8 text ({exc})") from None
    else:
        raise TypeError(
            f"`scene` must be a path, TOML text, a dict or a Scene, "
            f"got {type(scene).__name__}"
        )
    here = Path(base_dir) if base_dir is not None else here
    return _parse(data, _Ctx(source), here)


def _is_file(s: str) -> bool:
    try:
        return Path(s).is_file()
    except (OSError, ValueError):
        return False


def _parse(data: dict, ctx: _Ctx, here: Path) -> Scene:
    ctx.keys(data, _TOP_KEYS, "scene")
    if "camera" not in data:
        ctx.fail("scene", "needs a [camera] table")
    camera, spec = _parse_camera(ctx.table(data["camera"], "camera"), ctx)

    ambient = np.full(3, 0.1)
    if "ambient" in data:
        ambient = ctx.scalar_or_vec(data["ambient"], "ambient", nonneg=True)
    shading = ctx.choice(data.get("shading", "lambert"), "shading", ("lambert", "flat"))

    raw_lights = data.get("lights", [])
    if not isinstance(raw_lights, list):
        ctx.fail("lights", "must be an array of tables ([[lights]])")
    lights, samples = [], []
    for i, d in enumerate(raw_lights):
        where = f"lights[{i}]"
        d = dict(ctx.table(d, where))
        n = d.pop("samples", None)
        try:
            light = Light.from_dict(d, where)
        except LightError as exc:
            raise SceneError(f"{ctx.source}: {exc}") from None
        if light.extra:
            ctx.fail(where, f"unknown key {next(iter(light.extra))!r}")
        if n is None:
            n = DEFAULT_AREA_SAMPLES if light.is_area else 1
        n = ctx.integer(n, f"{where}.samples")
        lights.append(light)
        samples.append(n if light.is_area else 1)

    raw_objects = data.get("objects", [])
    if not isinstance(raw_objects, list):
        ctx.fail("objects", "must be an array of tables ([[objects]])")
    objects = []
    for i, d in enumerate(raw_objects):
        objects.append(_parse_object(ctx.table(d, f"objects[{i}]"), i, ctx, here))
    names = [o.name for o in objects]
    for i, n in enumerate(names):
        if n in names[:i]:
            ctx.fail(f"objects[{i}].name", f"{n!r} is used by another object")

    frames = 1
    if "animation" in data:
        anim = ctx.table(data["animation"], "animation")
        ctx.keys(anim, ("frames",), "animation")
        frames = ctx.integer(anim.get("frames", 1), "animation.frames")

    return Scene(
        camera=camera,
        lights=lights,
        objects=objects,
        ambient=tuple(float(x) for x in ambient),
        shading=shading,
        light_samples=tuple(samples),
        frames=frames,
        camera_spec=spec,
        source=ctx.source,
        base_dir=here,
    )


def _parse_camera(d: dict, ctx: _Ctx):
    ctx.keys(d, _CAMERA_KEYS, "camera")
    for key in ("eye", "target", "fov", "width", "height"):
        if key not in d:
            ctx.fail("camera", f"needs '{key}'")
    spec = {
        "eye": ctx.vec(d["eye"], "camera.eye"),
        "target": ctx.vec(d["target"], "camera.target"),
        "up": ctx.vec(d.get("up", [0, 1, 0]), "camera.up"),
        "fov": ctx.num(d["fov"], "camera.fov", positive=True),
    }
    if not spec["fov"] < 180:
        ctx.fail("camera.fov", f"must be below 180 degrees, got {d['fov']!r}")
    width = ctx.integer(d["width"], "camera.width")
    height = ctx.integer(d["height"], "camera.height")
    sampling = ctx.choice(
        d.get("sampling", "center"), "camera.sampling", ("center", "corner")
    )
    depth = ctx.choice(d.get("depth", "planar"), "camera.depth", ("planar", "ray"))
    try:
        cam = Camera.look_at(
            spec["eye"],
            spec["target"],
            spec["up"],
            fov=spec["fov"],
            width=width,
            height=height,
            sampling=sampling,
            depth=depth,
        )
    except ValueError as exc:
        raise SceneError(f"{ctx.source}: camera: {exc}") from None
    return cam, spec


def _default_axis(normal: np.ndarray) -> np.ndarray:
    """A unit vector in the plane of `normal`: world x, or z if x is too close."""
    ref = np.array([1.0, 0, 0]) if abs(normal[0]) < 0.9 else np.array([0, 0, 1.0])
    e1 = ref - (ref @ normal) * normal
    return e1 / np.linalg.norm(e1)


def _parse_object(d: dict, i: int, ctx: _Ctx, here: Path) -> SceneObject:
    name = d.get("name", f"object{i + 1}")
    if not isinstance(name, str) or not name:
        ctx.fail(f"objects[{i}].name", f"must be a non-empty string, got {name!r}")
    where = f"objects[{i}] ({name!r})"
    kind = d.get("type", "mesh" if "mesh" in d else None)
    if kind is None:
        ctx.fail(where, f"needs 'type' (one of {', '.join(_KINDS)})")
    kind = ctx.choice(kind, f"{where}.type", _KINDS)
    ctx.keys(d, _COMMON + _GEOMETRY_KEYS[kind], where)

    color = ctx.scalar_or_vec(d.get("color", 0.8), f"{where}.color", nonneg=True)
    layer = d.get("layer", name)
    if not isinstance(layer, str) or not layer:
        ctx.fail(f"{where}.layer", f"must be a non-empty string, got {layer!r}")
    rpf = ctx.vec(d.get("rotate_per_frame", [0, 0, 0]), f"{where}.rotate_per_frame")
    mpf = ctx.vec(d.get("move_per_frame", [0, 0, 0]), f"{where}.move_per_frame")

    def need(key):
        if key not in d:
            ctx.fail(where, f"{kind} needs '{key}'")
        return d[key]

    rot = np.eye(3)
    if "rotation" in d:
        rot = rotation_matrix(ctx.vec(d["rotation"], f"{where}.rotation"))
    g: dict = {}
    if kind == "sphere":
        g["center"] = ctx.vec(need("center"), f"{where}.center")
        g["radius"] = ctx.num(need("radius"), f"{where}.radius", positive=True)
        pivot = g["center"]
    elif kind == "box":
        g["center"] = ctx.vec(need("center"), f"{where}.center")
        g["half"] = 0.5 * ctx.scalar_or_vec(
            need("size"), f"{where}.size", positive=True
        )
        # Rows are the box's local axes in world space (row-vector convention)
        g["axes"] = rot.T.copy()
        pivot = g["center"]
    elif kind == "plane":
        point = ctx.vec(need("point"), f"{where}.point")
        normal = ctx.unit(need("normal"), f"{where}.normal")
        pivot = point
        if "size" in d:
            wh = ctx.scalar_or_vec(d["size"], f"{where}.size", 2, positive=True)
            if "axis" in d:
                a = ctx.unit(d["axis"], f"{where}.axis")
                a = a - (a @ normal) * normal
                if not np.linalg.norm(a) > 1e-9:
                    ctx.fail(f"{where}.axis", "must not be parallel to the normal")
                e1 = a / np.linalg.norm(a)
            else:
                e1 = _default_axis(normal)
            e2 = np.cross(normal, e1)
            u, v = wh[0] * e1, wh[1] * e2
            g["corner"], g["u"], g["v"] = point - 0.5 * (u + v), u, v
        else:
            g["point"], g["normal"] = point, normal
    elif kind == "quad":
        g["corner"] = ctx.vec(need("corner"), f"{where}.corner")
        g["u"] = ctx.vec(need("u"), f"{where}.u")
        g["v"] = ctx.vec(need("v"), f"{where}.v")
        if not np.linalg.norm(np.cross(g["u"], g["v"])) > 0:
            ctx.fail(where, "`u` and `v` must span a parallelogram (not parallel)")
        pivot = g["corner"] + 0.5 * (g["u"] + g["v"])
    else:
        g["vertices"], g["faces"] = _parse_mesh(d, where, ctx, here)
        pivot = 0.5 * (g["vertices"].min(axis=0) + g["vertices"].max(axis=0))

    obj = SceneObject(
        name=name,
        type=kind,
        color=tuple(float(x) for x in color),
        layer=layer,
        geometry=g,
        pivot=tuple(float(x) for x in pivot),
        rotate_per_frame=tuple(float(x) for x in rpf),
        move_per_frame=tuple(float(x) for x in mpf),
    )
    if kind in ("plane", "quad") and "rotation" in d:
        # Turn the parsed pose about its centre (a box carries it in its axes)
        obj = obj.moved(rot, np.zeros(3))
    if "pivot" in d:
        obj = replace(
            obj, pivot=tuple(float(x) for x in ctx.vec(d["pivot"], f"{where}.pivot"))
        )
    return obj


def _parse_mesh(d: dict, where: str, ctx: _Ctx, here: Path):
    if "mesh" in d:
        if "vertices" in d or "faces" in d:
            ctx.fail(where, "give either 'mesh' or 'vertices' and 'faces', not both")
        if not isinstance(d["mesh"], str):
            ctx.fail(f"{where}.mesh", f"must be a file name, got {d['mesh']!r}")
        path = Path(d["mesh"])
        path = path if path.is_absolute() else here / path
        if not path.is_file():
            ctx.fail(f"{where}.mesh", f"file {str(path)!r} does not exist")
        import trimesh

        try:
            m = trimesh.load(str(path), force="mesh", process=False)
        except Exception as exc:  # trimesh raises many types for bad files
            ctx.fail(f"{where}.mesh", f"cannot read {str(path)!r} ({exc})")
        verts = np.asarray(m.vertices, np.float64)
        faces = np.asarray(m.faces, np.int64)
    else:
        if "vertices" not in d or "faces" not in d:
            ctx.fail(where, "mesh needs 'mesh' (a file) or 'vertices' and 'faces'")
        try:
            verts = np.asarray(d["vertices"], np.float64)
            faces = np.asarray(d["faces"])
        except (TypeError, ValueError):
            ctx.fail(where, "'vertices' and 'faces' must be lists of 3-lists")
        if faces.size and not np.issubdtype(faces.dtype, np.integer):
            ctx.fail(f"{where}.faces", "must hold integer vertex indices")
        faces = faces.astype(np.int64)
    if verts.ndim != 2 or verts.shape[1] != 3 or len(verts) == 0:
        ctx.fail(where, f"mesh vertices must have shape (V, 3), got {verts.shape}")
    if not np.all(np.isfinite(verts)):
        ctx.fail(where, "mesh vertices must be finite")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        ctx.fail(where, f"mesh faces must have shape (F, 3), got {faces.shape}")
    if faces.min() < 0 or faces.max() >= len(verts):
        ctx.fail(where, f"mesh faces index vertices outside 0..{len(verts) - 1}")
    # Object-to-world transform: scale, rotation, translation, then matrix
    if "scale" in d:
        verts = verts * ctx.scalar_or_vec(d["scale"], f"{where}.scale", positive=True)
    if "rotation" in d:
        verts = verts @ rotation_matrix(ctx.vec(d["rotation"], f"{where}.rotation")).T
    if "translate" in d:
        verts = verts + ctx.vec(d["translate"], f"{where}.translate")
    if "transform" in d:
        try:
            m = np.asarray(d["transform"], np.float64).reshape(4, 4)
        except (TypeError, ValueError):
            ctx.fail(f"{where}.transform", "must be a 4x4 matrix (16 numbers)")
        if not np.all(np.isfinite(m)):
            ctx.fail(f"{where}.transform", "must be finite")
        h = verts @ m[:3] + m[3]
        if not np.all(np.abs(h[:, 3]) > 0):
            ctx.fail(f"{where}.transform", "sends vertices to infinity")
        verts = h[:, :3] / h[:, 3:4]
    return verts, faces
