"""Chunks of rows in threads (tests mirror reshadow/_parallel.py)."""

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
