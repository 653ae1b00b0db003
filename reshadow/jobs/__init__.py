"""Jobs and plans: a whole composite from a request, with the work it needs.

* :mod:`.job`: the TOML job file (:func:`load_job`) and running it over
  frames (:func:`run_job`);
* :mod:`.plan`: :func:`build_plan`, every step a composite could take, with
  the ones that cannot change the output skipped;
* :mod:`.bounds`: the bounding-volume test behind the culling
  (:func:`can_shadow`);
* :mod:`.executor`: :func:`execute`, running a plan.

Names load on first use.
"""

from __future__ import annotations

from reshadow._lazy import attributes

#: Public name -> module that defines it (imported on first use).
_LAZY = {
    "Job": "reshadow.jobs.job",
    "JobError": "reshadow.jobs.job",
    "JobResult": "reshadow.jobs.job",
    "load_job": "reshadow.jobs.job",
    "run_job": "reshadow.jobs.job",
    "EFFECTS": "reshadow.jobs.plan",
    "PLAN_MODES": "reshadow.jobs.plan",
    "LayerInput": "reshadow.jobs.plan",
    "Plan": "reshadow.jobs.plan",
    "Step": "reshadow.jobs.plan",
    "build_plan": "reshadow.jobs.plan",
    "can_shadow": "reshadow.jobs.bounds",
    "caster_bounds": "reshadow.jobs.bounds",
    "receiver_bounds": "reshadow.jobs.bounds",
    "PlanResult": "reshadow.jobs.executor",
    "execute": "reshadow.jobs.executor",
}

__all__ = sorted(_LAZY)


__getattr__, __dir__ = attributes(__name__, _LAZY)
