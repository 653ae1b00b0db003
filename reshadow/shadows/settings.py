"""Shadow settings: every knob of reshadowing, declared once, resolved once.

:class:`ShadowSettings` is the one description of how shadows are cast and
applied; every entry point (:func:`reshadow.shadows.reshadow_pair`, the
command line's ``--reshadow`` and ``--shadowmap``, jobs and their plans)
builds one with :func:`resolve` and hands it to the engine
(:mod:`reshadow.shadows.engine`). The knobs are declared as data
(:data:`KNOBS`): the command-line modifiers, the job file's ``[shadows]``
keys and their help are generated from the declarations.

Resolution: a preset (:data:`PRESETS`, ``quality=``) gives every knob a
value; each knob given explicitly replaces the preset's, also when it equals
the preset's or some default (None means "not given"). A preset's backend
knobs (``receiver_density`` of the ray cast, say) go when another ``method``
is asked for; a backend knob given for a method that does not have it is an
error, as are combinations that cannot work (``double='selfmap'`` needs the
exact ray cast, which shadows a receiver by its own reconstruction).

The presets, cheapest first (``examples/accuracy_vs_time.py`` measures
them):

* ``thesis``: the thesis' own configuration (front surface only, one ray per
  light, its box filter, no segmentation), for experiments that reproduce
  it;
* ``draft``: exact rays on a caster reconstructed from every 4th pixel, cast
  from every 2nd receiver pixel and from the pixels between them at depth
  and shadow edges, 4 samples per area light, one ray a pixel on shadow
  edges (the caster's blocks place the outline no closer);
* ``default``: exact rays on the full-resolution caster, 16 samples per area
  light, 3 x 3 rays in the pixels a shadow's edge crosses
  (:mod:`reshadow.shadows.antialias`): what the plain command,
  ``reshadow_pair()`` and a job without settings use;
* ``final``: 2 x 2 supersampled receivers, 4 x 4 on shadow edges and 32
  samples per area light.

Every preset but ``thesis`` segments the casters
(:func:`segmentation.segment_for_reshadow`, ``segment='auto'``: the objects
of the image's Cryptomatte where it has one, else regions between Canny
depth edges): without it, objects of one layer that touch in the image are
joined by curtains of false surface (thesis fig. 4.1).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from .knobs import DEFAULTS as _D
from .knobs import KNOBS, PRESETS, QUALITIES, SEGMENTS, Knob, Segment, SettingsError

__all__ = [
    "KNOBS",
    "Knob",
    "PRESETS",
    "QUALITIES",
    "SEGMENTS",
    "Segment",
    "SettingsError",
    "ShadowSettings",
    "resolve",
]

_BY_NAME = {k.name: k for k in KNOBS}


@dataclass(frozen=True)
class ShadowSettings:
    """How shadows are cast and applied: every knob, valid, resolved.

    Build one with :func:`resolve` (a preset plus explicit values); the
    constructor checks every value (:data:`KNOBS`) and every combination,
    and raises :class:`SettingsError` for what cannot work. The fields are
    the knobs of :data:`KNOBS`; a backend knob (``resolution``, ``steps``
    ...) is None when it takes the backend's own default, and must be None
    under another method.

    ``segment`` is one of :data:`SEGMENTS` (a :class:`Segment`: false when
    'none'); the bool it used to be is still accepted, True as 'auto' and
    False as 'none' (and '1' / '0' on the command line).
    """

    method: str = _D["method"]
    samples: int = _D["samples"]
    density: int = _D["density"]
    sky_density: int | None = _D["sky_density"]
    decimate: float = _D["decimate"]
    supersample: int = _D["supersample"]
    antialias: int = _D["antialias"]
    filter: str = _D["filter"]
    width: int = _D["width"]
    back: str = _D["back"]
    segment: str = _D["segment"]
    hidden: str = _D["hidden"]
    strength: float | str = _D["strength"]
    double: str = _D["double"]
    mutual: bool = _D["mutual"]
    extrapolate: bool = _D["extrapolate"]
    engine: str = _D["engine"]
    receiver_density: int | None = _D["receiver_density"]
    resolution: int | None = _D["resolution"]
    bias: float | None = _D["bias"]
    pcf: int | None = _D["pcf"]
    steps: int | None = _D["steps"]
    thickness: float | None = _D["thickness"]
    edge_threshold: float | None = _D["edge_threshold"]
    #: The preset the values started from (for messages).
    quality: str = "default"

    def __post_init__(self):
        if self.quality not in PRESETS:
            raise SettingsError(
                f"`quality` must be one of {', '.join(repr(q) for q in PRESETS)}, "
                f"got {self.quality!r}"
            )
        for knob in KNOBS:
            value = getattr(self, knob.name)
            if value is None:
                if knob.method is None and knob.default is not None:
                    raise SettingsError(f"`{knob.name}` must be given")
                continue
            if knob.method not in (None, self.method):
                raise SettingsError(
                    f"`{knob.name}` is a knob of method={knob.method!r}, not of "
                    f"method={self.method!r}"
                )
            object.__setattr__(self, knob.name, knob.check(value))
        # A str that is false for 'none', as the bool it replaces
        object.__setattr__(self, "segment", Segment(self.segment))
        if self.hidden == "extend" and self.segment == "none":
            raise SettingsError(
                "hidden='extend' continues each caster region behind the regions "
                "that hide part of it: it needs segmentation, not segment='none'"
            )
        if self.double == "selfmap" and self.method != "raycast":
            raise SettingsError(
                "double='selfmap' shadows each receiver by its own reconstruction "
                f"with exact rays: it needs method='raycast', not {self.method!r}"
            )

    def backend_knobs(self) -> dict:
        """The set knobs of this method's backend (name -> value)."""
        return {
            k.name: getattr(self, k.name)
            for k in KNOBS
            if k.method == self.method and getattr(self, k.name) is not None
        }

    def check_memory(self, shape, n_lights: int = 1) -> None:
        """Raise BudgetError if shadowing an image of `shape` would need more
        memory than the budget (:mod:`reshadow._budget`), before any work.

        The estimate adds the largest arrays held at once: the receivers'
        points, normals and per-light fractions (``supersample`` adds the
        jittered points of one sub-sample at a time), the caster's mesh
        (vertices and two triangles per pixel of every ``density``-th row
        and column), each light's ``samples`` points, and a shadow map's
        ``resolution`` squared texels (depth and its temporaries). The
        message names the knob whose term is the largest.

        Parameters
        ----------
        shape : (int, int)
            Rows and columns of the images.
        n_lights : int
            Lights that cast shadows.
        """
        from .._budget import check_memory

        terms = self.memory_terms(shape, n_lights)
        name = max(terms, key=terms.get)
        check_memory(sum(terms.values()), name)

    def memory_terms(self, shape, n_lights: int = 1) -> dict:
        """The terms of :meth:`check_memory`'s estimate: name -> bytes."""
        pixels = float(shape[0]) * float(shape[1])
        lights = max(int(n_lights), 1)
        res = self.resolution
        if self.method == "shadowmap" and res is None:
            from .backends.shadowmap import default_resolution

            res = default_resolution(tuple(shape))
        terms = {
            f"{shape[1]}x{shape[0]} receivers": pixels * (8 * 3 * 4 + 4 * 2 * lights),
            f"density={self.density}": pixels / self.density**2 * 8 * 3 * 3,
            f"samples={self.samples}": float(self.samples) * lights * 8 * 3 * 4,
        }
        if res is not None:
            terms[f"resolution={res}"] = float(res) ** 2 * 4 * 3
        return terms

    def to_dict(self) -> dict:
        """Every knob's value (and ``quality``), as :func:`resolve` takes them."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def resolve(quality: str | None = None, **given) -> ShadowSettings:
    """The settings of a call: `quality`'s preset, then every knob `given`.

    Parameters
    ----------
    quality : {'thesis', 'draft', 'default', 'final'}, optional
        None: 'default'.
    **given
        Knobs of :data:`KNOBS`; None means not given. A given value always
        wins over the preset's.

    Returns
    -------
    ShadowSettings

    Raises
    ------
    SettingsError
        For an unknown preset or knob, a value out of range, or a
        combination that cannot work.

    Examples
    --------
    >>> resolve("draft").density
    4
    >>> s = resolve("draft", method="shadowmap", resolution=256)
    >>> s.method, s.resolution, s.density, s.receiver_density
    ('shadowmap', 256, 4, None)
    >>> resolve("default", samples=1).samples
    1
    """
    quality = "default" if quality is None else quality
    if quality not in PRESETS:
        return ShadowSettings(quality=quality)  # raises, naming the presets
    unknown = [k for k in given if k not in _BY_NAME]
    if unknown:
        raise SettingsError(
            f"unknown shadow setting{'s' if len(unknown) > 1 else ''} "
            f"{', '.join(repr(k) for k in unknown)} (known: {', '.join(_BY_NAME)})"
        )
    values = dict(PRESETS[quality])
    set_ = {k: v for k, v in given.items() if v is not None}
    method = set_.get("method", values.get("method", "raycast"))
    # A preset's backend knobs belong to its method
    values = {k: v for k, v in values.items() if _BY_NAME[k].method in (None, method)}
    values.update(set_)
    return ShadowSettings(quality=quality, **values)
