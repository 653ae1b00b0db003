"""Quality presets: knob values that trade shadow accuracy for time.

Each preset is a plain dict of the knobs of
:func:`reshadow.shadow_methods.reshadow_layers`; the values were read off
the measured accuracy/time front of ``examples/accuracy_vs_time.py`` (its
report, examples/out/accuracy_vs_time.md, gives the figures):

* ``draft``: the cheapest setting on the front whose shadows still land
  where they should (for previews and interactive work): exact rays on a
  caster reconstructed from every 4th pixel, cast from every 2nd receiver
  pixel and from the pixels between them at depth and shadow edges
  (``receiver_density``: on the 1080p yard the shadow IoU and MAE of
  every receiver's rays, from 4x fewer rays; shadows under 2 pixels wide
  can fall between the samples, as on the 320-pixel thin pole, IoU 0.38
  -> 0.27). On the measured scenes this
  beat the shadow map at every resolution (its cube maps for wide
  casters and one map per light sample cost more than the rays saved) and
  the screen-space march (whose thickness guess misses or invents shadow);
* ``default``: exact rays on a full-density caster;
* ``final``: the accuracy end: exact rays, antialiased (supersampled)
  receivers and well-sampled area lights.

Every preset segments the casters (:func:`segmentation.segment_for_reshadow`):
without it, objects of one layer that touch in the image are joined by
curtains of false surface (thesis fig. 4.1), which on the 1080p yard scene
costs a fifth of the shadow IoU, and segmenting costs less than a
tenth of the cheapest preset's time there.

Backend-specific knobs (``resolution``, ``pcf`` ...) belong to the preset's
``method``: when the caller picks another method, they are dropped.
"""

from __future__ import annotations

__all__ = ["PRESETS", "BASE", "QUALITIES", "preset_options", "resolve"]

#: The library defaults every preset starts from (quality=None): those of
#: :func:`reshadow.reshade.reshadow_pair`, so that no preset means no change.
BASE = {
    "method": "raycast",
    "samples": 1,
    "density": 1,
    "decimate": None,
    "supersample": 1,
    "filter": "box",
    "width": 1,
    "back": "auto",
    "segment": False,
}

#: Presets, cheapest first.
PRESETS = {
    "draft": {
        "method": "raycast",
        "samples": 4,
        "density": 4,
        "receiver_density": 2,
        "supersample": 1,
        "filter": "none",
        "width": 1,
        "back": "auto",
        "segment": True,
    },
    "default": {
        "method": "raycast",
        "samples": 16,
        "density": 1,
        "supersample": 1,
        "filter": "none",
        "width": 1,
        "back": "auto",
        "segment": True,
    },
    "final": {
        "method": "raycast",
        "samples": 32,
        "density": 1,
        "supersample": 2,
        "filter": "none",
        "width": 1,
        "back": "auto",
        "segment": True,
    },
}

#: Preset names, cheapest first.
QUALITIES = tuple(PRESETS)


def preset_options(name: str) -> dict:
    """The knobs of preset `name`: BASE updated by the preset (a new dict).

    Raises
    ------
    ValueError
        If `name` is not a preset.

    Examples
    --------
    >>> preset_options("final")["method"]
    'raycast'
    """
    if name not in PRESETS:
        raise ValueError(
            f"`quality` must be one of {', '.join(repr(q) for q in PRESETS)}, "
            f"got {name!r}"
        )
    return {**BASE, **PRESETS[name]}


def resolve(quality: str | None = None, **given) -> dict:
    """Knob values for a call: `given` (None: unset) over the preset.

    With `quality` None the base is :data:`BASE`. When `given` names a
    method other than the preset's, the preset's backend-specific knobs
    are dropped (they would not apply).

    Examples
    --------
    >>> opts = resolve("draft", method="shadowmap", resolution=256)
    >>> opts["method"], opts["resolution"], opts["density"]
    ('shadowmap', 256, 4)
    """
    opts = dict(BASE) if quality is None else preset_options(quality)
    set_ = {k: v for k, v in given.items() if v is not None}
    method = set_.get("method", opts["method"])
    if method != opts["method"]:
        opts = {k: v for k, v in opts.items() if k in BASE}
    opts.update(set_)
    return opts
