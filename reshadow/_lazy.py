"""Package attributes imported on first use.

Importing a package of this project must stay cheap (the command line's
start-up imports none of numpy, numba or OpenImageIO before it reads a
file), so a package names its public API in a table ``{name: module}``
and takes its ``__getattr__`` and ``__dir__`` from :func:`attributes`.
"""

from __future__ import annotations

import importlib

__all__ = ["attributes"]


def attributes(package: str, table: dict):
    """``(__getattr__, __dir__)`` of `package` serving `table` lazily."""

    def __getattr__(name: str):
        if name in table:
            return getattr(importlib.import_module(table[name]), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(table)

    return __getattr__, __dir__
