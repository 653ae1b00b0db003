"""Tests for segmentation.metrics on hand-made label images with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from segmentation.metrics import (
    boundary_f_score,
    boundary_map,
    contingency,
    region_iou,
    score_segmentation,
    segmentation_counts,
)


@pytest.fixture
def truth():
    """8x8: object 1 on the left half, object 2 on the right, a 0 corner."""
    t = np.ones((8, 8), np.int32)
    t[:, 4:] = 2
    t[0, 0] = 0
    return t


def test_identical_labels_score_perfectly_whatever_the_names(truth):
    labels = np.where(truth > 0, truth * 10 + 3, 0)
    assert region_iou(labels, truth) == {1: 1.0, 2: 1.0}
    assert boundary_f_score(labels, truth) == (1.0, 1.0, 1.0)
    c = segmentation_counts(labels, truth)
    assert c == {"objects": 2, "regions": 2, "over": 0, "under": 0, "extra_regions": 0}


def test_iou_of_a_shifted_boundary(truth):
    labels = truth.copy()
    labels[:, 4] = 1  # one column of object 2 given to object 1
    iou = region_iou(labels, truth)
    assert iou[1] == pytest.approx(31 / 39)  # |T1| = 31, |R1| = 39
    assert iou[2] == pytest.approx(24 / 32)


def test_boundary_within_tolerance(truth):
    labels = truth.copy()
    labels[:, 4] = 1
    assert boundary_f_score(labels, truth, tolerance=1) == (1.0, 1.0, 1.0)
    # With no tolerance only the shared boundary column (col 4) matches
    p, r, f = boundary_f_score(labels, truth, tolerance=0)
    assert (p, r) == (0.5, 0.5) and f == pytest.approx(0.5)


def test_under_segmentation(truth):
    labels = np.where(truth > 0, 1, 0)
    assert region_iou(labels, truth) == {
        1: pytest.approx(31 / 63),
        2: pytest.approx(32 / 63),
    }
    p, r, f = boundary_f_score(labels, truth)
    assert (p, r, f) == (1.0, 0.0, 0.0)
    assert segmentation_counts(labels, truth)["under"] == 1


def test_over_segmentation_and_fragments(truth):
    labels = truth.copy()
    labels[4:, :4] = 3  # object 1 split in two halves
    labels[7, 7] = 4  # a one-pixel fragment inside object 2
    c = segmentation_counts(labels, truth)
    assert c["over"] == 1 and c["under"] == 0
    assert c["regions"] == 4 and c["extra_regions"] == 1
    assert region_iou(labels, truth)[1] == pytest.approx(16 / 31)  # rows 4-7
    p, r, _ = boundary_f_score(labels, truth)
    assert r == 1.0 and p < 1.0


def test_boundaries_against_no_depth_do_not_count():
    t = np.array([[0, 1, 1, 2]])
    b = boundary_map(t)
    np.testing.assert_array_equal(b, [[False, False, True, True]])
    np.testing.assert_array_equal(boundary_map(t, ignore_zero=False), [[1, 1, 1, 1]])


def test_missing_object_scores_zero():
    t = np.array([[1, 1, 2, 2]])
    assert region_iou(np.array([[1, 1, 0, 0]]), t) == {1: 1.0, 2: 0.0}


def test_no_boundaries_anywhere_is_perfect():
    one = np.ones((3, 3), int)
    assert boundary_f_score(one, one) == (1.0, 1.0, 1.0)
    assert boundary_f_score(np.array([[1, 2]]), one[:1, :2]) == (0.0, 1.0, 0.0)


def test_contingency_counts():
    t_ids, l_ids, table = contingency(np.array([[1, 1, 2]]), np.array([[0, 3, 3]]))
    np.testing.assert_array_equal(t_ids, [0, 3])
    np.testing.assert_array_equal(l_ids, [1, 2])
    np.testing.assert_array_equal(table, [[1, 0], [1, 1]])


def test_score_row(truth):
    s = score_segmentation(truth, truth)
    assert s["mean_iou"] == s["min_iou"] == s["f_score"] == 1.0
    assert s["objects"] == 2


def test_float_labels_with_nan_are_accepted(truth):
    f = truth.astype(np.float32)
    f[0, 0] = np.nan
    assert region_iou(f, truth) == {1: 1.0, 2: 1.0}


@pytest.mark.parametrize(
    "a, b, match",
    [
        (np.ones((2, 2)), np.ones((2, 3)), "must have the same shape"),
        (np.ones(4), np.ones(4), "`labels` must be a non-empty 2-D array"),
        (np.ones((2, 2)), -np.ones((2, 2)), "labels must be >= 0"),
    ],
)
def test_bad_inputs_raise(a, b, match):
    with pytest.raises(ValueError, match=match):
        region_iou(a, b)


def test_bad_tolerance_and_fraction_raise(truth):
    with pytest.raises(ValueError, match="`tolerance` must be >= 0"):
        boundary_f_score(truth, truth, tolerance=-1)
    with pytest.raises(ValueError, match="`min_fraction` must be in"):
        segmentation_counts(truth, truth, min_fraction=0)
