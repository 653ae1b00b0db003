"""What the command line checks before anything runs: the frames of a
sequence, that every output has a wildcard where frames need one, that no
output overwrites an input and every output directory is writable, and the
modifiers given without a value."""

from __future__ import annotations

import os

from reshadow import frames as _frames

from ._cmdline import Step, _ParseError
from ._registry import lookup


def _frames_of(settings: dict, steps: list[Step]) -> list[int | None]:
    """--frames, else the frames on disk of the first input sequence, else [None]."""
    if settings["frames"] is not None:
        return _frames.parse_frames(settings["frames"])
    words = [a for s in steps for a in ([s.token] if s.command is None else s.args)]
    if not any(_frames.has_wildcard(w) for w in words):
        return [None]
    for s in steps:
        path = s.input_path
        if path and _frames.has_wildcard(path):
            found = _frames.find_frames(path, settings["framepadding"])
            if not found:
                raise _ParseError(
                    s.display, f"no files match {path} (give the range with --frames)"
                )
            return found
    raise _ParseError(
        "-frames", "wildcards but no input sequence: give the range with --frames"
    )


def _same_file(a: str, b: str) -> bool:
    if os.path.exists(a) and os.path.exists(b):
        return os.path.samefile(a, b)
    return os.path.realpath(a) == os.path.realpath(b)


def _files_of(path: str) -> list[str]:
    """The files an image path stands for: a PNG and its depth sidecar
    (``x.png`` and ``x.Z.png``, by the contract), else the path itself."""
    stem, ext = os.path.splitext(path)
    if ext.lower() == ".png":
        return [path, f"{stem}.Z{ext}"]
    return [path]


def _step_inputs(step: Step) -> list[str]:
    """Every file a step reads: its image (a PNG's sidecar too), ``:depth=``,
    and what a command declares it reads (--job: its layers)."""
    found: list[str] = []
    if step.input_path is not None:
        found += _files_of(step.input_path)
        if step.command is not None and step.options.get("depth"):
            found += _files_of(step.options["depth"])
    hook = getattr(getattr(step.command, "impl", None), "file_paths", None)
    if hook is not None:
        found += hook(list(step.args), dict(step.options))[0]
    return found


def _step_outputs(step: Step) -> list[str]:
    """Every file a step writes (a PNG's sidecar too; --job: the job's)."""
    found: list[str] = []
    out = step.output_path
    if out is not None:
        found += _files_of(out) if step.command.name == "-o" else [out]
    hook = getattr(getattr(step.command, "impl", None), "file_paths", None)
    if hook is not None:
        found += hook(list(step.args), dict(step.options))[1]
    return found


def _check_paths(steps: list[Step]) -> tuple[str, str] | None:
    """Check outputs and inputs before anything runs: (command, message) or None.

    No output replaces an input (a PNG's depth sidecar included), and no two
    outputs of the command line are the same file.
    """
    inputs = [p for s in steps for p in _step_inputs(s)]
    written: list[str] = []
    for step in steps:
        path = step.input_path
        if path is not None and not os.path.exists(path):
            if not any(_same_file(path, w) for w in written):  # made earlier
                return step.display, f"{path}: no such file"
        targets = _step_outputs(step)
        for target in targets:
            for path in inputs:
                if _same_file(target, path):
                    via = f" ({target} is the same file)" if target != path else ""
                    return step.display, (
                        f"refusing to overwrite the input {path}{via} (write elsewhere)"
                    )
            for earlier in written:
                if _same_file(target, earlier):
                    return step.display, (
                        f"{target}: written twice by this command line (another "
                        "output, or a PNG's depth sidecar, is the same file)"
                    )
        out = step.output_path
        if out is not None:
            problem = _output_problem(out)
            if problem is not None:
                return step.display, problem
        written += targets
    return None


def _output_problem(out: str) -> str | None:
    directory = os.path.dirname(out) or "."
    if not os.path.exists(directory):
        return f"{out}: output directory {directory} does not exist"
    if not os.path.isdir(directory):
        return f"{out}: {directory} is not a directory"
    if not os.access(directory, os.W_OK):
        return f"{out}: output directory {directory} is not writable"
    if os.path.isdir(out):
        return f"{out}: is a directory"
    return None


def _without_values(argv: list[str]) -> list[tuple[str, str]]:
    """(command, warning) for each known modifier given without a value
    (``--reshadow:strength``): oiiotool's grammar skips it, so it reads as
    its default."""
    from ._options import extract_options

    found = []
    for tok in argv:
        if not (tok.startswith("-") and ":" in tok):
            continue
        cmd = lookup(tok.partition(":")[0])
        if cmd is None:
            continue
        _, options = extract_options(tok, cmd.brackets)
        for name in cmd.modifiers(options).without_value():
            option = next(o for o in cmd.declared if o.name == name)
            default = option.default_text
            found.append(
                (
                    cmd.display,
                    f"modifier {name!r} has no value and is ignored (write "
                    f"{name}=VALUE{'; default: ' + default if default else ''})",
                )
            )
    return found


def _check_wildcards(steps: list[Step], frames: list) -> tuple[str, str] | None:
    """A frame range writes each frame to a file of its own: (command,
    message) for an output without a wildcard, or None."""
    if len(frames) < 2:
        return None
    for step in steps:
        out = step.output_path
        if out is not None and not _frames.has_wildcard(out):
            return step.display, (
                f"{out}: every frame of {len(frames)} would write this one file "
                "(a frame range needs a wildcard in every output: "
                f"{_frames_example(out)})"
            )
    return None


def _frames_example(out: str) -> str:
    stem, ext = os.path.splitext(out)
    return f"{stem}.#{ext}"
