"""Lights of the contract's ``reshadow:lights`` attribute.

Lights are stored in the file's world space; :meth:`Light.transformed` carries
them into the shared camera space through the file's own ``worldToCamera``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from ..errors import LightError

__all__ = [
    "Light",
    "LightError",
    "lights_from_json",
    "lights_to_json",
    "light_shares",
    "shadowing_lights",
    "union_lights",
]

LightType = Literal["point", "directional", "sphere", "rect", "dome"]
_TYPES = ("point", "directional", "sphere", "rect", "dome")

#: Light types without a position or direction to cast shadow rays to: a
#: dome's occlusion is sampled over each receiver's hemisphere instead
#: (:mod:`reshadow.shadows.dome`).
UNSHADOWED_TYPES = ("dome",)

_IDENTITY3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def _vec(value, what: str) -> tuple[float, float, float]:
    try:
        v = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        raise LightError(f"{what} must be a list of 3 numbers, got {value!r}") from None
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise LightError(f"{what} must be 3 finite numbers, got {value!r}")
    return v  # type: ignore[return-value]


def _mat3(value, what: str) -> tuple:
    try:
        m = np.asarray(value, np.float64)
    except (TypeError, ValueError):
        m = np.zeros(0)
    if m.shape != (3, 3) or not np.isfinite(m).all():
        raise LightError(f"{what} must be 3 rows of 3 finite numbers, got {value!r}")
    return tuple(tuple(float(x) for x in row) for row in m)


@dataclass(frozen=True)
class Light:
    """One light, in the space of the matrices it was read with.

    Parameters
    ----------
    type : {'point', 'directional', 'sphere', 'rect', 'dome'}
        A ``dome`` is light from every direction (an environment or sky):
        ``intensity x color`` is its radiance. It has no geometry: the
        backends cast no rays to it (see :func:`shadowing_lights`); the
        engine darkens by the part of it the other layer hides
        (:mod:`reshadow.shadows.dome`).
    position : (3,) floats
        Point, sphere centre, or a corner of the rectangle.
    direction : (3,) floats
        Direction the light travels (directional lights).
    radius : float
        Sphere radius (sphere lights).
    u, v : (3,) floats
        Edge vectors of the rectangle (rect lights).
    color : (3,) floats
    intensity : float or None
        The contract's intensity (its radiometry:
        :mod:`reshadow.shadows.radiometry`). None (the default): not given;
        the attribute then reads 1.0 (the contract's default) and
        :attr:`intensity_given` is False, so that the shadow engine knows
        whether lights of several kinds can be weighed against each other.
    name : str, optional
        The light's name, which names its light group (the contract's
        ``name``; see :mod:`reshadow.io.lightgroups`).
    texture : str, optional
        Dome lights: the lat-long image that multiplies the radiance (JSON key
        ``texture``), as given (USD stages: an absolute path).
    world_to_light : 3x3 floats
        Dome lights: the rotation from the space of the light's matrices to
        the texture's own frame (row vectors, ``d_light = d @ world_to_light``;
        JSON key ``worldToLight``, written when it is not the identity), in
        which the lat-long mapping is the one of the renderer that wrote it
        (UsdLux: OpenEXR's, +y the pole). :meth:`transformed` keeps it
        pointing the same way.
    extra : dict
        Any other keys of the JSON object, written back unchanged.
    intensity_given : bool or None
        Whether the intensity was given; None (the default): whether
        `intensity` is not None. Kept by :func:`dataclasses.replace`; not
        compared (a light given intensity 1 equals one given none).
    """

    type: LightType
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    direction: tuple[float, float, float] = (0.0, -1.0, 0.0)
    radius: float = 0.0
    u: tuple[float, float, float] = (0.0, 0.0, 0.0)
    v: tuple[float, float, float] = (0.0, 0.0, 0.0)
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    intensity: float | None = None
    name: str | None = None
    texture: str | None = None
    world_to_light: tuple = _IDENTITY3
    extra: dict = field(default_factory=dict, compare=False)
    intensity_given: bool | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        # Frozen: the derived values are set once, here. Every reader of
        # `intensity` gets a number (the contract's default 1 when not given)
        given = self.intensity is not None
        if self.intensity_given is None:
            object.__setattr__(self, "intensity_given", given)
        elif not self.intensity_given and given and self.intensity != 1.0:
            # replace(light, intensity=5.0) of a light without one: an
            # intensity other than the contract's default is one given
            object.__setattr__(self, "intensity_given", True)
        if not given:
            object.__setattr__(self, "intensity", 1.0)

    @classmethod
    def from_dict(cls, d: dict, where: str = "light") -> Light:
        """Build a light from one element of the contract's JSON array."""
        if not isinstance(d, dict):
            raise LightError(f"{where} must be a JSON object, got {d!r}")
        kind = d.get("type")
        if kind not in _TYPES:
            raise LightError(
                f"{where} has type {kind!r}; expected one of {', '.join(_TYPES)}"
            )
        kw: dict = {"type": kind}
        need = {
            "point": ("position",),
            "directional": ("direction",),
            "sphere": ("position", "radius"),
            "rect": ("position", "u", "v"),
            "dome": (),
        }[kind]
        for key in need:
            if key not in d:
                raise LightError(f"{where} ({kind}) needs '{key}'")
        for key in ("position", "direction", "u", "v", "color"):
            if key in d:
                kw[key] = _vec(d[key], f"{where}.{key}")
        for key in ("radius", "intensity"):
            if key in d:
                try:
                    kw[key] = float(d[key])
                except (TypeError, ValueError):
                    raise LightError(
                        f"{where}.{key} must be a number, got {d[key]!r}"
                    ) from None
                if not math.isfinite(kw[key]) or kw[key] < 0:
                    raise LightError(f"{where}.{key} must be finite and >= 0")
        if kind == "directional" and not np.linalg.norm(kw["direction"]) > 0:
            raise LightError(f"{where}.direction must not be zero")
        for key in ("name", "texture") if kind == "dome" else ("name",):
            if d.get(key) is not None:
                if not isinstance(d[key], str):
                    raise LightError(f"{where}.{key} must be a string, got {d[key]!r}")
                kw[key] = d[key]
        if kind == "dome" and "worldToLight" in d:
            kw["world_to_light"] = _mat3(d["worldToLight"], f"{where}.worldToLight")
        known = {"type", "position", "direction", "radius", "u", "v"}
        known |= {"color", "intensity", "name"}
        if kind == "dome":
            known |= {"texture", "worldToLight"}
        kw["extra"] = {k: val for k, val in d.items() if k not in known}
        return cls(**kw)

    def to_dict(self) -> dict:
        """The contract's JSON object for this light."""
        d: dict = {"type": self.type}
        if self.type in ("point", "sphere", "rect"):
            d["position"] = list(self.position)
        if self.type == "directional":
            d["direction"] = list(self.direction)
        if self.type == "sphere":
            d["radius"] = self.radius
        if self.type == "rect":
            d["u"], d["v"] = list(self.u), list(self.v)
        d["color"] = list(self.color)
        if self.intensity_given:
            d["intensity"] = self.intensity
        if self.name is not None:
            d["name"] = self.name
        if self.type == "dome":
            if self.texture is not None:
                d["texture"] = self.texture
            if not np.allclose(self.world_to_light, _IDENTITY3, atol=1e-12):
                d["worldToLight"] = [list(row) for row in self.world_to_light]
        d.update(self.extra)
        return d

    @property
    def is_area(self) -> bool:
        """True for lights with extent (soft shadows)."""
        return (self.type == "sphere" and self.radius > 0) or (
            self.type == "rect" and np.linalg.norm(np.cross(self.u, self.v)) > 0
        )

    @property
    def casts_shadows(self) -> bool:
        """False for dome lights, to which the backends cast no rays (the
        engine samples their occlusion itself: :mod:`reshadow.shadows.dome`)."""
        return self.type not in UNSHADOWED_TYPES

    @property
    def power(self) -> float:
        """Intensity times mean colour: the light's share of the lighting."""
        return self.intensity * float(np.mean(self.color))

    def transformed(self, m) -> Light:
        """This light carried through the 4x4 row-vector matrix `m`."""
        m = np.asarray(m, np.float64).reshape(4, 4)

        def point(p):
            h = np.append(np.asarray(p, np.float64), 1.0) @ m
            return tuple(float(x) for x in h[:3] / h[3])

        def vector(p):
            return tuple(float(x) for x in np.asarray(p, np.float64) @ m[:3, :3])

        scale = abs(np.linalg.det(m[:3, :3])) ** (1 / 3)
        wtl = self.world_to_light
        if self.type == "dome":
            # The texture's frame turns with the space: directions d' = d @ M
            # (up to scale), so the new world-to-light is Q^-1 @ old, Q the
            # orthogonal factor of M (exact for rotations, mirrors and
            # uniform scale)
            w, _, vt = np.linalg.svd(m[:3, :3])
            rot = (w @ vt).T @ np.asarray(wtl, np.float64)
            wtl = tuple(tuple(float(x) for x in row) for row in rot)
        u, v = vector(self.u), vector(self.v)
        if np.linalg.det(m[:3, :3]) < 0:
            # A mirror (a camera frame of the other handedness) turns u x v
            # round: swapped, the edges span the same rectangle and -(u x v)
            # is still the side it emits to
            u, v = v, u
        return replace(
            self,
            position=point(self.position),
            direction=vector(self.direction),
            u=u,
            v=v,
            radius=self.radius * scale,
            world_to_light=wtl,
        )

    @property
    def centre(self) -> np.ndarray:
        """(3,) float64: the light's centre (a rect light's middle, the
        position of the others)."""
        pos = np.asarray(self.position, np.float64)
        if self.type == "rect":
            u, v = np.asarray(self.u, np.float64), np.asarray(self.v, np.float64)
            return pos + 0.5 * (u + v)
        return pos

    def sample_points(self, n: int, *, seed: int = 0) -> np.ndarray:
        """`n` stratified sample points on the light, shape (n, 3).

        Point and directional lights return their single position `n` times
        (dome lights, which have none, the origin).
        Sphere lights are sampled over the sphere's volume projected as a disc
        would be ambiguous per receiver, so the sphere's surface is sampled
        uniformly (Fibonacci lattice, deterministic); rect lights on a
        jittered grid with a fixed seed, so results are repeatable.
        """
        if n < 1:
            raise ValueError(f"`samples` must be >= 1, got {n}")
        from .._budget import check_memory

        check_memory(24.0 * n, f"samples={n}")  # n points of 3 float64
        pos = np.asarray(self.position, np.float64)
        if not self.is_area or n == 1:
            return np.repeat(self.centre[None], n, axis=0)
        if self.type == "sphere":
            # Fibonacci sphere: evenly spread, no clumping, deterministic
            i = np.arange(n) + 0.5
            phi = np.arccos(1 - 2 * i / n)
            theta = math.pi * (1 + 5**0.5) * i
            d = np.stack(
                [np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)],
                axis=-1,
            )
            return pos + self.radius * d
        k = int(math.ceil(math.sqrt(n)))
        rng = np.random.default_rng(seed)
        g = (np.arange(k * k) % k + rng.random(k * k)) / k
        h = (np.arange(k * k) // k + rng.random(k * k)) / k
        uv = np.stack([g, h], axis=-1)[:n]
        return pos + uv[:, :1] * np.asarray(self.u) + uv[:, 1:] * np.asarray(self.v)


def lights_from_json(
    text: str | None, *, source: str = "reshadow:lights"
) -> list[Light]:
    """Parse the contract's ``reshadow:lights`` JSON array.

    Raises
    ------
    LightError
        Naming `source` and what is wrong, when the text is not valid JSON or
        does not describe lights.
    """
    if text is None or (isinstance(text, str) and text.strip() == ""):
        return []
    if not isinstance(text, str):
        shown = repr(text) if len(repr(text)) <= 60 else repr(text)[:57] + "..."
        raise LightError(
            f"{source}: reshadow:lights must be a JSON array of lights (text), "
            f"got {type(text).__name__} {shown}"
        )
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise LightError(
            f"{source}: reshadow:lights is not valid JSON ({exc})"
        ) from None
    if isinstance(data, dict):
        data = [data]
    if not isinstance(data, list):
        raise LightError(f"{source}: reshadow:lights must be a JSON array of lights")
    try:
        return [Light.from_dict(d, f"light {i}") for i, d in enumerate(data)]
    except LightError as exc:
        raise LightError(f"{source}: {exc}") from None


def lights_to_json(lights) -> str:
    """The contract's JSON array for `lights`."""
    return json.dumps([light.to_dict() for light in lights])


def light_shares(lights) -> np.ndarray:
    """Each light's share of the total light, from intensity and colour.

    Used when applying shadow maps: a pixel shadowed from one of several
    lights loses only that light's share. Lights with zero total get equal
    shares. Lights that cast no shadow (domes: :attr:`Light.casts_shadows`)
    get none: the shares are those of the other lights alone, so that adding
    a dome changes nothing (all zeros when every light is a dome).
    """
    lights = list(lights)
    cast = np.array([light.casts_shadows for light in lights], bool)
    p = np.array([light.power for light in lights], np.float64)
    out = np.zeros(p.size)
    if not cast.any():
        return out
    p = p[cast]
    total = p.sum()
    out[cast] = p / total if total > 0 else np.full(p.size, 1.0 / p.size)
    return out


def shadowing_lights(lights) -> list[Light]:
    """The lights of `lights` the backends cast rays to: all but the domes."""
    return [light for light in lights if light.casts_shadows]


def _compared(light: Light) -> dict:
    """The light's JSON object with its intensity, given or not (1 then):
    what :func:`union_lights` compares."""
    return replace(light, intensity_given=True).to_dict()


def _close(x: np.ndarray, y: np.ndarray) -> bool:
    """``np.allclose(x, y, rtol=_SAME_RTOL, atol=_SAME_ATOL)``, without its
    overhead (it dominates merging thousands of lights)."""
    with np.errstate(invalid="ignore", over="ignore"):
        near = np.abs(x - y) <= _SAME_ATOL + _SAME_RTOL * np.abs(y)
    finite = np.isfinite(x) & np.isfinite(y)
    return bool(np.all(np.where(finite, near, x == y)))


def _same_light(a: Light, b: Light) -> bool:
    """Whether `a` and `b` are one light: equal but for a name that only one
    of them carries (two names that differ are two lights, two groups)."""
    if a.name is not None and b.name is not None and a.name != b.name:
        return False
    da, db = _compared(a), _compared(b)
    da.pop("name", None)
    db.pop("name", None)
    if da.keys() != db.keys():
        return False
    for k, va in da.items():
        vb = db[k]
        if isinstance(va, (list, tuple, float, int)) and not isinstance(va, bool):
            x, y = np.asarray(va, float), np.asarray(vb, float)
            if x.shape != y.shape or not _close(x, y):
                return False
        elif va != vb:
            return False
    return True


#: The tolerance of :func:`_same_light` (``np.allclose``'s, per number).
_SAME_RTOL, _SAME_ATOL = 1e-6, 1e-9
#: Grid cells of :func:`union_lights`, in units of the tolerance: wider cells
#: put a light in two cells of a coordinate less often, but let more lights
#: that are near without being the same be compared.
_CELL = 64.0


def _light_key(light: Light):
    """``(signature, numbers)``: what must be equal, and what must be close.

    The signature holds the type, the keys and every value that is not a
    number (unhashable ones as a placeholder: :func:`_same_light` decides);
    the numbers are every numeric value, flattened, in key order.
    """
    d = _compared(light)
    d.pop("name", None)
    sig: list = [tuple(d)]
    numbers: list[float] = []
    for value in d.values():
        if isinstance(value, (list, tuple, float, int)) and not isinstance(value, bool):
            try:
                arr = np.asarray(value, float)
            except (TypeError, ValueError):
                sig.append("<unhashable>")
                continue
            sig.append(arr.shape)
            numbers.extend(arr.ravel().tolist())
        else:
            try:
                hash(value)
            except TypeError:
                value = "<unhashable>"
            sig.append(value)
    return tuple(sig), np.asarray(numbers, float)


def _cells(x: np.ndarray, step: np.ndarray, spread: bool) -> list[tuple]:
    """The grid cells of the point `x` (cell width ``_CELL * step``).

    With `spread`, every cell that a point within `step` of `x` (per
    coordinate) falls in, with a margin for rounding: one or two per
    coordinate, since a cell is wider than ``4 * step``.
    """
    width = _CELL * step
    if not spread:
        return [tuple(np.floor(x / width).tolist())]
    lo = np.floor((x - 2 * step) / width)
    hi = np.floor((x + 2 * step) / width)
    cells: list[tuple] = [()]
    for a, b in zip(lo.tolist(), hi.tolist(), strict=True):
        cells = [c + (a,) for c in cells] + (
            [c + (b,) for c in cells] if b != a else []
        )
    return cells


def union_lights(*groups) -> list[Light]:
    """The lights of all `groups` (camera space), each distinct light once.

    A light that one group names and another does not is one light, which
    keeps the name. Lights are the same as :func:`_same_light` says; each is
    compared only with the lights in its cell of a grid as wide as a few
    tolerances, so that thousands of lights merge in linear time.
    """
    lights = [light for group in groups for light in group]
    keys = [_light_key(light) for light in lights]
    # Per signature and coordinate, the largest tolerance any pair can have
    steps: dict = {}
    for sig, x in keys:
        big = np.where(np.isfinite(x), np.abs(x), 0.0)
        steps[sig] = big if sig not in steps else np.maximum(steps[sig], big)
    steps = {sig: _SAME_ATOL + _SAME_RTOL * big for sig, big in steps.items()}
    out: list[Light] = []
    grid: dict = {}
    for light, (sig, x) in zip(lights, keys, strict=True):
        if np.isnan(x).any():  # NaN is close to nothing: a light of its own
            out.append(light)
            continue
        x = np.where(np.isfinite(x), x, 0.0)  # +-inf: compared exactly below
        step = steps[sig]
        found = grid.get((sig, _cells(x, step, spread=False)[0]), ())
        for i in sorted(found):
            o = out[i]
            if _same_light(light, o):
                # One light: it keeps a name and a given intensity that
                # either copy has, whichever came first
                keep = {}
                if o.name is None and light.name is not None:
                    keep["name"] = light.name
                if light.intensity_given and not o.intensity_given:
                    keep["intensity_given"] = True
                if keep:
                    out[i] = replace(o, **keep)
                break
        else:
            out.append(light)
            for cell in _cells(x, step, spread=True):
                grid.setdefault((sig, cell), []).append(len(out) - 1)
    return out
