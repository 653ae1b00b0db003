"""ImageBufAlgo-style ops: both call forms, metadata, errors."""

from __future__ import annotations

import numpy as np
import OpenImageIO as oiio
import pytest
from _tolerances import atol

from oiio_plugins import imagebufalgo as iba
from reshadow.camera import Camera, ViewMismatchError
from reshadow.composite import porter_duff, zcomposite
from reshadow.io import DepthImageError, from_imagebuf, read_depth_image


@pytest.fixture
def bufs(pair):
    a, b = pair
    return oiio.ImageBuf(a), oiio.ImageBuf(b)


def test_zcomposite_return_form(bufs, pair):
    A, B = bufs
    R = iba.zcomposite(A, B, filter="none")
    assert isinstance(R, oiio.ImageBuf) and not R.has_error
    a, b = (read_depth_image(p) for p in pair)
    rgba, z = zcomposite(a.rgba, a.z, b.rgba, b.z, filter="none")
    got = from_imagebuf(R)
    np.testing.assert_allclose(got.rgba, rgba, atol=atol(np.float32))
    np.testing.assert_array_equal(got.z, z)
    # the first input's metadata
    assert got.camera.view_differences(a.camera) == []
    assert R.spec().getattribute("worldToCamera") is not None


def test_zcomposite_dst_form(bufs):
    A, B = bufs
    dst = oiio.ImageBuf()
    assert iba.zcomposite(dst, A, B) is True
    assert iba.geterror() == ""
    R = iba.zcomposite(A, B)
    assert np.array_equal(dst.get_pixels(oiio.FLOAT), R.get_pixels(oiio.FLOAT))


def test_dst_form_reports_errors_through_geterror(bufs, tmp_path, write_image):
    A, _ = bufs
    other = Camera.look_at((0.0, 2.0, 8.0), (0, 0, 0), fov=60, width=32, height=24)
    B = oiio.ImageBuf(
        write_image(tmp_path / "w.exr", np.full((24, 32), 4.0), cam=other)
    )
    dst = oiio.ImageBuf()
    assert iba.zcomposite(dst, A, B) is False
    msg = iba.geterror()
    assert "not the same view" in msg and "field of view" in msg
    assert iba.geterror() == ""  # cleared once read
    with pytest.raises(ViewMismatchError, match="not the same view"):
        iba.zcomposite(A, B)


def test_zcomposite_needs_depth(bufs):
    A, _ = bufs
    rgba_only = oiio.ImageBufAlgo.channels(A, (0, 1, 2, 3))
    with pytest.raises(DepthImageError, match="no depth channel"):
        iba.zcomposite(A, rgba_only)


def test_zcomposite_roi_crops_the_result(bufs):
    A, B = bufs
    R = iba.zcomposite(A, B, roi=oiio.ROI(0, 8, 0, 4))
    assert (R.spec().width, R.spec().height) == (8, 4)


def test_wrong_number_of_images(bufs):
    with pytest.raises(TypeError, match="expected 2 input images"):
        iba.zcomposite(bufs[0])


@pytest.mark.parametrize("op", ["over", "in", "xor", "b_over_a"])
def test_porter_duff_both_forms(op, bufs, pair):
    A, B = bufs
    a, b = (read_depth_image(p) for p in pair)
    R = iba.porter_duff(A, B, op=op)
    np.testing.assert_allclose(
        from_imagebuf(R).rgba, porter_duff(op, a.rgba, b.rgba), atol=1e-6
    )
    dst = oiio.ImageBuf()
    assert iba.porter_duff(dst, A, B, op=op)
    assert np.array_equal(dst.get_pixels(oiio.FLOAT), R.get_pixels(oiio.FLOAT))


def test_porter_duff_bad_op(bufs):
    with pytest.raises(ValueError, match="sideways"):
        iba.porter_duff(*bufs, op="sideways")
    assert iba.porter_duff(oiio.ImageBuf(), *bufs, op="sideways") is False
    assert "sideways" in iba.geterror()


def test_position(bufs, pair):
    A, _ = bufs
    P = iba.position(A)
    assert P.spec().channelnames == ("P.X", "P.Y", "P.Z")
    a = read_depth_image(pair[0])
    want = a.camera.to_world(a.camera.points(a.z))
    np.testing.assert_allclose(P.get_pixels(oiio.FLOAT), want, rtol=1e-5, atol=1e-5)
    assert P.spec().getattribute("worldToNDC") is not None
    dst = oiio.ImageBuf()
    assert iba.position(dst, A)
    assert np.array_equal(dst.get_pixels(oiio.FLOAT), P.get_pixels(oiio.FLOAT))


def test_position_without_camera(tmp_path, write_image):
    A = oiio.ImageBuf(write_image(tmp_path / "a.exr", np.full((4, 5), 2.0), cam=None))
    with pytest.raises(DepthImageError, match="needs the camera"):
        iba.position(A)


def test_zmerge(bufs, pair):
    A, _ = bufs
    rgba = oiio.ImageBufAlgo.channels(A, (0, 1, 2, 3))
    depth = oiio.ImageBufAlgo.channels(A, (4,))
    R = iba.zmerge(rgba, depth)
    a = read_depth_image(pair[0])
    assert np.array_equal(from_imagebuf(R).z, a.z)


def test_zcomposite_plain_bufs_take_the_cpp_path_and_equal_the_core(
    tmp_path, write_image
):
    h, w = 24, 32
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    a = oiio.ImageBuf(write_image(tmp_path / "a.exr", 3 + 0.1 * xx + 0.03 * yy))
    b = oiio.ImageBuf(write_image(tmp_path / "b.exr", np.full((h, w), 4.2), (0, 0, 1)))
    assert iba.plain_depth_spec(a.spec()) and iba.plain_depth_spec(b.spec())
    fast = iba.zcomposite(a, b)
    slow = iba.zcomposite_images(from_imagebuf(a), from_imagebuf(b))
    px = fast.get_pixels(oiio.FLOAT)
    np.testing.assert_array_equal(
        px[..., :4].view(np.uint32), slow.rgba.view(np.uint32)
    )
    np.testing.assert_array_equal(px[..., 4], slow.z)
    # the C++ path keeps the first input's header, as zover does
    assert fast.spec().getattribute("worldToCamera") is not None


def test_plain_depth_spec_rejects_other_layouts(bufs):
    A, _ = bufs
    assert iba.plain_depth_spec(A.spec())
    assert not iba.plain_depth_spec(oiio.ImageBufAlgo.channels(A, (0, 1, 2, 3)).spec())
    half = oiio.ImageSpec(4, 4, 5, oiio.HALF)
    half.channelnames = ("R", "G", "B", "A", "Z")
    assert not iba.plain_depth_spec(half)
    moved = oiio.ImageSpec(A.spec())
    moved.x = 3
    assert not iba.plain_depth_spec(moved)
