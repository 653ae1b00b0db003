"""Command modifiers in oiiotool's grammar: ``--cmd:name=value:name2='a:b'``.

The grammar follows ``Oiiotool::extract_options``: everything up to the first
``:`` is the command; each modifier is an identifier, ``=``, and a value that
runs to the next ``:`` unless it starts with a single or double quote, in
which case it runs to the matching quote (a backslash escapes a quote) and
may contain ``:``. Pieces that are not ``name=value`` are skipped, as
oiiotool does.

One deliberate change from oiiotool: a modifier the command does not know is
reported as a warning (oiiotool silently ignores it, so a typo such as
``:biass=0.1`` would go unnoticed).
"""

from __future__ import annotations

import re
from collections.abc import Mapping

__all__ = [
    "CommandError",
    "Options",
    "extract_options",
    "parse_option_defaults",
]

_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off"}


class CommandError(Exception):
    """A command could not run: bad arguments, modifiers or stack state."""


def _quoted(text: str, i: int) -> tuple[str, int] | None:
    """Value between the quote at ``text[i]`` and its match; None if unclosed."""
    quote = text[i]
    out = []
    j = i + 1
    while j < len(text):
        c = text[j]
        if c == "\\" and j + 1 < len(text) and text[j + 1] in (quote, "\\"):
            out.append(text[j + 1])
            j += 2
            continue
        if c == quote:
            return "".join(out), j + 1
        out.append(c)
        j += 1
    return None


def extract_options(token: str) -> tuple[str, dict[str, str]]:
    """Split a command token into its name and its modifiers.

    Parameters
    ----------
    token : str
        For example ``"--reshadow:bias=0.01:engine='embree'"``.

    Returns
    -------
    name : str
        The command as written, without modifiers (``"--reshadow"``).
    options : dict of str to str
        Modifier values, quotes removed (``{"bias": "0.01", "engine": "embree"}``).
        A later modifier of the same name replaces an earlier one.

    Examples
    --------
    >>> extract_options("--reshadow:bias=0.01:engine='embree'")
    ('--reshadow', {'bias': '0.01', 'engine': 'embree'})
    >>> extract_options('-o:name="a:b":half=1')
    ('-o', {'name': 'a:b', 'half': '1'})
    """
    head, sep, rest = token.partition(":")
    options: dict[str, str] = {}
    if not sep:
        return head, options
    i = 0
    n = len(rest)
    while i <= n:
        # One modifier: identifier '=' value (quoted or up to the next ':')
        m = _IDENT.match(rest, i)
        value = None
        if m and m.end() < n and rest[m.end()] == "=":
            j = m.end() + 1
            if j < n and rest[j] in "'\"":
                q = _quoted(rest, j)
                if q is not None:
                    value, j = q  # an unclosed quote is no modifier: skip it
            else:
                k = rest.find(":", j)
                k = n if k < 0 else k
                value, j = rest[j:k], k
            if value:
                options[m.group(0)] = value
            i = j
        # Skip to the next ':' (oiiotool ignores anything that is not name=value)
        k = rest.find(":", i)
        if k < 0:
            break
        i = k + 1
    return head, options


def parse_option_defaults(help_text: str) -> dict[str, str]:
    """Modifier names and defaults from a help's ``(options: a=1, b=x, c)``.

    A name without ``=`` has no default (an empty string).

    >>> parse_option_defaults("Blur (options: kernel=gaussian, n=2)")
    {'kernel': 'gaussian', 'n': '2'}
    """
    m = re.search(r"\(options:\s*([^)]*)\)", help_text)
    if not m:
        return {}
    out: dict[str, str] = {}
    for piece in m.group(1).split(","):
        piece = piece.strip()
        if not piece:
            continue
        name, _, default = piece.partition("=")
        name = name.strip()
        if _IDENT.fullmatch(name):
            out[name] = default.strip()
    return out


class Options(Mapping):
    """A command's modifiers, read through typed getters with defaults.

    Parameters
    ----------
    values : dict of str to str
        As returned by :func:`extract_options`.
    known : iterable of str, optional
        The modifiers the command understands; others are listed by
        :meth:`unknown`. None means every name is known.
    """

    def __init__(self, values: dict[str, str] | None = None, known=None):
        self._values = dict(values or {})
        self._known = None if known is None else set(known)

    def __getitem__(self, key: str) -> str:
        return self._values[key]

    def __iter__(self):
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __repr__(self) -> str:
        return f"Options({self._values!r})"

    def unknown(self) -> list[str]:
        """Names given that the command does not know, in the order given."""
        if self._known is None:
            return []
        return [k for k in self._values if k not in self._known]

    def _convert(self, name: str, default, kind: str, convert):
        if name not in self._values:
            return default
        text = self._values[name]
        try:
            return convert(text)
        except (TypeError, ValueError):
            raise CommandError(
                f"Invalid value {text!r} for modifier {name!r} (expected {kind})"
            ) from None

    def get_str(self, name: str, default: str | None = None) -> str | None:
        """The value as given, or `default`."""
        return self._values.get(name, default)

    def get_float(self, name: str, default: float | None = None) -> float | None:
        """The value as a float, or `default`; CommandError if not a number."""
        return self._convert(name, default, "float", float)

    def get_int(self, name: str, default: int | None = None) -> int | None:
        """The value as an int, or `default`; CommandError if not an integer."""
        return self._convert(name, default, "int", lambda t: int(t.strip(), 10))

    def get_bool(self, name: str, default: bool = False) -> bool:
        """1/0, true/false, yes/no, on/off, or `default`."""

        def convert(text: str) -> bool:
            low = text.strip().lower()
            if low in _TRUE:
                return True
            if low in _FALSE:
                return False
            raise ValueError(text)

        return self._convert(name, default, "0 or 1", convert)
