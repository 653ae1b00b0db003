"""Chunks of rows in threads (tests mirror reshadow/_parallel.py)."""

import threading
import time

import numpy as np
import pytest

from reshadow import _parallel


@pytest.mark.parametrize(
    "n", [0, 1, _parallel.MIN_CHUNK - 1, 5 * _parallel.MIN_CHUNK + 7]
)
def test_the_ranges_cover_every_row_once(n, monkeypatch):
    monkeypatch.setattr(_parallel, "threads", lambda: 4)
    seen = np.zeros(n, np.int64)
    ranges = []

    def fn(lo, hi):
        ranges.append((lo, hi))
        seen[lo:hi] += 1

    _parallel.over_chunks(n, fn)
    assert (seen == 1).all()
    assert len(ranges) == max(1, min(4, n // _parallel.MIN_CHUNK))
    assert all(hi - lo >= min(n, _parallel.MIN_CHUNK) for lo, hi in ranges)


def test_an_error_in_a_chunk_is_raised(monkeypatch):
    monkeypatch.setattr(_parallel, "threads", lambda: 2)

    def fn(lo, hi):
        if lo > 0:
            raise ValueError("chunk")

    with pytest.raises(ValueError, match="chunk"):
        _parallel.over_chunks(4 * _parallel.MIN_CHUNK, fn)


class _Made:
    def __init__(self, wait=None):
        self.calls, self.wait = [], wait

    @_parallel.once
    def value(self):
        """The value."""
        self.calls.append(threading.current_thread().name)
        if self.wait is not None:
            self.wait()
        time.sleep(0.01)  # long enough for the other threads to ask meanwhile
        return object()


def _at_once(fns):
    out = [None] * len(fns)

    def run(i):
        out[i] = fns[i]()

    threads = [threading.Thread(target=run, args=(i,)) for i in range(len(fns))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return out


def test_once_is_made_once_whichever_threads_ask():
    m = _Made()
    got = _at_once([lambda: m.value] * 6)
    assert len(m.calls) == 1
    assert all(g is got[0] for g in got) and m.value is got[0]
    assert _Made.value.__doc__ == "The value."


def test_once_makes_two_instances_at_the_same_time():
    # Each instance has its own lock: two makers meet at the barrier (one
    # lock for the class would make the second wait for the first, and the
    # barrier would break)
    meet = threading.Barrier(2, timeout=10)
    a, b = _Made(meet.wait), _Made(meet.wait)
    got = _at_once([lambda: a.value, lambda: b.value])
    assert got[0] is not got[1] and len(a.calls) == len(b.calls) == 1


def test_once_that_raises_raises_again():
    class Failing:
        calls = 0

        @_parallel.once
        def value(self):
            Failing.calls += 1
            raise RuntimeError("no value")

    f = Failing()
    for _ in range(2):
        with pytest.raises(RuntimeError, match="no value"):
            f.value  # noqa: B018 - the property is the call
    assert Failing.calls == 2


def test_beside_returns_the_value_or_raises_the_error_in_the_caller():
    job = _parallel.Beside(lambda x, *, y: (threading.current_thread().name, x + y),
                           1, y=2, thread_name="side")  # fmt: skip
    assert job.result() == ("side", 3)

    def fail():
        raise ValueError("in the thread")

    with pytest.raises(ValueError, match="in the thread"):
        _parallel.Beside(fail).result()
