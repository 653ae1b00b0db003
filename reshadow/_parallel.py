"""Work split over the CPUs: chunks of rows, or whole passes, in threads.

Numpy's element-wise loops and the C kernels (``_reshadow_native``)
release the GIL, so chunks of a long array run side by side in threads; each element's
arithmetic is the same whatever the chunk, so the result is the same array
bit for bit. Values that threads share are made once (:class:`once`).
"""

from __future__ import annotations

import glob
import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

__all__ = ["threads", "over_chunks", "once", "Beside", "numba_threadsafe"]

#: Fewest elements a chunk takes: below this a thread's start-up and the
#: per-call overheads of numpy outweigh what the second CPU gives.
MIN_CHUNK = 1 << 16


def threads() -> int:
    """CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def numba_threadsafe() -> bool:
    """Whether numba's parallel kernels may run in two threads at once.

    numba takes the TBB, then the OpenMP, then its own "workqueue"
    threading layer, the first that loads; the workqueue layer ends the
    process when two threads launch parallel kernels at once. This tells,
    without importing numba, whether ``NUMBA_THREADING_LAYER`` asks for
    the workqueue or numba ships neither of the other two.
    """
    import importlib.util

    layer = os.environ.get("NUMBA_THREADING_LAYER", "default").strip().lower()
    if layer == "workqueue":
        return False
    try:
        spec = importlib.util.find_spec("numba")
    except (ImportError, ValueError):
        spec = None
    if spec is None or not spec.submodule_search_locations:
        return True  # no numba: no numba kernel runs
    ufunc = os.path.join(spec.submodule_search_locations[0], "np", "ufunc")
    pools = ("tbbpool", "omppool")
    return any(glob.glob(os.path.join(ufunc, f"{pool}*")) for pool in pools)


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


class once:
    """A cached property made once per instance, whichever threads ask.

    The first thread to ask makes the value under the instance's own lock
    for the property; the others wait for it and read it. (The standard
    library's ``cached_property`` of Python 3.11 holds one lock for every
    instance of the class: two threads making the property of two
    instances would take turns.) The value lives in the instance's
    ``__dict__`` under the property's name, where later reads find it
    first.
    """

    def __init__(self, fn: Callable):
        self.fn = fn
        self.name = fn.__name__
        self.__doc__ = fn.__doc__

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        d = obj.__dict__
        # setdefault is one step under the GIL: every thread gets one lock
        lock = d.setdefault(f"_once_lock_{self.name}", threading.Lock())
        with lock:
            if self.name not in d:
                d[self.name] = self.fn(obj)
        return d[self.name]


class Beside:
    """``fn(*args, **kwargs)`` run in a thread of its own, started now.

    :meth:`result` waits for it and returns its value or raises its error
    in the caller's thread. The thread is a daemon: a caller that stops on
    an error of its own (Ctrl-C included) need not wait for it, and a
    process that exits does not.
    """

    def __init__(self, fn: Callable, *args, thread_name: str = "reshadow", **kwargs):
        self._value = self._error = None

        def run():
            try:
                self._value = fn(*args, **kwargs)
            except BaseException as exc:  # raised in result()'s thread
                self._error = exc

        self._thread = threading.Thread(target=run, name=thread_name, daemon=True)
        self._thread.start()

    def result(self):
        """The value of the call, once it has returned (its error if not)."""
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._value
