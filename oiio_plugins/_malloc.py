"""The ``reshadow`` process's allocator, tuned for image-sized arrays.

A command allocates and frees arrays of one image's size (tens of MB at
1080p) over and over. glibc serves every block over its mmap threshold
(128 KB, rising after frees to at most 32 MB) with a fresh mapping and
unmaps it on free, so each new array is zeroed page by page by the kernel
again, in system time on the command's critical path. With the
threshold above a 4K image's largest arrays (256 MB, or glibc's
documented maximum, 32 MB, where a C library refuses more), and freed
memory kept for reuse (not trimmed until 1 GB lies free at the heap's
top), those arrays come from memory the process already has. Every
thread allocates from the one heap (glibc gives each further thread an
arena of its own, whose freed blocks no other thread reuses): a reshadow
shades its two receivers in two threads, and their arrays then come from
and go back to the same memory.

Only the command line does this, in its own process (``console_main``):
the Python API leaves its host's allocator alone. A user who sets glibc's
own ``MALLOC_*`` variables or ``GLIBC_TUNABLES`` keeps them.
"""

from __future__ import annotations

import os
import sys

__all__ = ["tune_allocator"]

#: mallopt parameters (glibc's malloc.h)
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD, _M_ARENA_MAX = -1, -2, -3, -8

#: mmap thresholds tried in turn: above a 4K image's (H, W, 3) float64
#: arrays (200 MB), then glibc's documented maximum on 64-bit systems
#: (DEFAULT_MMAP_THRESHOLD_MAX), which every glibc takes
_MMAP_THRESHOLDS = (256 << 20, 32 << 20)

#: Free memory at the heap's top kept rather than returned to the system
_TRIM_THRESHOLD = 1 << 30

#: Extra memory asked for each time the heap grows (fewer, larger requests)
_TOP_PAD = 64 << 20

_USER_SETTINGS = (
    "GLIBC_TUNABLES", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_",
    "MALLOC_TOP_PAD_", "MALLOC_MMAP_MAX_", "MALLOC_ARENA_MAX",
)  # fmt: skip


def tune_allocator() -> bool:
    """Set glibc's thresholds for image-sized arrays (module docstring).

    Returns
    -------
    bool
        True if they were set: False on a C library without glibc's
        ``mallopt``, or where the user set the allocator's own variables.
    """
    if not sys.platform.startswith("linux") or any(
        k in os.environ for k in _USER_SETTINGS
    ):
        return False
    import ctypes

    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
        libc.gnu_get_libc_version  # noqa: B018 - glibc's own symbol: not musl
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    # mallopt returns 1 when it takes a value
    threshold = any(mallopt(_M_MMAP_THRESHOLD, v) == 1 for v in _MMAP_THRESHOLDS)
    trim = mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD) == 1
    pad = mallopt(_M_TOP_PAD, _TOP_PAD) == 1
    one_heap = mallopt(_M_ARENA_MAX, 1) == 1
    return threshold and trim and pad and one_heap
