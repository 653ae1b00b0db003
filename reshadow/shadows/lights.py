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
    "union_lights",
]

LightType = Literal["point", "directional", "sphere", "rect"]
_TYPES = ("point", "directional", "sphere", "rect")


def _vec(value, what: str) -> tuple[float, float, float]:
    try:
        v = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        raise LightError(f"{what} must be a list of 3 numbers, got {value!r}") from None
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise LightError(f"{what} must be 3 finite numbers, got {value!r}")
    return v  # type: ignore[return-value]


@dataclass(frozen=True)
class Light:
    """One light, in the space of the matrices it was read with.

    Parameters
    ----------
    type : {'point', 'directional', 'sphere', 'rect'}
    position : (3,) floats
        Point, sphere centre, or a corner of the rectangle.
    direction : (3,) floats
        Direction the light travels (directional lights).
    radius : float
        Sphere radius (sphere lights).
    u, v : (3,) floats
        Edge vectors of the rectangle (rect lights).
    color : (3,) floats
    intensity : float
    """

    type: LightType
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    direction: tuple[float, float, float] = (0.0, -1.0, 0.0)
    radius: float = 0.0
    u: tuple[float, float, float] = (0.0, 0.0, 0.0)
    v: tuple[float, float, float] = (0.0, 0.0, 0.0)
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    extra: dict = field(default_factory=dict, compare=False)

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
        known = {"type", "position", "direction", "radius", "u", "v"}
        known |= {"color", "intensity"}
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
        d["intensity"] = self.intensity
        d.update(self.extra)
        return d

    @property
    def is_area(self) -> bool:
        """True for lights with extent (soft shadows)."""
        return (self.type == "sphere" and self.radius > 0) or (
            self.type == "rect" and np.linalg.norm(np.cross(self.u, self.v)) > 0
        )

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
        return replace(
            self,
            position=point(self.position),
            direction=vector(self.direction),
            u=vector(self.u),
            v=vector(self.v),
            radius=self.radius * scale,
        )

    def sample_points(self, n: int, *, seed: int = 0) -> np.ndarray:
        """`n` stratified sample points on the light, shape (n, 3).

        Point and directional lights return their single position `n` times.
        Sphere lights are sampled over the sphere's volume projected as a disc
        would be ambiguous per receiver, so the sphere's surface is sampled
        uniformly (Fibonacci lattice, deterministic); rect lights on a
        jittered grid with a fixed seed, so results are repeatable.
        """
        if n < 1:
            raise ValueError(f"`samples` must be >= 1, got {n}")
        pos = np.asarray(self.position, np.float64)
        if not self.is_area or n == 1:
            if self.type == "rect":
                pos = pos + 0.5 * (np.asarray(self.u) + np.asarray(self.v))
            return np.repeat(pos[None], n, axis=0)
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
    if text is None or str(text).strip() == "":
        return []
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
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
    shares.
    """
    p = np.array([light.power for light in lights], np.float64)
    if p.size == 0:
        return p
    total = p.sum()
    return p / total if total > 0 else np.full(p.size, 1.0 / p.size)


def _same_light(a: Light, b: Light) -> bool:
    da, db = a.to_dict(), b.to_dict()
    if da.keys() != db.keys():
        return False
    for k, va in da.items():
        vb = db[k]
        if isinstance(va, (list, tuple, float, int)) and not isinstance(va, bool):
            x, y = np.asarray(va, float), np.asarray(vb, float)
            if x.shape != y.shape or not np.allclose(x, y, rtol=1e-6, atol=1e-9):
                return False
        elif va != vb:
            return False
    return True


def union_lights(*groups) -> list[Light]:
    """The lights of all `groups` (camera space), each distinct light once."""
    out: list[Light] = []
    for group in groups:
        for light in group:
            if not any(_same_light(light, o) for o in out):
                out.append(light)
    return out
