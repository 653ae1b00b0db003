"""segmentation.completion: the core's hidden-surface completion on this
package's regions."""

from __future__ import annotations

import numpy as np

import reshadow.surface.hidden
from segmentation import segment_depth
from segmentation.completion import HIDDEN_MARGIN, complete_hidden


def _pillar_and_disc():
    r, c = np.mgrid[:40, :30]
    z = np.where((c >= 10) & (c < 18), 1.0 / (0.2 + 0.002 * r), np.inf)
    z[(r - 20) ** 2 + (c - 14) ** 2 < 64] = 1.0
    z[0, :3] = 0.0  # no depth, as NaN and inf
    return z.astype(np.float32)


def test_without_labels_the_regions_are_segmented():
    z = _pillar_and_disc()
    hz, hl = complete_hidden(z)
    labels = segment_depth(np.where(z > 0, z, np.inf))
    ez, el = reshadow.surface.hidden.complete_hidden(z, labels)
    np.testing.assert_array_equal(hz, ez)
    np.testing.assert_array_equal(hl, el)
    assert (hl > 0).any()  # the pillar goes on behind the disc


def test_given_labels_are_used_as_they_are():
    z = _pillar_and_disc()
    labels = np.where(np.isfinite(z), 1, 0)  # one region: nothing hidden
    hz, hl = complete_hidden(z, labels, reach=3)
    assert not hl.any() and not np.isfinite(hz).any()


def test_the_core_knobs_are_these():
    assert HIDDEN_MARGIN is reshadow.surface.hidden.HIDDEN_MARGIN
