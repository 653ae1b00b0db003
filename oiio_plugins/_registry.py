"""The command registry: one decorated function per command.

>>> from oiio_plugins._options import Option
>>> from oiio_plugins._registry import command
>>> @command("--mycmd", ninputs=1, help="Do something", options=(
...     Option("strength", float, 1.0, "how much", min=0),
... ))
... def _mycmd(op, a):
...     return op.options.get_float("strength")  # the declared default if not given
>>> COMMANDS["--mycmd"].help
'Do something (options: strength=1) strength: how much (>= 0)'
>>> _ = COMMANDS.pop("--mycmd")

Every module in :mod:`oiio_plugins.commands` is imported by
:func:`load_commands`, so adding a command is adding one function to one of
them (or a new module there). Command modules must not import OpenImageIO,
numpy or other heavy modules at import time: ``reshadow --help`` loads them
all and must start fast.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable

from ._options import Option, Options, format_help

__all__ = [
    "COMMANDS",
    "Command",
    "command",
    "display_name",
    "load_commands",
    "lookup",
]


class Command:
    """One command of the ``reshadow`` command line.

    Attributes
    ----------
    name : str
        The spelling it was registered with (``"--zcomposite"``, ``"-o"``).
    ninputs : int
        Images popped from the stack (in command-line order, A first).
    metavars : tuple of str
        Names of the arguments that follow the command (``("GEOM",)``).
    help : str
        One line; lists every modifier as ``(options: name=default, ...)``
        (generated from `declared`).
    impl : callable or None
        ``impl(op, *images)``; returns an image, a tuple of images (all
        pushed, in order), or None (nothing pushed). None for flags.
    section : str
        Heading under which ``--help`` lists the command.
    options : dict of str to str
        Known modifiers and their defaults, as the help writes them.
    declared : tuple of Option
        The declared modifiers.
    brackets : tuple of str
        Its 'json' options, whose unquoted values run to the matching bracket.
    kind : {'op', 'flag'}
        'flag' commands set a run-wide setting when the command line is
        parsed (``-v``, ``--frames``); 'op' commands run in order.
    ninputs_from : str or None
        A modifier that overrides `ninputs` (``--zcomposite:n=3``).
    aliases : tuple of str
        Other spellings accepted for the command.
    reads, writes : bool
        The first argument is a file the command reads (``-i``) or writes
        (``-o``): checked before anything runs.
    """

    # A plain class, not a dataclass: importing dataclasses (and the inspect
    # module it loads) would add ~10 ms to every command's start-up, before
    # any file is read
    __slots__ = (
        "name", "ninputs", "metavars", "help", "impl", "section", "options",
        "kind", "ninputs_from", "aliases", "reads", "writes", "declared",
        "brackets",
    )  # fmt: skip

    def __init__(
        self,
        name: str,
        ninputs: int,
        metavars: tuple[str, ...],
        help: str,
        impl: Callable | None,
        section: str,
        options: dict | None = None,
        kind: str = "op",
        ninputs_from: str | None = None,
        aliases: tuple[str, ...] = (),
        reads: bool = False,
        writes: bool = False,
        declared: tuple[Option, ...] | None = None,
    ):
        self.name = name
        self.ninputs = ninputs
        self.metavars = metavars
        self.help = help
        self.impl = impl
        self.section = section
        self.options = {} if options is None else options
        self.kind = kind
        self.ninputs_from = ninputs_from
        self.aliases = aliases
        self.reads = reads
        self.writes = writes
        self.declared = declared
        self.brackets = tuple(o.name for o in declared if o.kind == "json")

    def modifiers(self, values: dict[str, str]) -> Options:
        """The modifiers `values` (from :func:`extract_options`) as Options."""
        return Options(values, self.declared)

    def __repr__(self) -> str:
        return f"Command({self.name!r}, ninputs={self.ninputs}, kind={self.kind!r})"

    @property
    def display(self) -> str:
        """The one-dash form used in messages (``-zcomposite``)."""
        return display_name(self.name)


#: Canonical name (two dashes) -> Command, in registration order.
COMMANDS: dict[str, Command] = {}
_ALIASES: dict[str, str] = {}
_LOADED = False


def _canonical(name: str) -> str:
    return "--" + name.lstrip("-")


def display_name(token: str) -> str:
    """``--zcomposite:n=3`` -> ``-zcomposite`` (how oiiotool names commands)."""
    return "-" + token.split(":", 1)[0].lstrip("-")


def command(
    name: str,
    *,
    ninputs: int = 0,
    metavars: tuple[str, ...] | list[str] = (),
    help: str = "",
    section: str = "Other commands",
    options=None,
    kind: str = "op",
    ninputs_from: str | None = None,
    aliases: tuple[str, ...] = (),
    reads: bool = False,
    writes: bool = False,
):
    """Register the decorated function as command `name`.

    Parameters
    ----------
    name : str
        ``"--name"`` or ``"-n"``; both one- and two-dash spellings are
        accepted on the command line.
    ninputs : int
        Images the command pops.
    metavars : sequence of str
        Names of the arguments it reads after itself.
    help : str
        One line: what the command does. The options and what each does
        are appended from `options`.
    section : str
        ``--help`` heading.
    options : sequence of Option, optional
        Every modifier the command reads, declared once; none: the command
        takes no modifier.
    ninputs_from : str, optional
        A declared int option (with ``min >= 1`` and `ninputs` as its
        default) that overrides `ninputs`.

    Raises
    ------
    ValueError, TypeError
        For an inconsistent declaration (an option declared twice, a help
        that lists options as well as `options`, ...).
    """
    declared = tuple(() if options is None else options)
    if not all(isinstance(o, Option) for o in declared):
        raise TypeError(f"options of {name} must be Option declarations")
    names = [o.name for o in declared]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"{name} declares options {twice} twice")
    if "(options:" in help:
        raise ValueError(
            f"help of {name} lists its options: they are generated from options="
        )
    defaults = {o.name: o.default_text for o in declared}
    help = format_help(help, declared)
    if ninputs_from is not None:
        by_name = {o.name: o for o in declared}
        opt = by_name.get(ninputs_from)
        if (
            opt is None
            or opt.kind != "int"
            or opt.default != ninputs
            or opt.min is None
            or opt.min < 1
        ):
            raise ValueError(
                f"ninputs_from of {name} must name a declared int option with "
                f"default {ninputs} and min >= 1"
            )

    def register(impl):
        key = _canonical(name)
        if key in COMMANDS and COMMANDS[key].impl is not impl:
            raise ValueError(f"command {name} is registered twice")
        COMMANDS[key] = Command(
            name,
            int(ninputs),
            tuple(metavars),
            help,
            impl,
            section,
            dict(defaults),
            kind,
            ninputs_from,
            tuple(aliases),
            reads,
            writes,
            declared,
        )
        for alias in aliases:
            _ALIASES[_canonical(alias)] = key
        return impl

    return register


def load_commands() -> dict[str, Command]:
    """Import every module of :mod:`oiio_plugins.commands` (once)."""
    global _LOADED
    if not _LOADED:
        package = importlib.import_module("oiio_plugins.commands")
        for name in _module_names(package):
            if not name.startswith("_"):
                importlib.import_module(f"{package.__name__}.{name}")
        _LOADED = True
    return COMMANDS


def _module_names(package) -> list[str]:
    """Sorted names of the modules of `package`.

    A directory is listed directly: ``pkgutil.iter_modules`` imports the
    inspect module (~6 ms of every command's start-up); other importers (a
    zip file) go through pkgutil.
    """
    names = set()
    for path in package.__path__:
        if not os.path.isdir(path):
            import pkgutil

            names.update(m.name for m in pkgutil.iter_modules([path]))
            continue
        for entry in os.listdir(path):
            stem, ext = os.path.splitext(entry)
            if ext == ".py" and stem.isidentifier() and stem != "__init__":
                names.add(stem)
            elif os.path.isfile(os.path.join(path, entry, "__init__.py")):
                names.add(entry)
    return sorted(names)


def lookup(token: str) -> Command | None:
    """The command a token names (``-zcomposite:n=3`` too), or None."""
    load_commands()
    key = _canonical(token.split(":", 1)[0])
    key = _ALIASES.get(key, key)
    return COMMANDS.get(key)
