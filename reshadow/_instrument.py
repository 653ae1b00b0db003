"""Work counters: how many rays, triangles and pixels each stage handled.

Tests read these to check that work a job does not need is really skipped
(counting work, not timing it). Counting costs one integer add per call.
"""

from __future__ import annotations

from collections import Counter
from contextlib import contextmanager

__all__ = ["counters", "count", "counting"]

#: Global counters, keyed by stage name ("rays", "bvh_builds", "triangles", ...).
counters: Counter = Counter()


def count(name: str, n: int = 1) -> None:
    """Add `n` to counter `name`."""
    counters[name] += int(n)


@contextmanager
def counting():
    """Reset the counters, yield them, and leave them for inspection."""
    counters.clear()
    yield counters
