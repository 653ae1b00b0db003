"""--job: run a composite job file (reshadow.job).

``reshadow --job job.toml`` reads the layers, lights, effects and outputs a
TOML job names, plans the steps its inputs and request call for
(reshadow.plan) and runs them, frame by frame. ``-v`` prints each frame's
plan with the reason for every skipped step; ``--job:dry_run=1`` prints the
plans and runs nothing (``-n`` / ``--dry-run`` does the same where the
command line honours the command's dry-run hook); ``--job:plan=all``
disables culling. A one-frame job pushes its composite, so that ``-o``
may follow.
"""

from __future__ import annotations

from .._options import CommandError
from .._registry import command

_SECTION = "Jobs"


def _settings(op):
    plan = op.options.get_str("plan", "") or None
    if plan not in (None, "auto", "all"):
        raise CommandError(
            f"Invalid value {plan!r} for modifier 'plan' (expected auto or all)"
        )
    frames = op.options.get_str("frames", "") or None
    if op.ctx.frame is not None:
        frames = [op.ctx.frame]  # --frames on the command line: one at a time
    return plan, frames


def _load(op):
    from reshadow.job import load_job

    return load_job(op.args[0])


def _printer(op, job):
    def show(frame, plan):
        where = "" if frame is None else f" frame {frame}"
        op.ctx.print(f"reshadow: job {job.name}{where}")
        for line in plan.lines():
            op.ctx.print(line)

    return show


def _job_dry_run(op) -> None:
    """Print each frame's plan; read the inputs, compute and write nothing."""
    from reshadow.job import run_job

    job = _load(op)
    plan, frames = _settings(op)
    run_job(job, plan=plan, frames=frames, dry_run=True, on_plan=_printer(op, job))


@command(
    "--job",
    metavars=("JOB",),
    section=_SECTION,
    help="Run a composite job file (TOML: layers with cast/receive flags, "
    "lights, shadows, fog, dof, glow, outputs, frames); -v prints the plan "
    "(options: plan=auto, frames=, dry_run=0) plan=all disables culling; "
    "frames overrides the job's range; dry_run=1 prints the plan and runs "
    "nothing",
)
def _job(op):
    from reshadow.job import run_job

    job = _load(op)
    if op.options.get_bool("dry_run", False) or op.ctx.settings.get("dry_run"):
        _job_dry_run(op)
        return None
    plan, frames = _settings(op)
    show = _printer(op, job) if op.ctx.verbose else None
    result = run_job(job, plan=plan, frames=frames, on_plan=show)
    if op.ctx.verbose:
        for path in result.outputs:
            op.ctx.print(f"reshadow: wrote {path}")
    if len(result.frames) == 1:
        return result.image
    return None


#: The command line's dry-run hook: called with the Op instead of running.
_job.dry_run = _job_dry_run
