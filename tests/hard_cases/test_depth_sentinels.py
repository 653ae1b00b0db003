"""Hard cases: every no-depth sentinel, negative depth, half-float depth.

Each no-depth form the contract accepts (+inf, NaN, 0 with zeroisinf, the
quantized maximum) must read as +inf; negative depth is an error naming the
file and the pixel count; depth never passes through half floats.
"""

import numpy as np
import OpenImageIO as oiio
import pytest

from reshadow.errors import DepthImageError
from reshadow.image import DepthImage
from reshadow.io import read_depth_image, write_depth_image


def _exr(path, z, names="RGBAZ"):
    h, w = z.shape
    data = np.zeros((h, w, len(names)), np.float32)
    data[..., 3] = 1
    data[..., names.index("Z")] = z
    spec = oiio.ImageSpec(w, h, len(names), oiio.FLOAT)
    spec.channelnames = tuple(names)
    buf = oiio.ImageBuf(spec)
    buf.set_pixels(oiio.ROI(), data)
    assert buf.write(str(path))


@pytest.mark.parametrize("sentinel", [np.inf, np.nan, 0.0])
def test_float_sentinels_become_inf(tmp_path, sentinel):
    z = np.full((4, 6), 5.0, np.float32)
    z[1, 2] = z[3, 5] = sentinel
    _exr(tmp_path / "s.exr", z)
    img = read_depth_image(tmp_path / "s.exr", zeroisinf=True)
    assert np.count_nonzero(~np.isfinite(img.z)) == 2
    assert np.isposinf(img.z[1, 2]) and np.isposinf(img.z[3, 5])
    assert not np.isnan(img.z).any()


def test_zero_is_depth_unless_asked(tmp_path):
    z = np.zeros((2, 2), np.float32)
    _exr(tmp_path / "z.exr", z)
    assert (read_depth_image(tmp_path / "z.exr").z == 0).all()


@pytest.mark.parametrize("nbytes", [1, 2, 3, 4])
def test_quantized_maximum_is_no_depth(tmp_path, nbytes):
    z = np.linspace(1, 2, 12, dtype=np.float32).reshape(3, 4)
    z[0, 0] = np.inf
    write_depth_image(DepthImage(None, z), tmp_path / "q.tif", zbytes=nbytes)
    back = read_depth_image(tmp_path / "q.tif")
    assert np.isposinf(back.z[0, 0]) and np.isfinite(back.z.ravel()[1:]).all()
    # The largest real depth maps to 2^(8n) - 2, never to the sentinel
    assert back.z[2, 3] == pytest.approx(2.0, rel=1e-6)


def test_negative_depth_names_file_and_count(tmp_path):
    z = np.ones((3, 3), np.float32)
    z[0, :2] = -1
    path = tmp_path / "neg.exr"
    _exr(path, z)
    with pytest.raises(DepthImageError, match=r"neg\.exr: 2 pixel\(s\) have negative"):
        read_depth_image(path)


@pytest.mark.parametrize("value", [1000.3, 2049.0, 70000.0, 1e-8])
def test_half_request_never_rounds_depth(tmp_path, value):
    z = np.full((2, 2), value, np.float32)
    path = tmp_path / "h.exr"
    write_depth_image(DepthImage(None, z), path, half=True)
    back = read_depth_image(path)
    assert back.z[0, 0] == np.float32(value)
    assert np.isfinite(back.z).all() and (back.z > 0).all()


def test_half_float_z_in_a_foreign_file_is_read_as_stored(tmp_path):
    """A renderer that wrote Z as half: 70000 is already inf there (no depth)."""
    spec = oiio.ImageSpec(2, 1, 5, oiio.HALF)
    spec.channelnames = tuple("RGBAZ")
    buf = oiio.ImageBuf(spec)
    buf.set_pixels(
        oiio.ROI(), np.array([[[0, 0, 0, 1, 70000], [0, 0, 0, 1, 2049]]], np.float32)
    )
    path = tmp_path / "half.exr"
    assert buf.write(str(path))
    with pytest.warns(UserWarning, match="half floats"):
        img = read_depth_image(path)
    assert np.isposinf(img.z[0, 0]) and img.z[0, 1] == 2048
