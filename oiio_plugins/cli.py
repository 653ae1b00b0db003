"""The ``reshadow`` command line, in oiiotool's conventions.

The command line is processed left to right. A file name pushes an image on
a stack; a command pops its inputs (in command-line order: A is the first
read), runs, and pushes its result; ``-o FILE`` writes the top image.
Modifiers follow a command after colons (``--zcomposite:filter=box``).
A frame wildcard (``img.#.exr``) runs the whole command line once per frame.

Differences from oiiotool, on purpose:

* an unknown modifier is a warning (oiiotool ignores it silently);
* ``-o`` refuses to overwrite any input of the command line, and checks
  that every output directory exists and is writable before anything runs;
  every write goes through a temporary file and a rename, so a failure
  leaves no partial file and never touches an existing one;
* ``-n`` prints the commands that would run, for each frame, and runs none.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import time

from ._checks import _check_paths, _check_wildcards, _frames_of, _without_values
from ._cmdline import (
    _HEADER,
    _SECTION_ORDER,
    _SETTINGS_DEFAULTS,
    PROG,
    Step,
    _ParseError,
    parse,
)
from ._options import CommandError
from ._registry import COMMANDS, load_commands, lookup
from ._runstats import RunStats
from ._runtime import Context, Image, Op

#: When the command line's module was imported (the start of a run where the
#: process's own start is not known)
_IMPORTED = time.perf_counter()

__all__ = [
    "EXIT_INTERRUPTED",
    "EXIT_TERMINATED",
    "RunStats",
    "Terminated",
    "console_main",
    "main",
    "run_frame",
    "run_frame_captured",
]


def help_text() -> str:
    """Every command, grouped by section, with its options."""
    load_commands()
    sections: dict[str, list] = {name: [] for name in _SECTION_ORDER}
    for cmd in COMMANDS.values():
        sections.setdefault(cmd.section, []).append(cmd)
    lines = [_HEADER]
    for section, cmds in sections.items():
        if not cmds:
            continue
        lines.append(f"{section}:")
        for cmd in cmds:
            usage = " ".join([cmd.name, *cmd.metavars])
            if cmd.aliases:
                usage += ", " + ", ".join(cmd.aliases)
            pad = max(30 - len(usage), 2)
            lines.append(f"    {usage}{' ' * pad}{cmd.help}")
        lines.append("")
    return "\n".join(lines)


# --------------------------------------------------------------------------
# Running


def _user_error(exc: BaseException) -> str | None:
    """The message to print for an error the user can act on, else None."""
    from reshadow.errors import ReshadowError

    # ReshadowError: bad input, or an OpenImageIO call that failed (OIIOError)
    if isinstance(exc, CommandError | ValueError | ImportError | ReshadowError):
        return str(exc)
    if isinstance(exc, OSError):
        if exc.filename:
            return f"{exc.filename}: {exc.strerror or exc}"
        return str(exc)
    return None


def _ninputs(step: Step) -> int:
    cmd = step.command
    n = cmd.ninputs
    if cmd.ninputs_from:  # a declared int option, >= 1
        n = cmd.modifiers(step.options).get_int(cmd.ninputs_from)
    return n


def _too_few(need: int, stack: list) -> CommandError:
    have = len(stack)
    names = f" ({', '.join(img.name for img in stack)})" if stack else ""
    return CommandError(
        f"needs {need} image{'s' if need > 1 else ''} on the stack, "
        f"but there {'is' if have == 1 else 'are'} {have}{names}"
    )


def _push_result(ctx: Context, result, step: Step, inputs: list) -> None:
    """Push what a command returned (an image, several, or nothing)."""
    if result is None:
        return
    items = result if isinstance(result, tuple | list) else (result,)
    label = step.command.display.lstrip("-")
    for item in items:
        if not isinstance(item, Image):
            kw = {"buf": item}
            if hasattr(item, "rgba"):
                from reshadow.io.write import DepthImageStrips

                # A DepthImage goes to an EXR strip by strip (each compressed
                # while the next is assembled); other consumers convert it
                kw = {"depth": item, "source": DepthImageStrips(item)}
            name = f"{label}({', '.join(i.name for i in inputs)})"
            item = Image(name=name, max_pixels=ctx.settings["maxpixels"], **kw)
        ctx.stack.append(item)


def _read(ctx: Context, path: str, options: dict) -> None:
    opts = lookup("-i").modifiers(options)
    img = Image.from_file(
        path,
        zeroisinf=opts.get_bool("zeroisinf"),
        depth_path=opts.get_str("depth"),
        layer=opts.get_str("layer"),
        scene=None
        if ctx.settings["scene"] is None
        else (ctx.settings["scene"], ctx.settings["scene_camera"], ctx.frame),
        max_pixels=ctx.settings["maxpixels"],
    )
    if ctx.first_input is None:
        ctx.first_input = img
    ctx.stack.append(img)
    if ctx.settings["info"]:
        from .commands.io import print_info

        print_info(ctx, img, verbose=ctx.verbose)


def _run_op(ctx: Context, step: Step) -> None:
    cmd = step.command
    need = _ninputs(step)
    if len(ctx.stack) < need:
        raise _too_few(need, ctx.stack)
    inputs = ctx.stack[len(ctx.stack) - need :] if need else []
    del ctx.stack[len(ctx.stack) - need :]
    op = Op(cmd, step.token, list(step.args), cmd.modifiers(step.options), ctx)
    if ctx.verbose:
        ctx.print(f"{PROG}: {step.text()}")
    try:
        result = cmd.impl(op, *inputs)
    except BaseException:
        ctx.stack.extend(inputs)  # --no-error-exit goes on with the stack as it was
        raise
    _push_result(ctx, result, step, inputs)


@contextlib.contextmanager
def _warnings_said(ctx: Context, step: Step):
    """Python warnings raised while `step` runs, said as the command line says
    its own: ``reshadow WARNING: -cmd : message``, one line each (after the
    step, also when it fails; before its error)."""
    import warnings

    with warnings.catch_warnings(record=True) as got:
        # What is said to the user: the library's warnings (UserWarning and
        # its kinds), once per place; not the interpreter's own categories
        # (ResourceWarning, DeprecationWarning ...) that Python hides too
        warnings.simplefilter("ignore")
        warnings.simplefilter("default", UserWarning)
        try:
            yield
        finally:
            for w in got:
                lines = str(w.message).strip().splitlines() or [w.category.__name__]
                ctx.warning(step.display, lines[0])


def run_steps(ctx: Context, steps: list[Step]) -> int:
    """Run one frame's steps in order; errors are caught and printed here.

    The one place commands run: ``--runstats`` times each here
    (``ctx.stats``), reads and writes included.
    """
    pending: Step | None = None  # a command given before its inputs
    pending_index = 0
    stats = ctx.stats

    def run(step: Step, index: int) -> None:
        t0 = stats.start(index) if stats is not None else 0.0
        try:
            with _warnings_said(ctx, step):
                if step.command is None:
                    _read(ctx, step.token, {})
                elif step.command.reads:
                    _read(ctx, step.args[0], step.options)
                else:
                    _run_op(ctx, step)
        finally:
            if stats is not None:
                stats.stop(index, t0)

    current = None
    for index, step in enumerate(steps):
        try:
            current = step
            pushes = step.command is None or step.command.reads
            if pending is not None and not pushes:
                current = pending
                raise _too_few(_ninputs(pending), ctx.stack)
            if (
                not pushes
                and step.command.ninputs
                and len(ctx.stack) < _ninputs(step)
                and pending is None
                and any(s.input_path is not None for s in steps[index + 1 :])
            ):
                pending, pending_index = step, index  # until its inputs are read
                continue
            ctx.later_steps = steps[index + 1 :]
            run(step, index)
            if pending is not None and len(ctx.stack) >= _ninputs(pending):
                current, pending = pending, None
                run(current, pending_index)
        except Exception as exc:  # the one place errors are reported
            message = _user_error(exc)
            if message is None:
                raise
            # a result computed when written (-o) reports the command it is of
            ctx.error(getattr(exc, "reshadow_command", current.display), message)
            ctx.rc = 1
            pending = None
            if not ctx.settings["no_error_exit"]:
                return ctx.rc
    if pending is not None:
        ctx.error(pending.display, str(_too_few(_ninputs(pending), ctx.stack)))
        ctx.rc = 1
    return ctx.rc


def run_frame(
    argv: list[str],
    frame: int | None,
    settings: dict,
    steps: list[Step],
    out,
    err,
    stats: RunStats | None = None,
) -> int:
    """Run the whole command line for one frame (wildcards expanded); `stats`
    adds each command's time to its entry."""
    ctx = Context(f"{PROG} {' '.join(argv)}", settings, out=out, err=err, frame=frame)
    ctx.stats = stats
    concrete = [s.expanded(frame, settings["framepadding"]) for s in steps]
    if settings["dry_run"]:
        ctx.out.write(f"{PROG} {' '.join(s.text() for s in concrete)}\n")
        # Commands that can say what they would do (--job prints its plan)
        for st in concrete:
            hook = getattr(getattr(st.command, "impl", None), "dry_run", None)
            if hook is not None:
                opts = st.command.modifiers(st.options)
                hook(Op(st.command, st.token, list(st.args), opts, ctx))
        return 0
    with _verbose_log(ctx):
        return run_steps(ctx, concrete)


