"""The shot's camera and lights from a USD stage (the contract's scene description).

:func:`read_shot` opens a stage with ``usd-core`` (the optional extra
``usd``; ``pxr`` is imported on the first call, never at module import) and
returns a :class:`Shot`: the contract :class:`~reshadow.camera.Camera` that
reproduces the stage's ``UsdGeomCamera`` for an image of a given size, and
its UsdLux lights as :class:`~reshadow.shadows.lights.Light`.

Conventions
-----------
* World space is the stage's own: its units and up axis are kept (the
  contract's world frame is arbitrary) and reported as
  :attr:`Shot.meters_per_unit` and :attr:`Shot.up_axis`.
* USD matrices act on row vectors, as the contract's do. A USD camera looks
  down its local -Z with +Y up in the image (right-handed); the contract's
  camera space is left-handed with +z forward, so the camera's local frame is
  mirrored in z: ``worldToCamera = inverse(cameraToWorld) @ diag(1, 1, -1)``.
* The horizontal aperture spans the image's width; the vertical field of view
  follows from the image's aspect ratio (square pixels), as USD conforms a
  camera to a render's aspect. Aperture offsets move the principal point.
  Focal length and apertures are in tenths of a scene unit (which matters only
  for orthographic cameras, whose apertures give the view's size).
* Light intensities follow the contract's radiometry from UsdLux's
  ``intensity x 2^exposure x color`` (times the colour temperature's RGB,
  normalized so that 6500 K is white, when ``enableColorTemperature`` is on):
  an area light of emitting area ``A`` and radiance ``L`` has the power
  ``pi L A`` (``pi L`` with ``inputs:normalize``, which divides the radiance
  by the area), and the contract's intensity of a point, sphere or rect light
  is that power over ``4 pi``. A light of zero area is read as normalized.
  A distant light gives the irradiance ``L`` when normalized, else ``L``
  times the cosine-weighted solid angle of its disc, ``pi sin^2(angle/2)``.
  A dome light's intensity is its radiance ``L`` (``inputs:normalize`` has no
  area to divide by); its ``inputs:texture:file`` becomes an absolute path
  (resolved by USD, else relative to the layer that authored it), and its
  orientation the light's ``world_to_light`` (for ``DomeLight_1`` with the
  pole on Z, ``poleAxis`` "Z" or "scene" on a Z-up stage, the texture's +y
  pole turned onto the light's +z).
* Each light is named after its light group (:attr:`Light.name`): its prim's
  name, or its parent Xform's where the Xform holds only the light.
"""

from __future__ import annotations

import logging
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..camera import Camera, perspective_matrix
from ..errors import SceneDescriptionError
from ..shadows.lights import Light

__all__ = ["SceneDescriptionError", "Shot", "read_shot", "load_usd"]

log = logging.getLogger(__name__)

#: USD's fallback colour temperature (D65), which UsdLux defines as white.
_WHITE_KELVIN = 6500.0


@dataclass(frozen=True)
class Shot:
    """The camera and lights of a shot, as a USD stage describes it.

    Parameters
    ----------
    camera : Camera
        The contract camera of an image of the requested size, in the stage's
        world space.
    lights : list of Light
        The stage's lights that the contract can express, in the same world
        space; each named after its light group (:attr:`Light.name`).
    meters_per_unit : float
        The stage's ``metersPerUnit`` (USD's fallback 0.01 where none is
        authored).
    up_axis : {'Y', 'Z'}
        The stage's ``upAxis``.
    camera_path : str
        The camera prim's path.
    path : str
        The stage's file.
    """

    camera: Camera
    lights: list[Light] = field(default_factory=list)
    meters_per_unit: float = 0.01
    up_axis: str = "Y"
    camera_path: str = ""
    path: str = ""


def load_usd() -> None:
    """Load USD's modules now (in the calling thread); ImportError if
    usd-core is missing."""
    _import_pxr()


def _import_pxr():
    try:
        from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdLux
    except ImportError as exc:
        raise ImportError(
            "reading a USD stage needs the optional dependency 'usd-core'; "
            "install with: pip install 'reshadow[usd]'"
        ) from exc
    return Gf, Sdf, Tf, Usd, UsdGeom, UsdLux


