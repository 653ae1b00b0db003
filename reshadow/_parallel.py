"""Numpy work split over the CPUs: chunks of rows, each in a thread.

Numpy's element-wise loops release the GIL, so chunks of a long array run
side by side in threads; each element's arithmetic is the same whatever
the chunk, so the result is the same array bit for bit.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

__all__ = ["threads", "over_chunks"]

#: Fewest elements a chunk takes: below this a thread's start-up and the
#: per-call overheads of numpy outweigh what the second CPU gives.
MIN_CHUNK = 1 << 16


def threads() -> int:
    """CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def over_chunks(n: int, fn: Callable[[int, int], None], *, most: int = 8) -> None:
    """``fn(lo, hi)`` over consecutive ranges covering range(n), each at
    least ``MIN_CHUNK`` long, at most `most` (and one a CPU) at once; in
    this thread alone when one range covers it. `fn` writes its own part
    of the output: the ranges never overlap."""
    k = max(1, min(threads(), most, n // MIN_CHUNK))
    if k == 1:
        fn(0, n)
        return
    edges = [n * i // k for i in range(k + 1)]
    with ThreadPoolExecutor(k) as pool:
        done = [pool.submit(fn, edges[i], edges[i + 1]) for i in range(k)]
        for f in done:
            f.result()
