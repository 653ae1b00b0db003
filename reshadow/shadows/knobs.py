"""The shadow knobs, declared once as data (no heavy imports).

:data:`KNOBS` declares every knob of :class:`reshadow.shadows.ShadowSettings`:
its type, default (the ``default`` preset's value), bounds and help; the
command line's ``--reshadow`` / ``--shadowmap`` modifiers, the job file's
``[shadows]`` keys and the settings' validation are generated from it. This
module imports nothing heavy, so that the command line's start-up can read
it.
"""

from __future__ import annotations

from .ray import BACKENDS as _BACKENDS

__all__ = [
    "KNOBS",
    "Knob",
    "PRESETS",
    "QUALITIES",
    "SettingsError",
    "DEFAULTS",
    "SEGMENTS",
    "Segment",
    "THESIS_STRENGTH",
]

METHODS = ("raycast", "shadowmap", "screenspace")
FILTERS = ("weighted", "box", "gaussian", "bilateral", "none")
BACKS = ("none", "mirror", "slab", "auto")
HIDDEN = ("none", "extend")
DOUBLES = ("channel", "selfmap", "none")
#: Ray backends of the exact ray cast, from their registry.
ENGINES = ("auto", *_BACKENDS)
#: Where the casters' region labels come from: depth edges, Cryptomatte ids,
#: ids split by depth edges, 'both' where the image has Cryptomatte else
#: 'depth' (auto: measured best, segmentation.regions.AUTO_WITH_IDS), or no
#: segmentation.
SEGMENTS = ("auto", "depth", "ids", "both", "none")
#: The thesis' strength (its D = 0.5): what ``strength='auto'`` applies where
#: an image carries no light-group layers and a light gives no intensity.
THESIS_STRENGTH = 0.5
#: The values the boolean ``segment`` of old took, as text and as numbers
#: (True and False are 1 and 0 to Python): segmenting is 'auto'.
SEGMENT_ALIASES = {"1": "auto", "0": "none", 1: "auto", 0: "none"}


class Segment(str):
    """A ``segment`` value: one of :data:`SEGMENTS`, false only when 'none'.

    ``segment`` was a bool; its truth value still says whether segmentation
    runs, so ``if settings.segment:`` keeps its meaning.

    >>> bool(Segment("none")), bool(Segment("ids")), Segment("ids") == "ids"
    (False, True, True)
    """

    __slots__ = ()

    def __bool__(self) -> bool:
        return self != "none"

    def __reduce__(self):
        return Segment, (str(self),)


class SettingsError(ValueError):
    """Shadow settings that are out of range or cannot work together."""


class Knob:
    """The declaration of one shadow knob.

    Attributes
    ----------
    name : str
    kind : {'int', 'float', 'bool', 'choice'}
    help : str
        One line.
    choices : tuple of str
        For 'choice': the choices, then the text `aliases`; for an 'int' or
        'float', words accepted beside the numbers (``strength='auto'``).
    aliases : dict
        For a 'choice': old values (text, or the 0/1 of a former bool) ->
        the choice they stand for.
    lo, hi : float or None
        Inclusive bounds of a number.
    default
        The ``default`` preset's value; None: the backend's own default (a
        knob of every backend: derived from the images where it is used).
    method : str or None
        The backend whose own knob this is (None: every backend).
    """

    # A plain class, not a dataclass: the command line reads the knobs at
    # start-up, and dataclasses imports inspect (~10 ms)
    __slots__ = ("name", "kind", "default", "help", "choices", "lo", "hi", "method",
                 "aliases")  # fmt: skip

    def __init__(self, name, kind, default, help, choices=(), lo=None, hi=None,
                 method=None, aliases=None):  # fmt: skip
        self.name, self.kind, self.default, self.help = name, kind, default, help
        self.lo, self.hi, self.method = lo, hi, method
        #: Old spellings -> choice; the text ones are accepted choices too
        self.aliases = dict(aliases or {})
        extra = [a for a in self.aliases if isinstance(a, str) and a not in choices]
        self.choices = (*choices, *extra)

    def __repr__(self) -> str:
        return f"Knob({self.name!r}, {self.kind!r}, default={self.default!r})"

    def check(self, value):
        """`value` converted to the knob's type; SettingsError if invalid."""
        if self.kind == "choice":
            # An old spelling (the True/False, 1/0 of a knob that was a bool)
            if isinstance(value, (bool, int, str)) and value in self.aliases:
                value = self.aliases[value]
            if not isinstance(value, str) or value not in self.choices:
                raise SettingsError(
                    f"`{self.name}` must be one of "
                    f"{', '.join(repr(c) for c in self.choices)}, got {value!r}"
                )
            return value
        if self.kind == "bool":
            if not isinstance(value, (bool, int)) or value not in (0, 1):
                raise SettingsError(f"`{self.name}` must be a bool, got {value!r}")
            return bool(value)
        if isinstance(value, str) and value in self.choices:
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            words = "".join(f" or {c!r}" for c in self.choices)
            raise SettingsError(f"`{self.name}` must be a number{words}, got {value!r}")
        if self.kind == "int":
            if int(value) != value:
                raise SettingsError(f"`{self.name}` must be an integer, got {value!r}")
            value = int(value)
        else:
            value = float(value)
            if value != value:
                raise SettingsError(f"`{self.name}` must be a number, got nan")
        if (self.lo is not None and value < self.lo) or (
            self.hi is not None and value > self.hi
        ):
            raise SettingsError(
                f"`{self.name}` must be in [{_num(self.lo)}, {_num(self.hi)}], "
                f"got {value!r}"
            )
        return value