def read_shot(
    path,
    *,
    camera: str | None = None,
    time: float | None = None,
    width: int,
    height: int,
) -> Shot:
    """Read the camera and the lights of the shot a USD stage describes.

    Parameters
    ----------
    path : str or path-like
        A USD stage (``.usd``, ``.usda``, ``.usdc``, ``.usdz``).
    camera : str, optional
        Path of the camera prim. If None, the stage's only camera.
    time : float, optional
        Time code at which to evaluate transforms and attributes. If None,
        the earliest time that holds samples (``Usd.TimeCode.EarliestTime``),
        which for an unanimated stage is its default values.
    width, height : int
        Size of the image the camera renders, in pixels.

    Returns
    -------
    shot : Shot

    Raises
    ------
    SceneDescriptionError
        If the stage cannot be opened, has no camera, has several and
        `camera` is not given, or `camera` is not the path of a camera; the
        message names the file.
    ImportError
        If ``usd-core`` is not installed.
    ValueError
        If `width` or `height` is not positive.

    Warns
    -----
    UserWarning
        For each light the contract cannot express (cylinder, geometry,
        portal or plugin lights: skipped), or can only approximate (a disk
        light becomes a square rect of the same area; a spot cone is ignored),
        naming the prim.
    """
    Gf, Sdf, Tf, Usd, UsdGeom, UsdLux = _import_pxr()
    name = str(path)
    if int(width) < 1 or int(height) < 1:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    if not Path(name).is_file():
        raise SceneDescriptionError(f"{name}: no such USD file")
    try:
        stage = Usd.Stage.Open(name)
    except Tf.ErrorException as exc:
        first = str(exc).strip().splitlines()
        raise SceneDescriptionError(
            f"{name}: not a readable USD stage ({first[-1] if first else exc})"
        ) from None
    if stage is None:
        raise SceneDescriptionError(f"{name}: not a readable USD stage")
    tc = Usd.TimeCode.EarliestTime() if time is None else Usd.TimeCode(float(time))
    xforms = UsdGeom.XformCache(tc)

    cam_prim = _find_camera(stage, camera, name, Sdf, UsdGeom)
    gf_cam = UsdGeom.Camera(cam_prim).GetCamera(tc)
    cam = _contract_camera(gf_cam, int(width), int(height), name, cam_prim, Gf)

    up_axis = str(UsdGeom.GetStageUpAxis(stage))
    lights = []
    for prim in stage.Traverse():
        if not prim.HasAPI(UsdLux.LightAPI):
            continue
        if UsdGeom.Imageable(prim).ComputeVisibility(tc) == UsdGeom.Tokens.invisible:
            log.debug("%s: light %s is invisible: skipped", name, prim.GetPath())
            continue
        light = _light(prim, tc, xforms.GetLocalToWorldTransform(prim), UsdLux, up_axis)
        if light is not None:
            lights.append(light)
    return Shot(
        camera=cam,
        lights=lights,
        meters_per_unit=float(UsdGeom.GetStageMetersPerUnit(stage)),
        up_axis=up_axis,
        camera_path=str(cam_prim.GetPath()),
        path=name,
    )


def _find_camera(stage, camera, name, Sdf, UsdGeom):
    if camera is not None:
        if not Sdf.Path.IsValidPathString(str(camera)):
            raise SceneDescriptionError(f"{name}: {camera!r} is not a prim path")
        prim = stage.GetPrimAtPath(str(camera))
        if not prim.IsValid():
            raise SceneDescriptionError(f"{name}: no prim at {camera}")
        if not prim.IsA(UsdGeom.Camera):
            raise SceneDescriptionError(
                f"{name}: {camera} is a {prim.GetTypeName() or 'typeless'} prim, "
                "not a Camera"
            )
        return prim
    cams = [p for p in stage.Traverse() if p.IsA(UsdGeom.Camera)]
    if not cams:
        raise SceneDescriptionError(f"{name}: the stage has no camera")
    if len(cams) > 1:
        listed = ", ".join(str(p.GetPath()) for p in cams)
        raise SceneDescriptionError(
            f"{name}: the stage has {len(cams)} cameras ({listed}); "
            "choose one with camera=<path>"
        )
    return cams[0]


def _matrix(m) -> np.ndarray:
    return np.array([[m[i][j] for j in range(4)] for i in range(4)], np.float64)


