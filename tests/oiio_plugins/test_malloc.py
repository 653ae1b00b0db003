"""The command line's allocator tuning (oiio_plugins._malloc)."""

from __future__ import annotations

import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="glibc's allocator"
)

#: In a child: allocate three 20 MB arrays (tuned or not) and count the
#: mappings of 20 MB or more that are not the heap, before and after
_CHILD = """
import sys
import numpy as np
from oiio_plugins._malloc import tune_allocator

def big_maps():
    n = 0
    for line in open("/proc/self/maps"):
        parts = line.split()
        lo, hi = (int(x, 16) for x in parts[0].split("-"))
        if hi - lo >= 20 << 20 and (len(parts) < 6 or parts[5] != "[heap]"):
            n += 1
    return n

tuned = tune_allocator() if sys.argv[1] != "plain" else False
before = big_maps()
if sys.argv[1] == "thread":
    # a thread's arrays (the second receiver's): from the same heap, or
    # from an arena of the thread's own (a mapping of its own)
    import threading

    keep = []
    t = threading.Thread(target=lambda: keep.append(np.ones(20 << 17)))
    t.start()
    t.join()
elif sys.argv[1] == "command":
    # the command line's own start keeps the thresholds: 40 MB arrays,
    # over glibc's default largest heap block (32 MB)
    import contextlib
    import io

    from oiio_plugins import cli

    with contextlib.redirect_stdout(io.StringIO()):
        cli.main(["--help"])
    keep = [np.ones(40 << 17) for _ in range(3)]
else:
    keep = [np.ones(20 << 17) for _ in range(3)]  # 20 MB each, touched
print(tuned, big_maps() - before)
"""


def _run(mode, **env):
    import os

    environ = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}
    environ.pop("GLIBC_TUNABLES", None)
    environ.update(env)
    out = subprocess.run([sys.executable, "-c", _CHILD, mode], capture_output=True,
                         text=True, env=environ, check=True)  # fmt: skip
    tuned, new_maps = out.stdout.split()
    return tuned == "True", int(new_maps)


def test_tuned_arrays_come_from_the_heap():
    import ctypes

    try:
        ctypes.CDLL(None).gnu_get_libc_version  # noqa: B018
    except AttributeError:
        pytest.skip("not glibc")
    assert _run("plain") == (False, 3)  # each array its own fresh mapping
    assert _run("tune") == (True, 0)  # reusable heap memory
    assert _run("thread") == (True, 0)  # a thread's too
    assert _run("command") == (True, 0)  # after the command line's start


def test_the_users_own_settings_are_kept():
    assert _run("tune", MALLOC_TOP_PAD_="0") == (False, 3)
    assert _run("tune", MALLOC_ARENA_MAX="4") == (False, 3)