def _num(x) -> str:
    if x is None:
        return "..."
    return str(int(x)) if float(x).is_integer() else str(x)


#: Every knob, in the order help lists them. Backend knobs last.
KNOBS = (
    Knob("method", "choice", "raycast", "shadow backend: exact rays, "
         "light-space shadow maps, or a march through the caster's depth "
         "buffer", METHODS),
    Knob("samples", "int", 16, "shadow rays (or maps) per area light, and "
         "directions of a dome's sky per pixel",
         lo=1, hi=4096),
    Knob("density", "int", 1, "reconstruct the caster from every n-th pixel",
         lo=1, hi=64),
    Knob("sky_density", "int", None, "cast a dome's sky from every n-th "
         "receiver pixel and the depth and occlusion edges between (default: "
         "from the image's size, 4 to 8)", lo=1, hi=16),
    Knob("decimate", "float", 0.0, "then remove this fraction of the "
         "caster's triangles (needs fast-simplification)", lo=0.0, hi=0.99),
    Knob("supersample", "int", 1, "n x n receiver points per pixel "
         "(antialiased shadow edges)", lo=1, hi=16),
    Knob("antialias", "int", 3, "n x n receiver points in the pixels a "
         "shadow's edge crosses (1: one ray a pixel)", lo=1, hi=16),
    Knob("filter", "choice", "none", "shadow-map filter (thesis 5.2)",
         FILTERS),
    Knob("width", "int", 1, "filter half-width in pixels", lo=1, hi=64),
    Knob("back", "choice", "auto", "complete each caster segment's hidden "
         "back", BACKS),
    Knob("segment", "choice", "auto", "reconstruct each region of a caster "
         "apart: Canny depth edges (depth), Cryptomatte objects (ids), the "
         "objects split by depth edges (both), both where the image has "
         "Cryptomatte else depth (auto), or none (1/0 = auto/none); a "
         "segment.id channel wins",
         SEGMENTS, aliases=SEGMENT_ALIASES),
    Knob("hidden", "choice", "none", "continue each caster region behind the "
         "nearer regions that hide part of it", HIDDEN),
    Knob("strength", "float", "auto", "fraction of the colour a full shadow "
         "removes (the thesis' 1 - D); auto: exactly the blocked light where "
         "the image carries its light groups, else each light's share of the "
         "irradiance at each pixel where every light gives its intensity, "
         "else the thesis' 0.5",
         ("auto",), lo=0.0, hi=1.0),
    Knob("double", "choice", "channel", "remedy against shadowing twice "
         "(thesis 5.4)", DOUBLES),
    Knob("mutual", "bool", True, "B shadows A as well as A shadows B"),
    Knob("extrapolate", "bool", False, "reconstruct with extrapolated "
         "silhouette corners (thesis fig. 4.7)"),
    Knob("engine", "choice", "auto", "ray-casting backend of the exact "
         "ray cast: auto = the plane itself for a caster that is one plane, "
         "else heightfield (the caster camera's screen grid, no BVH build) "
         "when every caster vertex is in front of that camera, else the "
         "fastest Embree", ENGINES),
    Knob("receiver_density", "int", None, "rays from every n-th receiver "
         "pixel and the depth and shadow edges between (default: an area "
         "light's from the image's size, 2 to 4, with one ray a pixel to "
         "its centre; every pixel for the other lights)", lo=1, hi=16,
         method="raycast"),
    Knob("resolution", "int", None, "shadow-map size in texels", lo=16,
         hi=16384, method="shadowmap"),
    Knob("bias", "float", None, "depth bias in texels", lo=0.0, hi=1e3,
         method="shadowmap"),
    Knob("pcf", "int", None, "percentage-closer filter half-width in texels",
         lo=0, hi=16, method="shadowmap"),
    Knob("steps", "int", None, "march steps per ray", lo=1, hi=4096,
         method="screenspace"),
    Knob("thickness", "float", None, "assumed thickness of the depth buffer "
         "(scene units)", lo=0.0, method="screenspace"),
    Knob("edge_threshold", "float", None, "relative depth jump that ends a "
         "march", lo=0.0, method="screenspace"),
)  # fmt: skip

#: Each knob's value under the ``default`` preset (None: the backend's).
DEFAULTS = {k.name: k.default for k in KNOBS}

#: Presets, cheapest first: the knobs each sets over :data:`DEFAULTS`.
PRESETS = {
    "thesis": dict(
        samples=1,
        filter="box",
        back="none",
        segment="none",
        strength=THESIS_STRENGTH,
        antialias=1,
    ),
    # A caster of every 4th pixel places a shadow's outline to within its
    # blocks: sub-pixel rays on that outline buy no accuracy (antialias=1)
    "draft": dict(samples=4, density=4, receiver_density=2, antialias=1),
    "default": dict(),
    "final": dict(samples=32, supersample=2, antialias=4),
}

#: Preset names, cheapest first.
QUALITIES = tuple(PRESETS)

_BY_NAME = {k.name: k for k in KNOBS}
