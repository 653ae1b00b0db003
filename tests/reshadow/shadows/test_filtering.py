"""Tests of reshadow.shadows.filtering: the thesis' box and weighted filters."""

from __future__ import annotations

import numpy as np
import pytest
from _tolerances import atol

from reshadow.shadows.filtering import FILTERS, filter_shadow_map


def with_black(n, size=3):
    """A white map whose centre pixel has `n` black neighbours (w = 1)."""
    s = np.ones((size, size), np.float32)
    ring = [(0, 0), (0, 1), (0, 2), (1, 2), (2, 2), (2, 1), (2, 0), (1, 0)]
    for r, c in ring[:n]:
        s[r, c] = 0.0
    return s


@pytest.mark.parametrize("n", range(9))
def test_box_ratio(n):
    out = filter_shadow_map(with_black(n), kind="box")
    assert out[1, 1] == pytest.approx(1 - n / 8, abs=atol(np.float32))


@pytest.mark.parametrize("n", range(9))
def test_weighted_twenty_percent(n):
    out = filter_shadow_map(with_black(n), kind="weighted")
    assert out[1, 1] == pytest.approx(max(0.0, 1 - 0.2 * n), abs=1e-6)


def test_black_stays_black_and_white_far_stays_white():
    s = np.ones((9, 9), np.float32)
    s[4, 4] = 0
    for kind in ("box", "weighted"):
        out = filter_shadow_map(s, kind=kind)
        assert out[4, 4] == 0 and out[0, 0] == 1 and out[3, 3] < 1


def test_weighted_wider_saturates_at_five_eighths():
    s = np.ones((5, 5), np.float32)
    flat = s.reshape(-1)
    idx = [i for i in range(25) if i != 12]
    flat[idx[:15]] = 0  # 15 of 24 = 5/8 black
    assert filter_shadow_map(s, kind="weighted", width=2)[2, 2] == pytest.approx(0.0)
    flat[idx[14]] = 1  # 14 of 24
    v = filter_shadow_map(s, kind="weighted", width=2)[2, 2]
    assert v == pytest.approx(1 - 14 / 15, abs=1e-6)


def test_no_depth_excluded_from_counts():
    s = with_black(4)
    s[2, :] = np.nan  # three white neighbours have no depth
    s[1, 2] = np.nan  # nor has one black one
    out = filter_shadow_map(s, kind="box")
    # Neighbours with depth: 3 black + (1, 0) white
    assert out[1, 1] == pytest.approx(1 - 3 / 4, abs=1e-6)
    assert np.isnan(out[2]).all()


@pytest.mark.parametrize("kind", FILTERS)
def test_all_filters_range_and_nan(kind, rng):
    s = (rng.rand(20, 24) > 0.5).astype(np.float32)
    s[5, 5] = np.nan
    z = rng.rand(20, 24) + 2
    out = filter_shadow_map(s, kind=kind, width=2, depth=z)
    assert out.dtype == np.float32
    good = np.isfinite(s)
    assert np.isnan(out[~good]).all() and np.isfinite(out[good]).all()
    assert out[good].min() >= 0 and out[good].max() <= 1


def test_bilateral_respects_depth_edges():
    s = np.ones((10, 10), np.float32)
    s[:, :5] = 0
    z = np.where(np.arange(10)[None, :] < 5, 1.0, 10.0) * np.ones((10, 1))
    out = filter_shadow_map(s, kind="bilateral", width=2, depth=z)
    assert out[:, 5:].min() > 0.99
    out = filter_shadow_map(s, kind="gaussian", width=2)
    assert out[:, 5].max() < 0.9


def test_none_is_identity(rng):
    s = rng.rand(4, 5).astype(np.float32)
    assert np.array_equal(filter_shadow_map(s, kind="none"), s)


def test_validation():
    with pytest.raises(ValueError, match="non-empty 2-D"):
        filter_shadow_map(np.ones(3))
    with pytest.raises(ValueError, match="`width` must be"):
        filter_shadow_map(np.ones((3, 3)), width=0)
    with pytest.raises(ValueError, match="`kind` must be one of"):
        filter_shadow_map(np.ones((3, 3)), kind="median")