@contextlib.contextmanager
def _verbose_log(ctx: Context):
    """Under -v, the library's INFO messages (how each shadow was darkened,
    what was skipped and why) as ``reshadow: message`` lines, with the
    commands; logging is not imported otherwise."""
    if not ctx.verbose:
        yield
        return
    import logging

    class _Said(logging.Handler):
        def emit(self, record):
            ctx.print(f"{PROG}:   {record.getMessage()}")

    handler = _Said(logging.INFO)
    loggers = [logging.getLogger(n) for n in ("reshadow", "segmentation")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.addHandler(handler)
        lg.setLevel(logging.INFO)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels, strict=True):
            lg.removeHandler(handler)
            lg.setLevel(level)


def run_frame_captured(
    argv: list[str], frame: int | None, display: list[str] | None = None
) -> tuple[int, str, str]:
    """Parse and run the command line for one frame: (rc, stdout, stderr).

    How a frame runs in another process (``--parallel-frames``' pool,
    ``--scheduler``'s workers): what it prints comes back as text. `display`
    is the command line as typed, for messages (default: `argv`).
    """
    settings, steps, _ = parse(argv)
    out, err = io.StringIO(), io.StringIO()
    shown = argv if display is None else display
    rc = run_frame(shown, frame, settings, steps, out, err)
    return rc, out.getvalue(), err.getvalue()


