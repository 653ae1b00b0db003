"""PFM reading and writing: byte orders, row order, bad files."""

from __future__ import annotations

import numpy as np
import pytest

from reshadow.io import PFMError, read_pfm, write_pfm


@pytest.mark.parametrize("byteorder", ["little", "big"])
@pytest.mark.parametrize("shape", [(5, 7), (4, 3, 3)])
def test_round_trip(tmp_path, rng, byteorder, shape):
    data = rng.standard_normal(shape).astype(np.float32)
    data.flat[3] = np.inf  # Middlebury's "no ground truth"
    path = tmp_path / "d.pfm"
    write_pfm(path, data, byteorder=byteorder)
    back = read_pfm(path)
    assert back.dtype == np.float32
    assert back.shape == shape
    np.testing.assert_array_equal(back, data)


@pytest.mark.parametrize("byteorder", ["little", "big"])
def test_scale_sign_is_byte_order(tmp_path, byteorder):
    path = tmp_path / "d.pfm"
    write_pfm(path, np.ones((2, 2), np.float32), byteorder=byteorder)
    lines = path.read_bytes().split(b"\n", 3)
    assert lines[0] == b"Pf"
    assert lines[1] == b"2 2"
    assert (float(lines[2]) < 0) == (byteorder == "little")


def test_rows_are_stored_bottom_to_top(tmp_path):
    # A file written by hand: the first stored row is the image's bottom row
    top, bottom = [1.0, 2.0, 3.0], [4.0, 5.0, 6.0]
    body = np.array([bottom, top], "<f4").tobytes()
    path = tmp_path / "hand.pfm"
    path.write_bytes(b"Pf\n3 2\n-1.0\n" + body)
    img = read_pfm(path)
    np.testing.assert_array_equal(img[0], top)
    np.testing.assert_array_equal(img[1], bottom)
    # ... and the writer stores them the same way
    out = tmp_path / "out.pfm"
    write_pfm(out, img)
    assert out.read_bytes() == path.read_bytes()


def test_big_endian_by_hand(tmp_path):
    path = tmp_path / "be.pfm"
    path.write_bytes(b"PF\n1 1\n1.0\n" + np.array([1.5, -2.0, 0.25], ">f4").tobytes())
    np.testing.assert_array_equal(read_pfm(path), [[[1.5, -2.0, 0.25]]])


@pytest.mark.parametrize(
    ("payload", "match"),
    [
        (b"P6\n2 2\n255\n" + bytes(12), "not a PFM file"),
        (b"Pf\n2 2\n0.0\n" + bytes(16), "non-zero"),
        (
            b"Pf\n2 2\n-1.0\n" + bytes(15),
            "truncated: .* need 16 bytes, the file has 15",
        ),
        (b"Pf\n0 2\n-1.0\n", "size must be positive"),
        (b"", "not a PFM file"),
    ],
)
def test_bad_files(tmp_path, payload, match):
    path = tmp_path / "bad.pfm"
    path.write_bytes(payload)
    with pytest.raises(PFMError, match=match):
        read_pfm(path)


def test_write_validates(tmp_path):
    with pytest.raises(ValueError, match="shape \\(2, 2, 2\\)"):
        write_pfm(tmp_path / "x.pfm", np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="byteorder"):
        write_pfm(tmp_path / "x.pfm", np.zeros((2, 2)), byteorder="middle")
    assert not list(tmp_path.iterdir())


def test_write_is_atomic(tmp_path):
    path = tmp_path / "keep.pfm"
    write_pfm(path, np.full((2, 2), 7.0))
    before = path.read_bytes()
    with pytest.raises(FileNotFoundError):
        write_pfm(tmp_path / "missing" / "x.pfm", np.zeros((2, 2)))
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["keep.pfm"]