def _contract_camera(gf_cam, width, height, name, prim, Gf) -> Camera:
    h_ap = float(gf_cam.horizontalAperture)
    if not h_ap > 0:
        raise SceneDescriptionError(
            f"{name}: camera {prim.GetPath()} has horizontalAperture {h_ap}"
        )
    # Vertical extent of the film that the image's aspect ratio gives
    v_ap = h_ap * height / width
    cx = 0.5 - float(gf_cam.horizontalApertureOffset) / h_ap
    cy = 0.5 + float(gf_cam.verticalApertureOffset) / v_ap
    cam_to_world = _matrix(gf_cam.transform)
    # USD camera local frame (-Z forward, right-handed) -> contract (+z forward)
    w2c = np.linalg.inv(cam_to_world) @ np.diag([1.0, 1.0, -1.0, 1.0])
    if gf_cam.projection == Gf.Camera.Perspective:
        focal = float(gf_cam.focalLength)
        if not focal > 0:
            raise SceneDescriptionError(
                f"{name}: camera {prim.GetPath()} has focalLength {focal}"
            )
        fov = math.degrees(2 * math.atan(h_ap / (2 * focal)))
        proj = perspective_matrix(fov, width, height, principal=(cx, cy))
    else:
        # Orthographic: the apertures (tenths of a scene unit) are the view's size
        proj = np.zeros((4, 4))
        proj[0, 0] = 10.0 / h_ap
        proj[1, 1] = -10.0 / v_ap
        proj[2, 2] = 1.0
        proj[3, 0], proj[3, 1], proj[3, 3] = cx, cy, 1.0
    return Camera(w2c, w2c @ proj, width, height, "center", "planar")


def _group_name(prim) -> str:
    """The light's group name: its prim's, or its parent Xform's when that
    Xform holds only the light (Blender's object, which names the group)."""
    parent = prim.GetParent()
    if (
        parent
        and not parent.IsPseudoRoot()
        and parent.GetTypeName() == "Xform"
        and len(parent.GetChildren()) == 1
    ):
        return parent.GetName()
    return prim.GetName()


def _get(attr, tc, default):
    value = attr.Get(tc) if attr else None
    return default if value is None else value


def _light(prim, tc, xform, UsdLux, up_axis="Y") -> Light | None:
    """One UsdLux light as a contract Light (None, with a warning, if it has
    no contract type)."""
    where = str(prim.GetPath())
    type_name = prim.GetTypeName()
    api = UsdLux.LightAPI(prim)
    scalar = float(_get(api.GetIntensityAttr(), tc, 1.0))
    scalar *= 2.0 ** float(_get(api.GetExposureAttr(), tc, 0.0))
    color = np.array(_get(api.GetColorAttr(), tc, (1.0, 1.0, 1.0)), np.float64)
    if _get(api.GetEnableColorTemperatureAttr(), tc, False):
        kelvin = float(_get(api.GetColorTemperatureAttr(), tc, _WHITE_KELVIN))
        color *= np.array(UsdLux.BlackbodyTemperatureAsRgb(kelvin), np.float64)
        color /= np.array(UsdLux.BlackbodyTemperatureAsRgb(_WHITE_KELVIN))
    normalize = bool(_get(api.GetNormalizeAttr(), tc, False))
    m = _matrix(xform)
    lin = m[:3, :3]

    def point(p):
        return tuple(float(x) for x in np.append(np.asarray(p, float), 1.0) @ m)[:3]

    def vector(v):
        return tuple(float(x) for x in np.asarray(v, np.float64) @ lin)

    def intensity(area: float) -> float:
        # power pi L A (pi L when normalized) over 4 pi
        return scalar * (1.0 if normalize or not area > 0 else area) / 4.0

    common = {"color": tuple(float(c) for c in color), "name": _group_name(prim)}
    if prim.IsA(UsdLux.SphereLight) or prim.IsA(UsdLux.DiskLight):
        _warn_shaping(prim, tc, where, UsdLux)

    if prim.IsA(UsdLux.SphereLight):
        light = UsdLux.SphereLight(prim)
        scale = abs(np.linalg.det(lin)) ** (1 / 3)
        radius = float(_get(light.GetRadiusAttr(), tc, 0.5)) * scale
        as_point = bool(_get(light.GetTreatAsPointAttr(), tc, False))
        i = intensity(4 * math.pi * radius**2)
        if as_point or not radius > 0:
            return Light("point", point((0, 0, 0)), intensity=i, **common)
        return Light("sphere", point((0, 0, 0)), radius=radius, intensity=i, **common)
    if prim.IsA(UsdLux.RectLight):
        light = UsdLux.RectLight(prim)
        w = float(_get(light.GetWidthAttr(), tc, 1.0))
        h = float(_get(light.GetHeightAttr(), tc, 1.0))
        return _rect(point, vector, w, h, intensity, common)
    if prim.IsA(UsdLux.DiskLight):
        r = float(_get(UsdLux.DiskLight(prim).GetRadiusAttr(), tc, 0.5))
        warnings.warn(
            f"{where}: the contract has no disk light; read as a square rect "
            "light of the same area",
            UserWarning,
            stacklevel=3,
        )
        side = r * math.sqrt(math.pi)
        return _rect(point, vector, side, side, intensity, common)
    if prim.IsA(UsdLux.DistantLight):
        angle = float(_get(UsdLux.DistantLight(prim).GetAngleAttr(), tc, 0.53))
        d = np.asarray(vector((0.0, 0.0, -1.0)))
        d /= np.linalg.norm(d)
        solid = math.pi * math.sin(math.radians(min(angle, 360.0)) / 2) ** 2
        e = scalar if normalize or not solid > 0 else scalar * solid
        return Light(
            "directional", direction=tuple(float(x) for x in d), intensity=e, **common
        )
    if type_name in ("DomeLight", "DomeLight_1"):
        return _dome(prim, tc, lin, scalar, common, UsdLux, up_axis)
    warnings.warn(
        f"{where}: {type_name} lights are not read yet (no contract Light type): "
        "skipped",
        UserWarning,
        stacklevel=3,
    )
    return None