def _frame_worker(job) -> tuple[int, str, str]:
    """Process-pool entry: run one frame, return (rc, stdout, stderr)."""
    argv, frame = job
    try:
        return run_frame_captured(argv, frame)
    except KeyboardInterrupt:  # terminated by the command line, stopping
        from reshadow.io.atomic import remove_temporaries

        remove_temporaries()
        return EXIT_TERMINATED, "", ""


def _worker_init() -> None:
    """A --parallel-frames worker: Ctrl-C is the command line's to handle
    (it stops the workers with SIGTERM, which raises :class:`Terminated`
    here, so that a write under way removes its temporary)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _on_sigterm)


def _stop_workers() -> None:
    """SIGTERM to every worker process of this one (the --parallel-frames
    pool), so that an interrupted run does not wait for their frames."""
    import multiprocessing

    for child in multiprocessing.active_children():
        child.terminate()


class _Progress:
    """A progress bar over frames on stderr (tqdm when it is installed)."""

    def __init__(self, total: int, enabled: bool):
        self.bar = None
        self.total = total
        self.done = 0
        self.enabled = enabled and total > 1
        if self.enabled:
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=total, unit="frame", file=sys.stderr)
            except ImportError:
                self.bar = None

    def update(self) -> None:
        self.done += 1
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.update(1)
        else:
            sys.stderr.write(f"\r{PROG}: frame {self.done}/{self.total}")
            if self.done == self.total:
                sys.stderr.write("\n")
            sys.stderr.flush()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def tune_process() -> None:
    """Process-wide settings of the command line, before anything is read.

    The user's own settings (environment variables) win. Programs that run
    the library in-process the way the command line does (the benchmarks of
    ``examples/``) call it first too.
    """
    # numpy's OpenBLAS starts one spinning thread per core at import; nothing
    # here multiplies matrices larger than 4 x 4, and those threads would
    # compete with OpenImageIO's for the cores
    if "numpy" not in sys.modules:
        for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
            if name in os.environ:
                break
        else:
            os.environ["OPENBLAS_NUM_THREADS"] = "1"


def main(argv: list[str] | None = None, stats: RunStats | None = None) -> int:
    """Run the ``reshadow`` command line; return the exit status.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (without the program name); default ``sys.argv[1:]``,
        as the ``reshadow`` program.
    stats : RunStats, optional
        Filled with the numbers ``--runstats`` prints (each command's time,
        the start-up, the peak memory), with or without the flag; left as
        it was when the command line does not parse.
    """
    tune_process()
    # No gc.freeze() to speed up the exit: OpenImageIO's bindings then report
    # every frozen object as leaked on stderr (console_main skips the
    # teardown instead)
    with _signals():
        try:
            return _main(list(sys.argv[1:] if argv is None else argv), stats)
        except KeyboardInterrupt as exc:
            # Ctrl-C, or SIGTERM (Terminated): the writes under way leave no
            # temporary file, and one line says why the run stopped
            from reshadow.io.atomic import remove_temporaries

            remove_temporaries()
            terminated = isinstance(exc, Terminated)
            sys.stdout.flush()
            sys.stderr.write(
                f"{PROG}: {'terminated' if terminated else 'interrupted'}\n"
            )
            sys.stderr.flush()
            return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED


#: Exit status after Ctrl-C (SIGINT) and SIGTERM: 128 + the signal, as a
#: shell reports a process the signal ended.
EXIT_INTERRUPTED, EXIT_TERMINATED = 130, 143


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread as Ctrl-C raises KeyboardInterrupt,
    so that both stop a run the same way (temporaries removed, one line)."""


