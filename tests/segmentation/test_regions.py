"""Tests for segmentation.regions: regions bounded by depth jumps."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from _seg_scenes import eye_camera, raycast, sphere_on_plane
from _strategies import depths_with_sentinels
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from reshadow.image import DepthImage
from reshadow.io import read_depth_image, write_depth_image
from segmentation import (
    SEGMENT_EDGE,
    SEGMENT_ID,
    EdgeClass,
    add_segment_channels,
    depth_ratio_labels,
    labels_from_channel,
    segment_depth,
    segment_for_reshadow,
)
from segmentation.metrics import region_iou


def _same_partition(a: np.ndarray, b: np.ndarray) -> bool:
    """True when two label images are equal up to renaming the labels."""
    pairs = np.unique(np.stack([a.ravel(), b.ravel()]), axis=1)
    return len(np.unique(pairs[0])) == len(np.unique(pairs[1])) == pairs.shape[1]


def test_sphere_in_front_of_plane_is_two_regions_matching_the_objects():
    cam, z, ids = sphere_on_plane()
    lab = segment_depth(z, camera=cam)
    assert lab.dtype == np.int32 and lab.max() == 2
    # Every pixel, edge pixels included, on the side it belongs to
    assert _same_partition(lab, ids)


def test_prism_with_a_ridge_is_one_region():
    cam = eye_camera()
    for slope in (0.8, -0.5):  # ridge and valley
        z, _ = raycast(cam, [("ridge", (5.0, slope))])
        lab = segment_depth(z, camera=cam)
        assert lab.min() == 1 and lab.max() == 1


def test_touching_objects_at_equal_depth_are_one_region():
    # Two boxes side by side with their fronts at the same depth: no jump
    # between them. Depth cannot separate them, and colour alone must not
    # (texture would shatter objects): one region, honestly.
    cam = eye_camera(48, 32)
    z, ids = raycast(cam, [("rect", (4.0, -3, 0, -3, 3)), ("rect", (4.0, 0, 3, -3, 3))])
    assert set(np.unique(ids)) == {1, 2}
    rgb = np.where((ids == 1)[..., None], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    assert segment_depth(z).max() == 1
    assert segment_depth(z, rgb=rgb).max() == 1


def test_nearly_equal_depth_objects_split_with_colour_only():
    # The thesis' "slightly sloped ramp on a desk": a 1 % depth step, under
    # the jump thresholds, separates them only together with a colour edge
    cam = eye_camera(48, 32)
    z, ids = raycast(
        cam, [("rect", (4.0, -3, 0, -3, 3)), ("rect", (4.04, 0, 3, -3, 3))]
    )
    rgb = np.where((ids == 1)[..., None], [0.9, 0.8, 0.7], [0.1, 0.2, 0.6])
    assert segment_depth(z).max() == 1
    lab = segment_depth(z, rgb=rgb)
    assert lab.max() == 2 and _same_partition(lab, ids)


def test_box_standing_on_a_plane_joins_it_along_the_contact():
    # A box in front of a back wall, standing on the floor: jumps along its
    # top and sides, none along the contact line, so box and floor are one
    # region (as with the example scene box_on_plane), the wall another.
    cam = eye_camera(64, 48)
    floor = ("plane", ((0, -1.0, 0), (0, 1.0, 0)))
    box = ("rect", (5.0, -1.0, 1.0, -1.0, 0.6))
    wall = ("rect", (9.0, -20, 20, -0.5, 20))  # the floor runs on under it
    z, ids = raycast(cam, [floor, box, wall])
    lab = segment_depth(z)
    box_lab = np.unique(lab[ids == 2])
    assert len(box_lab) == 1
    assert np.all(lab[ids == 1] == box_lab[0])  # the floor's label
    assert np.all(lab[ids == 3] != box_lab[0])  # the wall is apart


def test_one_pixel_pole_in_front_of_a_wall_is_its_own_region():
    z = np.full((20, 20), 8.0, np.float32)
    z[2:18, 9] = 2.0
    lab = segment_depth(z, min_size=0)
    pole = np.unique(lab[2:18, 9])
    assert len(pole) == 1
    assert pole[0] not in lab[:, :9] and pole[0] not in lab[:, 10:]
    # The wall on both sides stays one region: it joins around the pole
    assert len(np.unique(lab[z == 8.0])) == 1


def test_no_depth_is_label_zero_and_everything_else_is_labelled():
    cam, z, _ = sphere_on_plane()
    z = z.copy()
    z[:, :5] = np.inf
    z[10, 10] = np.nan
    z[11, 11] = 0.0
    lab = segment_depth(z)
    nodepth = ~(np.isfinite(z) & (z > 0))
    assert np.all(lab[nodepth] == 0)
    assert np.all(lab[~nodepth] > 0)


@settings(max_examples=60, deadline=None)
@given(
    hnp.arrays(
        np.float32,
        hnp.array_shapes(min_dims=2, max_dims=2, min_side=1, max_side=12),
        elements=depths_with_sentinels(1e6),
    ),
    st.sampled_from([None, 0, 3]),
)
def test_any_depth_labels_every_pixel_with_depth(z, min_size):
    for lab in (segment_depth(z, min_size=min_size), depth_ratio_labels(z)):
        assert lab.shape == z.shape and lab.dtype == np.int32
        nodepth = ~(np.isfinite(z) & (z > 0))
        assert np.all(lab[nodepth] == 0)
        assert np.all(lab[~nodepth] > 0)
        # Labels are 1..K with none missing
        used = np.unique(lab[lab > 0])
        np.testing.assert_array_equal(used, np.arange(1, len(used) + 1))


def test_small_regions_merge_into_the_nearest_depth_neighbour():
    z = np.full((16, 16), 4.0, np.float32)
    z[:, 8:] = 8.0  # two big regions
    z[3:5, 3:5] = 4.4  # a 4-pixel patch 10 % behind the left one
    assert segment_depth(z, min_size=0).max() == 3
    lab = segment_depth(z, min_size=5)
    assert lab.max() == 2
    assert lab[3, 3] == lab[0, 0] != lab[0, 15]


def test_small_region_surrounded_by_no_depth_is_kept():
    z = np.full((16, 16), 4.0, np.float32)
    z[:, 6:9] = np.inf
    z[3:5, 12:14] = 8.0
    z[7, 7] = 1.0  # a single pixel alone in the gap
    lab = segment_depth(z, min_size=50)
    assert lab[7, 7] > 0 and np.count_nonzero(lab == lab[7, 7]) == 1


def test_scale_and_16_bit_quantization_do_not_change_regions():
    from reshadow.io import dequantize_depth, quantize_depth

    cam, z, ids = sphere_on_plane()
    lab = segment_depth(z)
    np.testing.assert_array_equal(segment_depth(z * 1000), lab)
    v, zmin, zmax = quantize_depth(z, 2)
    zq = dequantize_depth(v, 2, zmin, zmax)
    assert _same_partition(segment_depth(zq), lab)


def test_ratio_baseline_cuts_a_grazing_plane_that_canny_keeps_whole():
    z = (2.0 * 1.08 ** np.arange(24))[None, :].repeat(8, 0).astype(np.float32)
    assert segment_depth(z).max() == 1
    assert depth_ratio_labels(z, ratio=1.05).max() == 24
    assert depth_ratio_labels(z, ratio=1.1).max() == 1


def test_ratio_baseline_known_labels():
    z = np.array([[1.0, 1.01, 2.0, 2.02], [1.0, np.inf, 2.0, 3.0]], np.float32)
    lab = depth_ratio_labels(z, ratio=1.05)
    np.testing.assert_array_equal(lab, [[1, 1, 2, 2], [1, 0, 2, 3]])
    np.testing.assert_array_equal(segment_depth(z, method="ratio", high=0.05), lab)


def test_segment_for_reshadow_and_channels_round_trip(tmp_path):
    cam, z, ids = sphere_on_plane()
    img = DepthImage(None, z, cam)
    lab = segment_for_reshadow(img)
    assert _same_partition(lab, ids)
    out = add_segment_channels(img)
    assert out.channels[SEGMENT_ID].dtype == np.float32
    np.testing.assert_array_equal(out.channels[SEGMENT_ID], lab)
    edge = out.channels[SEGMENT_EDGE]
    assert set(np.unique(edge)) <= {float(c) for c in EdgeClass}
    assert (edge == EdgeClass.OCCLUDING).any()
    assert SEGMENT_ID not in img.channels  # a copy, the input is unchanged
    # The channels survive a file, as integers
    path = tmp_path / "seg.exr"
    write_depth_image(out, path)
    back = read_depth_image(path)
    np.testing.assert_array_equal(labels_from_channel(back.channels[SEGMENT_ID]), lab)
    # ...and a stored segmentation is used instead of segmenting again
    back.channels[SEGMENT_ID] = np.where(lab > 0, 7.0, 0.0).astype(np.float32)
    assert set(np.unique(segment_for_reshadow(back))) == {7}
    assert segment_for_reshadow(back, reuse=False).max() == 2


def test_labels_from_channel_masks_no_depth():
    ch = np.array([[1.0, 2.0], [np.nan, -1.0]], np.float32)
    z = np.array([[1.0, np.inf], [1.0, 1.0]], np.float32)
    np.testing.assert_array_equal(labels_from_channel(ch, z), [[1, 0], [0, 0]])
    with pytest.raises(ValueError, match="`depth` has shape"):
        labels_from_channel(ch, np.ones((3, 2)))
    with pytest.raises(ValueError, match="`channel` must be a non-empty 2-D"):
        labels_from_channel(np.ones(4))


def test_oracle_iou_of_segmentation_on_sphere_scene_is_near_one():
    cam, z, ids = sphere_on_plane(eye_camera(96, 72))
    iou = region_iou(segment_depth(z), ids)
    assert min(iou.values()) > 0.99


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(min_size=-1), "`min_size` must be >= 0"),
        (dict(method="watershed"), "`method` must be one of"),
        (dict(method="ratio", ratio=1.0), "`ratio` must be a finite number > 1"),
        (dict(rgb=np.ones((2, 2, 3))), "`rgb` must be an array of shape"),
    ],
)
def test_bad_arguments_raise(kw, match):
    with pytest.raises(ValueError, match=match):
        segment_depth(np.ones((4, 4), np.float32), **kw)


def _touching_boxes():
    """Two objects side by side at one depth (no jump), with a Cryptomatte."""
    from segmentation.cryptomatte import id_to_float

    z = np.full((6, 8), 4.0, np.float32)
    z[:, 6:] = 8.0  # a third surface behind, past a depth jump
    ids = np.where(np.arange(8) < 3, 0x645D3BC4, 0xC5B51EDE)[None].repeat(6, 0)
    zero = np.zeros((6, 8), np.float32)
    channels = {"C00.r": id_to_float(ids), "C00.g": np.ones((6, 8), np.float32),
                "C00.b": zero, "C00.a": zero}  # fmt: skip
    attrs = [("cryptomatte/0123456/name", "string", "C"),
             ("cryptomatte/0123456/manifest", "string",
              '{"ball": "645d3bc4", "ground": "c5b51ede"}')]  # fmt: skip
    return DepthImage(None, z, channels=channels, attributes=attrs)


def test_segment_for_reshadow_by_ids_and_both():
    img = _touching_boxes()
    depth = segment_for_reshadow(img, by="depth", min_size=0)
    # depth splits at the jump only: columns 0-5 are one region
    assert len(np.unique(depth[:, :6])) == 1 and depth[0, 0] != depth[0, 7]
    ids = segment_for_reshadow(img, by="ids")
    # the ids split the two objects at equal depth, not the jump inside one
    assert ids[0, 2] != ids[0, 3] and ids[0, 3] == ids[0, 7]
    both = segment_for_reshadow(img, by="both", min_size=0)
    assert len({both[0, 0], both[0, 3], both[0, 7]}) == 3
    assert np.array_equal(segment_for_reshadow(img), both)  # auto
    img.attributes = []
    assert np.array_equal(segment_for_reshadow(img, min_size=0), depth)
    with pytest.raises(ValueError, match="`by` must be one of 'auto', 'depth'"):
        segment_for_reshadow(img, by="canny")


@pytest.mark.parametrize("kw", [{}, {"low": 0.01, "crease_angle": 10.0, "min_size": 9}])
def test_channels_match_the_labels_and_classes_found_apart(kw):
    # add_segment_channels finds the jumps once for both channels: the same
    # labels and classes as segment_for_reshadow and classify_edges apart
    from segmentation import classify_edges

    cam, z, _ = sphere_on_plane()
    z = z.copy()
    z[:3, :5] = np.inf
    img = DepthImage(None, z, cam)
    out = add_segment_channels(img, **kw)
    seg_kw = {k: v for k, v in kw.items() if k != "crease_angle"}
    edge_kw = {k: v for k, v in kw.items() if k != "min_size"}
    np.testing.assert_array_equal(
        out.channels[SEGMENT_ID], segment_for_reshadow(img, reuse=False, **seg_kw)
    )
    np.testing.assert_array_equal(
        out.channels[SEGMENT_EDGE], classify_edges(z, camera=cam, **edge_kw)
    )


def test_segmenting_imports_neither_scipy_nor_numba():
    # in a fresh interpreter: each costs a command a large part of a second
    code = (
        "import sys, numpy as np\n"
        "from reshadow.image import DepthImage\n"
        "from segmentation import add_segment_channels\n"
        "z = np.full((40, 60), 10.0, np.float32); z[10:30, 10:30] = 2.0\n"
        "z[0, :3] = np.inf\n"
        "add_segment_channels(DepthImage(None, z, None))\n"
        "print(sorted(m for m in ('scipy', 'numba') if m in sys.modules))"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
