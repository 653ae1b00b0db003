"""reshadow.arrays: helpers shared by the core and segmentation."""

from __future__ import annotations

import numpy as np
import pytest

from reshadow.arrays import abs_max_rows, masked_rows, nonzero_pixels, pixel_values


@pytest.mark.parametrize("shape", [(37, 53), (1, 9), (9, 1), (0, 4), (4, 0)])
@pytest.mark.parametrize("fill", [0.0, 0.1, 0.9, 1.0])
def test_nonzero_pixels_is_numpys_nonzero(shape, fill):
    rng = np.random.default_rng(int(100 * fill) + shape[0])
    mask = rng.random(shape) < fill
    wide = np.zeros((shape[0], 2 * shape[1]), bool)
    wide[:, ::2] = mask
    strided = wide[:, ::2]  # a view: every other column
    for m in (mask, np.asfortranarray(mask), strided):
        got, want = nonzero_pixels(m), np.nonzero(m)
        for g, w in zip(got, want, strict=True):
            assert g.dtype == w.dtype
            np.testing.assert_array_equal(g, w)


def test_nonzero_pixels_takes_a_2d_mask_only():
    with pytest.raises(ValueError, match="2-D"):
        nonzero_pixels(np.ones(5, bool))


@pytest.mark.parametrize(
    "shape", [(37, 53, 3), (1, 9, 2), (0, 4, 3), (5, 6, 1), (5, 6, 0)]
)
def test_masked_rows_is_boolean_indexing(shape):
    rng = np.random.default_rng(shape[0])
    a = rng.normal(size=shape)
    mask = rng.random(shape[:2]) < 0.4
    for grid in (a, np.asfortranarray(a), a[:, ::-1]):
        got = masked_rows(grid, mask)
        assert got.dtype == grid.dtype
        np.testing.assert_array_equal(got, grid[mask])
    with pytest.raises(ValueError, match="over"):
        masked_rows(a, mask[:, :-1] if shape[1] else mask[:-1])


def test_abs_max_rows_is_the_reduction():
    rng = np.random.default_rng(4)
    a = rng.normal(size=(1000, 3)) * 10.0 ** rng.uniform(-5, 5, (1000, 3))
    a[::7, 1] = np.nan
    a[::11, 2] = -np.inf
    a[::13] = -0.0
    for k in (1, 2, 3):
        got, want = abs_max_rows(a[:, :k]), np.abs(a[:, :k]).max(-1)
        np.testing.assert_array_equal(got, want)
        assert np.array_equal(np.signbit(got), np.signbit(want))
    with pytest.raises(ValueError, match="k >= 1"):
        abs_max_rows(np.ones((3, 0)))


def test_pixel_values_are_the_fancy_index():
    rng = np.random.default_rng(6)
    a = rng.normal(size=(31, 47, 3))
    rows, cols = rng.integers(0, 31, 500), rng.integers(0, 47, 500)
    for grid in (a, a[..., 0].copy(), np.asfortranarray(a), a[:, ::-1],
                 np.broadcast_to(a[:1], a.shape)):  # fmt: skip
        want = grid[rows, cols]
        got = pixel_values(grid, rows, cols)
        assert got.dtype == grid.dtype
        np.testing.assert_array_equal(got, want)
        out = np.empty_like(want)
        assert pixel_values(grid, rows, cols, out=out) is out
        np.testing.assert_array_equal(out, want)
    with pytest.raises(ValueError, match="M, N"):
        pixel_values(np.ones(4), rows, cols)
