"""--job: run a composite job file (reshadow.jobs.job).

``reshadow --job job.toml`` reads the layers, lights, effects and outputs a
TOML job names, plans the steps its inputs and request call for
(reshadow.jobs.plan) and runs them, frame by frame. ``-v`` prints each frame's
plan with the reason for every skipped step; ``--job:dry_run=1`` prints the
plans and runs nothing (``-n`` / ``--dry-run`` does the same where the
command line honours the command's dry-run hook); ``--job:plan=all``
disables culling. A one-frame job pushes its composite, so that ``-o``
may follow.
"""

from __future__ import annotations

from .._options import Option
from .._registry import command

_SECTION = "Jobs"


def _settings(op):
    plan = op.options.get_str("plan")
    frames = op.options.get_str("frames")
    if op.ctx.frame is not None:
        frames = [op.ctx.frame]  # --frames on the command line: one at a time
    return plan, frames


def _load(op):
    from reshadow.jobs import load_job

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
    from reshadow.jobs import run_job

    job = _load(op)
    plan, frames = _settings(op)
    run_job(job, plan=plan, frames=frames, dry_run=True, on_plan=_printer(op, job))


@command(
    "--job",
    metavars=("JOB",),
    section=_SECTION,
    help="Run a composite job file (TOML: layers with cast/receive flags, "
    "lights, shadows, fog, dof, glow, outputs, frames); -v prints the plan",
    options=(
        Option(
            "plan",
            str,
            None,
            "all disables culling (default: the job file's plan, itself "
            "plan=auto unless the file says)",
            choices=("auto", "all"),
        ),
        Option("frames", str, None, "frame range (default: the job file's)"),
        Option("dry_run", bool, False, "print the plan and run nothing"),
    ),
)
def _job(op):
    from reshadow.jobs import run_job

    job = _load(op)
    if op.options.get_bool("dry_run") or op.ctx.settings.get("dry_run"):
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
