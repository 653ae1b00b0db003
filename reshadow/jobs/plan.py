"""The plan of a composite: the steps its inputs and its request call for.

Before any work, :func:`build_plan` lists every step a composite could take
(segmentation, reconstruction, shadow rays for each caster and receiver,
mutual shadowing, the depth composite, fog, depth of field, glow) and marks
the ones that cannot change the output as skipped, each with its reason:

* no lights: no shadow step at all;
* a layer flagged ``cast = false`` casts nothing and one flagged
  ``receive = false`` is never darkened (the request, as Unreal's
  per-primitive "cast contact shadow");
* a caster whose reconstruction cannot reach a receiver's shadow volume for
  a light casts no rays for that light, and a caster that reaches no
  receiver for any light is neither reconstructed nor put in a BVH
  (:func:`~reshadow.jobs.can_shadow`, a bounding-volume test);
* a pair where only one direction can cast is not mutual;
* a caster with no depth jump is not segmented;
* effects not asked for, or that cannot change a pixel (fog of density 0,
  every circle of confusion under half a pixel, glow of intensity 0), are
  not run.

``plan='all'`` disables the culling (every step the request allows runs):
the output is the same, bit for bit. That holds by construction: a culled
shadow step is evaluated as a shadow map in which every light reaches every
receiver point (the value its rays would have given, since no segment from
a receiver point to the light meets the caster's bounds) and goes through
the same filtering and application as a traced one.

The culling test is :mod:`reshadow.jobs.bounds`'s; :func:`~reshadow.jobs.execute`
(:mod:`reshadow.jobs.executor`) runs a plan.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .._validation import validate_method
from ..shadows.settings import ShadowSettings, resolve
from .bounds import can_shadow, caster_bounds, receiver_bounds

__all__ = ["EFFECTS", "LayerInput", "Plan", "Step", "build_plan"]


#: Effects in the order they are applied to the composite: emitted light,
#: then the atmosphere it crosses, then the lens.
EFFECTS = ("glow", "fog", "dof")

PLAN_MODES = ("auto", "all")


@dataclass(frozen=True)
class Step:
    """One step of a plan.

    Attributes
    ----------
    name : str
        What the step does (``"shadow ball -> plane"``).
    reason : str
        Why it runs or why it is skipped.
    skipped : bool
    """

    name: str
    reason: str
    skipped: bool = False

    def __str__(self) -> str:
        return f"{'skip' if self.skipped else 'run '}  {self.name}: {self.reason}"


@dataclass
class LayerInput:
    """A layer of the composite and what it may do.

    Attributes
    ----------
    name : str
    image : DepthImage
    cast : bool
        Its reconstruction shadows the other layers.
    receive : bool
        The other layers' shadows darken it.
    """

    name: str
    image: object
    cast: bool = True
    receive: bool = True


@dataclass
class Plan:
    """The steps of a composite and the decisions behind them.

    Attributes
    ----------
    steps : list of Step
        In the order they run; skipped ones carry the reason.
    mode : {'auto', 'all'}
    layers : list of LayerInput
    lights : list of Light
        Camera space.
    shadows : ShadowSettings or None
        How shadows are cast; None: shadows off.
    effects : dict of str to dict
        Parameters of the effects asked for.
    composite : dict
        Keyword arguments of the depth composite.
    traces : dict of (caster, receiver) to list of int
        Light indices each pair traces rays for; an absent pair (or one with
        an empty list) is shaded as fully lit without rays.
    shades : list of (caster, receiver)
        Every pair the request allows, in order of application.
    build : list of str
        Casters whose surface is reconstructed (and put in a BVH).
    segment : dict of str to bool
        Casters that are segmented.
    run_effects : list of str
        Effects that run, in order.
    """

    steps: list[Step] = field(default_factory=list)
    mode: str = "auto"
    layers: list[LayerInput] = field(default_factory=list)
    lights: list = field(default_factory=list)
    shadows: ShadowSettings | None = field(default_factory=resolve)
    effects: dict = field(default_factory=dict)
    composite: dict = field(default_factory=dict)
    traces: dict = field(default_factory=dict)
    shades: list = field(default_factory=list)
    build: list = field(default_factory=list)
    segment: dict = field(default_factory=dict)
    run_effects: list = field(default_factory=list)

    @property
    def skipped(self) -> list[Step]:
        """The steps that do not run."""
        return [s for s in self.steps if s.skipped]

    def lines(self) -> list[str]:
        """One line per step (what ``-v`` and ``--dry-run`` print)."""
        head = f"plan ({self.mode}): {len(self.steps) - len(self.skipped)} steps run"
        head += f", {len(self.skipped)} skipped"
        return [head] + [f"  {s}" for s in self.steps]

    def __str__(self) -> str:
        return "\n".join(self.lines())

    def step(self, name: str) -> Step:
        """The step called `name` (KeyError if there is none)."""
        for s in self.steps:
            if s.name == name:
                return s
        raise KeyError(name)


# --------------------------------------------------------------------------
# building the plan


def _as_layers(source) -> list[LayerInput]:
    if isinstance(source, Mapping):
        return [LayerInput(str(k), v) for k, v in source.items()]
    out = []
    for i, item in enumerate(source):
        if isinstance(item, LayerInput):
            out.append(item)
        elif isinstance(item, tuple) and len(item) == 2:
            out.append(LayerInput(str(item[0]), item[1]))
        elif hasattr(item, "rgba"):
            out.append(LayerInput(getattr(item, "source", None) or f"layer{i}", item))
        else:
            raise TypeError(
                f"layer {i} must be a LayerInput, (name, DepthImage) or DepthImage, "
                f"got {type(item).__name__}"
            )
    if not out:
        raise ValueError("`layers` must hold at least one layer, got none")
    names = [lay.name for lay in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"layer names must be unique, got {dup[0]!r} twice")
    return out


def _effect_step(name: str, params: dict, layers) -> Step:
    """Whether an asked-for effect can change a pixel."""
    if name == "fog" and params.get("density") is not None:
        if float(params["density"]) == 0 and params.get("mode", "exp") != "linear":
            return Step(name, "density 0: the fog is transparent", True)
    if name == "glow" and float(params.get("intensity", 1.0)) == 0:
        return Step(name, "intensity 0: nothing glows", True)
    if name == "dof":
        from ..effects import circle_of_confusion

        lens = {k: params[k] for k in ("focal_length", "fstop", "focus")}
        # The composite's depth is one of the layers' depths (or none) at
        # every pixel: the largest circle over all layers bounds its own
        big = 0.0
        for lay in layers:
            coc = circle_of_confusion(
                lay.image.z, camera=lay.image.camera,
                focal_px=params.get("focal_px"), **lens,
            )  # fmt: skip
            big = max(big, float(np.abs(coc).max()))
        big = min(big, float(params.get("max_coc", 32.0)))
        if big / 2.0 < 0.5:
            return Step(
                name, "every circle of confusion is under half a pixel: in focus", True
            )
        return Step(name, f"circles of confusion up to {big:.1f} px")
    return Step(name, "asked for")


def build_plan(
    source,
    *,
    lights=None,
    shadows: ShadowSettings | dict | bool | None = None,
    effects: dict | None = None,
    composite: dict | None = None,
    plan: Literal["auto", "all"] | None = None,
    frame: int | None = None,
) -> Plan:
    """List the steps a composite needs and mark what cannot change the output.

    Parameters
    ----------
    source : Job, sequence of LayerInput / (name, DepthImage), or dict
        The layers in composite order (a :class:`reshadow.jobs.job.Job` reads its
        files for `frame` and supplies every other argument's default).
    lights : sequence of Light, optional
        Camera-space lights. None: the union of the layers' own lights.
    shadows : ShadowSettings, dict, bool, optional
        Shadow settings (a dict: ``quality`` and knobs for
        :func:`reshadow.shadows.resolve`); False turns shadows off; None:
        the default preset (on).
    effects : dict of str to dict, optional
        Effects asked for and their parameters (``{'fog': {'density': 0.1}}``);
        names among :data:`EFFECTS`.
    composite : dict, optional
        Keyword arguments of :func:`reshadow.composite.zcomposite_many`.
    plan : {'auto', 'all'}, optional
        'all' disables culling. None: 'auto' (or the job's).
    frame : int, optional
        Frame of a job's file sequences.

    Returns
    -------
    Plan

    Raises
    ------
    ValueError
        On an unknown effect or mode, layers that are not the same view, or
        shadows asked for with layers that carry no camera.
    """
    if hasattr(source, "load_layers"):
        job = source
        layers = job.load_layers(frame)
        lights = job.camera_lights(layers) if lights is None else lights
        if shadows is None:
            shadows = False if job.shadows is None else job.shadows
        effects = job.effects if effects is None else effects
        composite = job.composite if composite is None else composite
        plan = job.plan if plan is None else plan
    else:
        layers = _as_layers(source)
    mode = validate_method(plan or "auto", PLAN_MODES, "plan")
    if shadows is None or shadows is True:
        shadows = resolve()
    elif shadows is False:
        shadows = None
    elif isinstance(shadows, Mapping):
        shadows = resolve(**shadows)
    elif not isinstance(shadows, ShadowSettings):
        raise TypeError(
            "`shadows` must be ShadowSettings, a dict of knobs or a bool, got "
            f"{type(shadows).__name__}"
        )
    effects = dict(effects or {})
    unknown = [k for k in effects if k not in EFFECTS]
    if unknown:
        raise ValueError(
            f"unknown effect {unknown[0]!r} (expected one of {', '.join(EFFECTS)})"
        )
    from ..camera import require_same_view

    first = layers[0].image
    for lay in layers[1:]:
        if first.camera is not None and lay.image.camera is not None:
            require_same_view(
                first.camera, lay.image.camera, (layers[0].name, lay.name)
            )
    out = Plan(
        mode=mode,
        layers=layers,
        shadows=shadows,
        effects=effects,
        composite=dict(composite or {}),
    )
    cull = mode == "auto"
    steps = out.steps

    # Lights and the shadow stage
    if shadows is not None:
        if lights is None:
            from ..shadows.lights import union_lights

            groups = [
                lay.image.camera_lights()
                for lay in layers
                if lay.image.camera is not None
            ]
            lights = union_lights(*groups)
        out.lights = list(lights)
        _plan_shadows(out, cull)
    else:
        steps.append(Step("shadows", "not asked for (shadows disabled)", True))

    # Depth composite
    if len(layers) > 1:
        steps.append(Step("composite", f"{len(layers)} layers, nearest in front"))
    else:
        steps.append(Step("composite", "one layer: nothing to composite", True))

    # Effects, in the order they apply
    for name in EFFECTS:
        if name not in effects:
            steps.append(Step(name, "not asked for", True))
            continue
        st = _effect_step(name, effects[name], layers)
        if st.skipped and not cull:
            st = Step(name, f"{st.reason} (runs: plan=all)")
        steps.append(st)
        if not st.skipped:
            out.run_effects.append(name)
    return out


#: A box that holds everything: the caster cannot be culled.
_UNBOUNDED = np.array([[-np.inf] * 3, [np.inf] * 3])


def _plan_shadows(out: Plan, cull: bool) -> None:
    from segmentation import SEGMENT_ID

    from ..shadows.geometry import has_depth_jumps

    layers, steps, opts = out.layers, out.steps, out.shadows
    lights = out.lights
    casters = [lay for lay in layers if lay.cast]
    receivers = [lay for lay in layers if lay.receive]
    if not lights:
        steps.append(Step("shadows", "no lights in the files or the job", True))
        if not cull:
            # plan=all: the surfaces are still built (no rays: no lights)
            out.build = [c.name for c in casters if len(receivers) > 1 or
                         any(r.name != c.name for r in receivers)]  # fmt: skip
            for name in out.build:
                steps.append(Step(f"reconstruct {name}", "plan=all"))
        return
    steps.append(
        Step("shadows", f"{len(lights)} light{'s' if len(lights) > 1 else ''}")
    )
    for lay in layers:
        if not lay.cast:
            steps.append(Step(f"cast {lay.name}", "cast = false", True))
        if not lay.receive:
            steps.append(Step(f"receive {lay.name}", "receive = false", True))
    order = {lay.name: i for i, lay in enumerate(layers)}
    boxes: dict = {}

    def rbox(name):
        if ("r", name) not in boxes:
            boxes[("r", name)] = receiver_bounds(layers[order[name]].image)
        return boxes[("r", name)]

    def cbox(name):
        if ("c", name) not in boxes:
            boxes[("c", name)] = (
                # A hidden continuation may reach past the pixels' rectangle;
                # a caster built from every n-th pixel reaches up to a block
                # (and its corner vertices) past them
                _UNBOUNDED if opts.hidden == "extend" and
                layers[order[name]].image.has_depth.any()
                else caster_bounds(layers[order[name]].image, back=opts.back,
                                   margin=2 * opts.density)
            )  # fmt: skip
        return boxes[("c", name)]

    pair_steps = []
    reach: dict = {}
    for r in receivers:
        for c in casters:
            if c.name == r.name:
                continue
            if not opts.mutual and order[c.name] > order[r.name]:
                pair_steps.append(
                    Step(f"shadow {c.name} -> {r.name}",
                         "mutual = false: a layer casts only on later layers", True)
                )  # fmt: skip
                continue
            out.shades.append((c.name, r.name))
            name = f"shadow {c.name} -> {r.name}"
            if cbox(c.name) is None:
                reach[(c.name, r.name)] = []
                why = f"{c.name} has no depth: nothing to cast"
            elif rbox(r.name) is None:
                reach[(c.name, r.name)] = []
                why = f"{r.name} has no depth: nothing to receive"
            else:
                ok = [
                    i
                    for i, light in enumerate(lights)
                    if can_shadow(cbox(c.name), rbox(r.name), light)
                ]
                reach[(c.name, r.name)] = ok
                why = (
                    f"{c.name}'s bounds miss {r.name}'s shadow volume for every light"
                    if not ok
                    else f"lights {', '.join(str(i) for i in ok)} of {len(lights)}"
                    if len(ok) < len(lights)
                    else "rays to every light"
                )
            ok = reach[(c.name, r.name)]
            if cull:
                if ok:
                    out.traces[(c.name, r.name)] = ok
                pair_steps.append(Step(name, why, not ok))
            else:
                full = list(range(len(lights))) if cbox(c.name) is not None else []
                if full:
                    out.traces[(c.name, r.name)] = full
                pair_steps.append(
                    Step(name, why + (" (rays anyway: plan=all)" if full else ""),
                         not full)
                )  # fmt: skip
    need = {c for (c, _), ok in out.traces.items() if ok}
    # Segmentation of the casters that are built
    for c in casters:
        if c.name not in need:
            continue
        if not opts.segment:
            out.segment[c.name] = False
            steps.append(Step(f"segment {c.name}", "segment = false", True))
            continue
        if SEGMENT_ID in c.image.channels:
            out.segment[c.name] = True
            steps.append(Step(f"segment {c.name}", f"its {SEGMENT_ID} channel"))
            continue
        if not cull:
            out.segment[c.name] = True
            steps.append(Step(f"segment {c.name}", "plan=all"))
            continue
        jumps = has_depth_jumps(c.image)
        out.segment[c.name] = jumps
        steps.append(
            Step(f"segment {c.name}",
                 "depth jumps split it" if jumps
                 else "no depth jumps: one region", not jumps)
        )  # fmt: skip
    # Which casters need a surface and a BVH
    for c in casters:
        if c.name in need:
            steps.append(Step(f"reconstruct {c.name}", "surface and BVH for its rays"))
        else:
            why = (
                "no receiver in reach"
                if any(p[0] == c.name for p in out.shades)
                else "no receiver"
            )
            steps.append(Step(f"reconstruct {c.name}", why, True))
    out.build = [c.name for c in casters if c.name in need]
    steps.extend(pair_steps)
    # Mutual pairs
    for i, a in enumerate(layers):
        for b in layers[i + 1 :]:
            both = (a.name, b.name) in out.shades and (b.name, a.name) in out.shades
            if not both:
                continue
            ab = bool(out.traces.get((a.name, b.name)))
            ba = bool(out.traces.get((b.name, a.name)))
            name = f"mutual {a.name} <-> {b.name}"
            if ab and ba:
                steps.append(Step(name, "both directions cast"))
            elif ab or ba:
                src, dst = (a.name, b.name) if ab else (b.name, a.name)
                steps.append(Step(name, f"only {src} -> {dst} can cast", True))
            else:
                steps.append(Step(name, "neither direction can cast", True))
