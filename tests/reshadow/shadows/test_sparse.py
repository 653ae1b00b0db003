"""Sparse receivers: the lattice refinement shared by the sparse passes."""

import numpy as np
import pytest

from reshadow._constants import RECEIVER_DEPTH_REL, RECEIVER_SPREAD
from reshadow.shadows.sparse import finer_step, lattice, refine


def test_lattice_holds_every_step_th_index_and_the_last():
    assert lattice(9, 4).tolist() == [0, 4, 8]
    assert lattice(10, 4).tolist() == [0, 4, 8, 9]
    assert lattice(1, 8).tolist() == [0]


STEPS = [(8, 4), (4, 2), (2, 1), (6, 3), (9, 3), (5, 1), (7, 1), (1, 1)]


@pytest.mark.parametrize(("step", "finer"), STEPS)
def test_each_finer_lattice_holds_the_coarser(step, finer):
    assert finer_step(step) == finer
    if finer > 1:
        assert set(lattice(50, step)) <= set(lattice(50, finer))


class _Field:
    """sample(rows, cols) of a function of the pixel, counting the calls."""

    def __init__(self, f):
        self.f, self.cast = f, 0

    def __call__(self, rows, cols):
        self.cast += len(rows)
        return self.f(rows, cols)[None].astype(np.float32)


def _refine(field, shape, step, **kw):
    depth = np.full(shape, 5.0, np.float32)
    return refine(depth, step, field, layers=1, spread=RECEIVER_SPREAD,
                  depth_rel=RECEIVER_DEPTH_REL, **kw)[0]  # fmt: skip


def test_a_smooth_field_is_cast_at_the_coarse_lattice_only():
    # A plane's values: every mix is exact, and no pixel between casts
    h, w, step = 33, 41, 8
    field = _Field(lambda r, c: 0.002 * r + 0.003 * c)
    out = _refine(field, (h, w), step)
    rr, cc = np.mgrid[:h, :w]
    np.testing.assert_allclose(out, 0.002 * rr + 0.003 * cc, rtol=0, atol=1e-6)
    assert field.cast == lattice(h, step).size * lattice(w, step).size


def test_a_hard_edge_is_cast_exactly_on_a_narrow_band():
    # 0 next to 1 never mixes: every value is the dense one. The cells the
    # edge crosses split down to step 1 near it only: fewer rays than the
    # pixels of the coarse cells it crosses, which one lattice casts
    h, w, step = 64, 64, 8
    field = _Field(lambda r, c: (c > 0.3 * r + 20.5).astype(np.float64))
    out = _refine(field, (h, w), step)
    rr, cc = np.mgrid[:h, :w]
    np.testing.assert_array_equal(out, (cc > 0.3 * rr + 20.5).astype(np.float32))
    ys, xs = lattice(h, step), lattice(w, step)
    hard = (cc > 0.3 * rr + 20.5).astype(np.float64)
    coarse = hard[np.ix_(ys, xs)]
    # the coarse cells whose corners differ: one lattice casts all their pixels
    cells = coarse[:-1, :-1] + coarse[:-1, 1:] + coarse[1:, :-1] + coarse[1:, 1:]
    crossed = int(((cells > 0) & (cells < 4)).sum())
    assert field.cast < 0.5 * crossed * step * step


def test_pixels_marked_by_also_never_take_a_mix():
    # `also` can keep pixels from every lattice's mix: they get their own
    # values, which here differ from any mix
    h, w, step = 17, 17, 4
    field = _Field(lambda r, c: 0.01 * r + 1.0 * ((r == 5) & (c == 6)))
    keep = np.zeros((h, w), bool)
    keep[5, 6] = True
    out = _refine(field, (h, w), step, also=lambda ys, xs, s: keep)
    assert out[5, 6] == np.float32(0.05 + 1.0)
    # without it the spike falls between samples and is mixed away
    out = _refine(_Field(field.f), (h, w), step)
    assert out[5, 6] == pytest.approx(0.05, abs=1e-6)


def test_no_depth_is_nan_and_depth_edges_are_cast():
    h, w, step = 20, 20, 4
    depth = np.full((h, w), 5.0, np.float32)
    depth[:, 10:] = 9.0  # a depth edge between columns 9 and 10
    depth[0, 0] = np.inf
    field = _Field(lambda r, c: 0.01 * c)
    out = refine(depth, step, field, layers=1, spread=RECEIVER_SPREAD,
                 depth_rel=RECEIVER_DEPTH_REL)[0]  # fmt: skip
    assert np.isnan(out[0, 0])
    cc = np.mgrid[:h, :w][1]
    good = np.isfinite(depth)
    np.testing.assert_allclose(out[good], (0.01 * cc)[good], rtol=0, atol=1e-6)


def test_a_guard_casts_a_line_every_sample_misses():
    # A line of 1 two columns from every sample column: each cell's
    # samples agree on 0, and only the guard (the line's own value, as one
    # ray a pixel sees it) sends its pixels to be cast
    h, w, step = 17, 25, 4
    line = lambda r, c: (c == 10).astype(np.float64)  # noqa: E731
    rr, cc = np.mgrid[:h, :w]
    assert not _refine(_Field(line), (h, w), step).any()
    guard = line(rr, cc)[None].astype(np.float32)
    field = _Field(line)
    out = _refine(field, (h, w), step, guard=guard)
    np.testing.assert_array_equal(out, line(rr, cc))
    # the line's pixels and the lattices' samples, not every pixel
    assert field.cast < h * w / 2


def test_a_guard_that_agrees_changes_nothing():
    h, w, step = 33, 41, 8
    field = _Field(lambda r, c: 0.002 * r + 0.003 * c)
    want = _refine(field, (h, w), step)
    guard = np.full((1, h, w), np.nan, np.float32)
    guard[0, :, :20] = 0.0  # lit where the field is under 1
    n = field.cast
    np.testing.assert_array_equal(_refine(field, (h, w), step, guard=guard), want)
    assert field.cast == 2 * n