#: Row-vector rotation taking a +y-pole frame (OpenEXR's lat-long) to a
#: +z-pole one: x stays, y -> z, z -> -y.
_Y_POLE_TO_Z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _dome(prim, tc, lin, radiance, common, UsdLux, up_axis) -> Light:
    """A DomeLight (or DomeLight_1) as a contract dome light."""
    is_1 = prim.GetTypeName() == "DomeLight_1"
    api = UsdLux.DomeLight_1(prim) if is_1 else UsdLux.DomeLight(prim)
    texture = _texture_path(api.GetTextureFileAttr(), tc)
    # Light-to-world rotation: the orthogonal factor of the prim's matrix
    w, _, vt = np.linalg.svd(lin)
    to_world = w @ vt
    if is_1:
        pole = str(_get(api.GetPoleAxisAttr(), tc, "scene"))
        if pole == "Z" or (pole == "scene" and up_axis == "Z"):
            to_world = _Y_POLE_TO_Z @ to_world
    return Light(
        "dome",
        intensity=radiance,
        texture=texture,
        world_to_light=tuple(tuple(float(x) for x in row) for row in to_world.T),
        **common,
    )


def _texture_path(attr, tc) -> str | None:
    """An asset attribute's file as an absolute path (None if unauthored).

    USD's resolved path where the file exists; else the authored path
    anchored at the directory of the layer that authored it.
    """
    asset = attr.Get(tc) if attr else None
    if asset is None or not asset.path:
        return None
    if asset.resolvedPath:
        return str(Path(asset.resolvedPath).resolve())
    raw = Path(asset.path)
    if raw.is_absolute():
        return str(raw)
    for spec in attr.GetPropertyStack(tc):
        layer = spec.layer
        if layer.realPath:
            return str((Path(layer.realPath).parent / raw).resolve())
    return str(raw.resolve())


def _rect(point, vector, w, h, intensity, common) -> Light:
    # Centred in the local XY plane, emitting along local -Z; u along X, v along Y
    u, v = vector((w, 0.0, 0.0)), vector((0.0, h, 0.0))
    area = float(np.linalg.norm(np.cross(u, v)))
    return Light(
        "rect",
        point((-w / 2, -h / 2, 0.0)),
        u=u,
        v=v,
        intensity=intensity(area),
        **common,
    )


def _warn_shaping(prim, tc, where, UsdLux) -> None:
    if not prim.HasAPI(UsdLux.ShapingAPI):
        return
    cone = UsdLux.ShapingAPI(prim).GetShapingConeAngleAttr()
    angle = _get(cone, tc, 180.0)
    if float(angle) < 180.0:
        warnings.warn(
            f"{where}: the light's cone (shaping:cone:angle {float(angle):g}) is "
            "ignored: the contract has no spot lights",
            UserWarning,
            stacklevel=4,
        )