def _on_sigterm(signum, frame):
    raise Terminated()


@contextlib.contextmanager
def _signals():
    """SIGTERM raises :class:`Terminated` while the command line runs (in the
    main thread only, where Python receives signals); the handler before is
    put back after."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def console_main() -> None:
    """The ``reshadow`` program: :func:`main` on ``sys.argv``, then a quick exit.

    Once the run is over the process has nothing left to do: every output
    is written, closed and renamed into place, and the command's threads
    are joined. The interpreter's own shutdown would still tear down every
    module (numpy's and OpenImageIO's among them): ~25 ms after a 1080p
    composite that takes ~0.33 s in all. So the exit handlers that
    libraries registered (logging's, coverage's, tempfile's finalizers)
    run, the standard streams are flushed, and the process ends without
    that teardown. A non-daemon thread still running, or a stream that
    cannot be flushed (a closed pipe), takes the interpreter's normal exit
    instead, with its usual waiting and messages.

    The process's allocator is tuned for image-sized arrays first
    (:mod:`oiio_plugins._malloc`).
    """
    from ._malloc import tune_allocator

    tune_allocator()
    rc = main()
    _quick_exit(rc)


def _quick_exit(rc: int) -> None:
    import atexit
    import threading

    others = [t for t in threading.enumerate() if t is not threading.main_thread()]
    run_exit_handlers = getattr(atexit, "_run_exitfuncs", None)  # CPython's
    if run_exit_handlers is None or any(not t.daemon for t in others):
        sys.exit(rc)
    run_exit_handlers()  # and forgets them: the normal exit would not rerun any
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (OSError, ValueError):
        sys.exit(rc)  # the interpreter's exit reports the broken stream
    os._exit(rc)


def _main(argv: list[str], stats: RunStats | None = None) -> int:
    boot = Context(f"{PROG} {' '.join(argv)}", dict(_SETTINGS_DEFAULTS))
    try:
        settings, steps, warnings = parse(argv)
        if settings["help"] or not argv:
            sys.stdout.write(help_text())
            return 0
        if settings["version"]:
            from reshadow import __version__

            sys.stdout.write(f"{PROG} {__version__}\n")
            return 0
        for cmd, message in [*warnings, *_without_values(argv)]:
            boot.warning(cmd, message)
        frames = _frames_of(settings, steps)
    except _ParseError as exc:
        boot.error(exc.command, str(exc))
        return 1
    except ValueError as exc:
        boot.error("-frames", str(exc))
        return 1

    if stats is None and settings.get("runstats"):
        stats = RunStats(_IMPORTED)
    if stats is not None:
        stats.begin(steps)
    rc = _run_chain(argv, settings, steps, frames, boot, stats)
    if stats is not None:
        stats.finish()
        if settings.get("runstats"):  # also after an error, as oiiotool at exit
            sys.stdout.write(stats.report())
    return rc


def _run_chain(
    argv: list[str],
    settings: dict,
    steps: list[Step],
    frames: list,
    boot: Context,
    stats: RunStats | None,
) -> int:
    """Check the paths of every frame, then run the frames."""
    # Checks before anything runs: outputs never overwrite inputs or each
    # other, each frame writes files of its own, and every output directory
    # exists and is writable
    problem = _check_wildcards(steps, frames)
    if problem is not None:
        boot.error(*problem)
        return 1
    good: list[int | None] = []
    rc = 0
    for frame in frames:
        problem = _check_paths(
            [s.expanded(frame, settings["framepadding"]) for s in steps]
        )
        if problem is None:
            good.append(frame)
            continue
        boot.error(*problem)
        rc = 1
        if not settings["skip_bad_frames"]:
            return rc

    if settings.get("scheduler") is not None and not settings["dry_run"]:
        from ._dask import run_frames  # --scheduler: one Dask task per frame

        if stats is not None:
            stats.in_workers = True
        return run_frames(argv, good, settings, run=run_frame_captured, rc=rc)
    progress = _Progress(len(good), settings["progress"] or sys.stderr.isatty())
    try:
        if settings["parallel_frames"] and len(good) > 1 and not settings["dry_run"]:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            if stats is not None:
                stats.in_workers = True
            workers = min(os.cpu_count() or 1, len(good))
            # spawn: OpenImageIO's thread pools do not survive a fork safely
            context = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(
                workers, mp_context=context, initializer=_worker_init
            ) as pool:
                results = pool.map(_frame_worker, [(argv, f) for f in good])
                try:
                    for frame_rc, out, err in results:
                        sys.stdout.write(out)
                        sys.stderr.write(err)
                        progress.update()
                        rc = max(rc, frame_rc)
                        if frame_rc and not settings["skip_bad_frames"]:
                            break
                except KeyboardInterrupt:
                    _stop_workers()
                    pool.shutdown(wait=True, cancel_futures=True)
                    raise
        else:
            for frame in good:
                frame_rc = run_frame(
                    argv, frame, settings, steps, sys.stdout, sys.stderr, stats
                )
                progress.update()
                rc = max(rc, frame_rc)
                if frame_rc and not settings["skip_bad_frames"]:
                    break
    finally:
        progress.close()
    if rc and settings["skip_bad_frames"] and len(frames) > 1 and not settings["quiet"]:
        boot.warning("-skip-bad-frames", "some frames failed (see the errors above)")
    return rc


if __name__ == "__main__":
    console_main()
