"""Work counters: how many rays, triangles and pixels each stage handled.

Tests read these to check that work a job does not need is really skipped
(counting work, not timing it). Counting costs one integer add per call,
under a lock: the two receivers of a pair may be shaded in two threads,
and a read, an add and a write are three steps.
"""

from __future__ import annotations

import threading
from collections import Counter
from contextlib import contextmanager

__all__ = ["counters", "count", "counting"]

#: Global counters, keyed by stage name ("rays", "bvh_builds", "triangles", ...).
counters: Counter = Counter()

_lock = threading.Lock()


def count(name: str, n: int = 1) -> None:
    """Add `n` to counter `name`."""
    n = int(n)
    with _lock:
        counters[name] += n


@contextmanager
def counting():
    """Reset the counters, yield them, and leave them for inspection."""
    counters.clear()
    yield counters
