"""Running a plan: shadows, the depth composite, then the effects
(:func:`execute`, for plans of :func:`reshadow.jobs.plan.build_plan`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .._instrument import count
from .plan import Plan

__all__ = ["PlanResult", "execute"]


# --------------------------------------------------------------------------
# running the plan


@dataclass
class PlanResult:
    """What :func:`execute` made.

    Attributes
    ----------
    image : DepthImage
        The composite, effects applied.
    layers : dict of str to DepthImage
        Each layer after shadowing, before compositing.
    """

    image: object
    layers: dict


def execute(plan: Plan) -> PlanResult:
    """Run a plan: shadows, the depth composite, then the effects.

    Every shadow step is the engine's
    (:func:`reshadow.shadows.engine.shade_receiver`) with the plan's
    settings; a pair the plan culled for a light is shaded with that light
    unblocked (what its rays would give).

    Parameters
    ----------
    plan : Plan
        From :func:`~reshadow.jobs.build_plan`.

    Returns
    -------
    PlanResult
    """
    from ..shadows import engine, geometry

    s = plan.shadows
    layers = {lay.name: lay for lay in plan.layers}
    images = {lay.name: lay.image for lay in plan.layers}
    lights = plan.lights
    casters: dict = {}
    if s is not None:
        for name in plan.build:
            image = layers[name].image
            if s.segment and not plan.segment.get(name, True):
                labels = geometry.one_region(image)  # no depth jumps
            else:
                # the plan has decided whether segmentation runs
                labels = geometry.caster_labels(image, s, cull=False)
            casters[name] = engine.ImageCasters(image, s, labels=labels)
            # A reconstruction the plan lists is built, rays or not (plan=all
            # builds them without lights)
            casters[name].built  # noqa: B018
    if s is not None and lights and plan.shades:
        for cname, rname in plan.shades:
            if rname not in casters:
                # the receiver's own geometry (double='selfmap', a dome's
                # sky), built only if asked for
                casters[rname] = engine.ImageCasters(layers[rname].image, s)
            count("pixels_filtered", images[rname].z.size * len(lights))
            images[rname] = engine.shade_receiver(
                images[rname], casters.get(cname), lights, s,
                own=casters[rname], traced=plan.traces.get((cname, rname), []),
            )  # fmt: skip
    # Depth composite, layers in order (ties to the earlier)
    order = [lay.name for lay in plan.layers]
    first = images[order[0]]
    if len(order) > 1:
        from ..composite import zcomposite_many

        rgba, z = zcomposite_many([images[n] for n in order], **plan.composite)
        image = replace(
            first,
            rgba=rgba,
            z=z,
            channels={},
            lights=_world_lights(first, lights) if lights else list(first.lights),
        )
    else:
        image = first
    # Effects on the composite
    for name in plan.run_effects:
        image = _apply_effect(name, dict(plan.effects[name]), image, images, order)
    return PlanResult(image=image, layers=images)


def _world_lights(first, lights):
    """Camera-space lights carried into the first layer's world space."""
    cam = first.camera
    if cam is None:
        return list(first.lights)
    inv = np.linalg.inv(cam.world_to_camera)
    return [light.transformed(inv) for light in lights]


def _apply_effect(name, params, image, layers, order):
    from .. import effects as fx

    cam = image.camera
    if name == "fog":
        rgba = fx.fog(image.rgba, image.z, camera=cam, **params)
    elif name == "dof":
        rgba = fx.depth_of_field(image.rgba, image.z, camera=cam, **params)
    else:
        layer = params.pop("layer", None)
        if layer is not None:
            if layer not in layers:
                raise ValueError(
                    f"glow: no layer {layer!r} (layers: {', '.join(order)})"
                )
            src = layers[layer]
            # The layer's pixels where it is the visible surface
            with np.errstate(invalid="ignore"):
                vis = src.z <= image.z
            params["mask"] = np.where(vis, np.clip(src.rgba[..., 3], 0, 1), 0.0)
        rgba = fx.glow(image.rgba, image.z, camera=cam, **params)
    return replace(image, rgba=rgba.astype(np.float32))
