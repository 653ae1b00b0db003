"""Debug messages of the modules a single command line loads, without logging.

Importing :mod:`logging` costs a few milliseconds of a command's start-up. A
program that never imported it has configured no handler, and logging's
last-resort handler prints warnings and errors only: a debug message could go
nowhere, so it is dropped without importing the module.
"""

from __future__ import annotations

import sys


def debug(name: str, msg: str, *args) -> None:
    """``logging.getLogger(name).debug(msg, *args)`` once logging is loaded."""
    logging = sys.modules.get("logging")
    if logging is not None:
        logging.getLogger(name).debug(msg, *args)
