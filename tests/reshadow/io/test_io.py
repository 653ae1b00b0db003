"""Depth-image I/O by the contract: round trips, quantized depth, bad input."""

import json
import shutil
import subprocess

import numpy as np
import OpenImageIO as oiio
import pytest

from reshadow.errors import DepthImageError, NegativeDepthError, OIIOError
from reshadow.image import DepthImage
from reshadow.io import (
    depth_sidecar,
    read_depth_image,
    write_depth_image,
    write_preview_png,
)


def _same(a: DepthImage, b: DepthImage, ztol=0.0):
    assert a.camera.view_differences(b.camera) == []
    assert (a.camera.sampling, a.camera.depth) == (b.camera.sampling, b.camera.depth)
    np.testing.assert_array_equal(np.isinf(a.z), np.isinf(b.z))
    ok = np.isfinite(a.z)
    np.testing.assert_allclose(a.z[ok], b.z[ok], atol=ztol, rtol=0)
    assert [x.to_dict() for x in a.lights] == [x.to_dict() for x in b.lights]


def test_exr_round_trip_every_attribute(image, tmp_path):
    path = tmp_path / "a.exr"
    write_depth_image(image, path)
    back = read_depth_image(path)
    _same(image, back)
    np.testing.assert_array_equal(back.rgba, image.rgba)
    for k, v in image.channels.items():
        np.testing.assert_array_equal(back.channels[k], v)
    got = {n: v for n, _, v in back.attributes}
    assert got["comment"] == "kept" and got["myfloat"] == 2.5
    # Read, modify, write: other attributes survive
    back.rgba[..., 0] *= 0.5
    write_depth_image(back, tmp_path / "b.exr")
    again = read_depth_image(tmp_path / "b.exr")
    assert {n: v for n, _, v in again.attributes}["comment"] == "kept"
    _same(image, again)


def test_exr_read_by_openexr_package(image, tmp_path):
    openexr = pytest.importorskip("OpenEXR")
    path = tmp_path / "a.exr"
    write_depth_image(image, path)
    f = openexr.File(str(path))
    h = f.header()
    np.testing.assert_allclose(
        np.asarray(h["worldToCamera"]).ravel(),
        image.camera.world_to_camera.ravel(),
        rtol=1e-6,
        atol=1e-6,
    )
    np.testing.assert_allclose(
        np.asarray(h["worldToNDC"]).ravel(),
        image.camera.world_to_ndc.ravel(),
        rtol=1e-6,
        atol=1e-6,
    )
    assert h["reshadow:sampling"] == "corner" and h["reshadow:depth"] == "ray"
    assert json.loads(h["reshadow:lights"])[0]["intensity"] == 60
    z = f.channels()["Z"].pixels
    assert z.dtype == np.float32
    np.testing.assert_array_equal(z, image.z)


@pytest.mark.skipif(shutil.which("oiiotool") is None, reason="no oiiotool binary")
def test_exr_read_by_oiiotool(image, tmp_path):
    path = tmp_path / "a.exr"
    write_depth_image(image, path)
    out = subprocess.run(
        ["oiiotool", "--info", "-v", str(path)], capture_output=True, text=True
    ).stdout
    for key in ("worldToCamera", "worldToNDC", "reshadow:lights", "reshadow:depth"):
        assert key in out
    line = next(x for x in out.splitlines() if "channel list" in x)
    assert set(line.split(":")[1].replace(",", " ").split()) == {
        "R",
        "G",
        "B",
        "A",
        "Z",
        "shadow",
        "id",
        "P.X",
    }


def test_half_colour_keeps_float_depth(image, tmp_path):
    image.z[1, :4] = [1000.3, 2049.0, 70000.0, 1e-8]
    path = tmp_path / "h.exr"
    write_depth_image(image, path, half=True)
    back = read_depth_image(path)
    np.testing.assert_array_equal(
        back.z[1, :4], np.float32([1000.3, 2049, 70000, 1e-8])
    )
    spec = oiio.ImageInput.open(str(path)).spec()
    assert spec.channelformats[0] == oiio.HALF and spec.channelformats[4] == oiio.FLOAT


@pytest.mark.parametrize(
    "ext, nbytes",
    [(".tif", 1), (".tif", 2), (".tif", 3), (".tif", 4), (".png", 1), (".png", 2)],
)
def test_quantized_file_round_trip(image, tmp_path, ext, nbytes):
    path = tmp_path / f"q{ext}"
    write_depth_image(image, path, zbytes=nbytes)
    back = read_depth_image(path)
    lo, hi = (
        np.min(image.z[np.isfinite(image.z)]),
        np.max(image.z[np.isfinite(image.z)]),
    )
    step = (hi - lo) / (2 ** (8 * nbytes) - 2)
    _same(image, back, ztol=0.5 * step + 20 * 2**-22)
    if ext == ".png":
        assert depth_sidecar(path).exists()


def test_preview_png(image, tmp_path):
    path = tmp_path / "p.png"
    write_preview_png(image, path)
    buf = oiio.ImageBuf(str(path))
    assert buf.spec().nchannels == 3 and buf.spec().format == oiio.UINT8


def _write_raw(path, data, names, attrs=()):
    spec = oiio.ImageSpec(data.shape[1], data.shape[0], data.shape[2], oiio.FLOAT)
    spec.channelnames = tuple(names)
    for a in attrs:
        spec.attribute(*a)
    buf = oiio.ImageBuf(spec)
    buf.set_pixels(oiio.ROI(), data.astype(np.float32))
    assert buf.write(str(path))


@pytest.mark.parametrize(
    "names, fill, attrs, match",
    [
        ("RGBA", 1.0, (), "no depth channel"),
        ("RGBAZ", -1.0, (), "negative depth"),
        ("RGBAZ", np.nan, (), "NaN at every pixel"),
        ("RGBAZ", 1.0, (("reshadow:lights", "[{oops"),), "not valid JSON"),
        ("RGBAZ", 1.0, (("reshadow:lights", '[{"type": "spot"}]'),), "type 'spot'"),
    ],
)
def test_bad_files_name_file_and_reason(tmp_path, names, fill, attrs, match):
    path = tmp_path / "bad.exr"
    names = list(names)
    data = np.full((4, 5, len(names)), fill)
    data[..., :4] = 0.5
    _write_raw(path, data, names, attrs)
    with pytest.raises(DepthImageError, match=match) as exc:
        read_depth_image(path)
    assert str(path) in str(exc.value)


def test_extra_channels_do_not_keep_the_read_buffer(tmp_path):
    # A view of one channel would hold every channel's pixels as long as
    # the image lives
    path = tmp_path / "x.exr"
    data = np.arange(3 * 4 * 7, dtype=np.float32).reshape(3, 4, 7)
    _write_raw(path, data, ["R", "G", "B", "A", "Z", "id", "shadow"])
    img = read_depth_image(path)
    for k, name in ((5, "id"), (6, "shadow")):
        ch = img.channels[name]
        assert ch.base is None and ch.flags.c_contiguous
        np.testing.assert_array_equal(ch, data[..., k])


def test_ambiguous_depth_lists_channels_and_never_picks_normal(tmp_path):
    path = tmp_path / "n.exr"
    _write_raw(path, np.ones((3, 3, 5)), ["R", "G", "B", "depth.Z", "N.z"])
    img = read_depth_image(path)
    assert "N.z" in img.channels and np.all(img.z == 1)
    _write_raw(path, np.ones((3, 3, 3)), ["Z", "depth.Z", "N.z"])
    with pytest.raises(DepthImageError, match="ambiguous depth.*Z, depth.Z"):
        read_depth_image(path)


def test_zeroisinf(tmp_path):
    path = tmp_path / "z.exr"
    data = np.ones((3, 3, 5))
    data[0, 0, 4] = 0
    _write_raw(path, data, "RGBAZ")
    assert read_depth_image(path).z[0, 0] == 0
    assert np.isinf(read_depth_image(path, zeroisinf=True).z[0, 0])


def test_truncated_exr_is_an_error(image, tmp_path):
    big = DepthImage(
        np.ones((256, 256, 4)),
        np.full((256, 256), 3.0),
        None,
        [],
        {"x": np.ones((256, 256))},
    )
    path = tmp_path / "t.exr"
    write_depth_image(big, path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(OIIOError, match=str(path)):
        read_depth_image(path)


def test_a_truncated_or_mismatched_depth_file_is_named(image, tmp_path):
    # A PNG pair's problems with its depth file name the depth file
    img = DepthImage(
        np.full((64, 96, 4), 0.5), np.linspace(1, 9, 64 * 96).reshape(64, 96)
    )
    path = tmp_path / "p.png"
    write_depth_image(img, path)
    side = tmp_path / "p.Z.png"
    data = side.read_bytes()
    side.write_bytes(data[: len(data) // 2])
    with pytest.raises(OIIOError) as exc:
        read_depth_image(path)
    assert str(side) in str(exc.value)
    small = oiio.ImageBuf(oiio.ImageSpec(8, 6, 1, oiio.UINT16))
    assert small.write(str(side))
    with pytest.raises(DepthImageError, match="depth image is 8x6") as exc:
        read_depth_image(path)
    assert str(exc.value).startswith(str(side))


@pytest.mark.parametrize("content", [b"", b"this is not an image at all" * 10])
def test_empty_and_corrupt_files(tmp_path, content):
    path = tmp_path / "c.exr"
    path.write_bytes(content)
    with pytest.raises((OIIOError, DepthImageError), match=str(path)):
        read_depth_image(path)


def test_unknown_format_and_missing_file(tmp_path):
    path = tmp_path / "c.qqq"
    path.write_bytes(b"\x00" * 64)
    with pytest.raises((OIIOError, DepthImageError), match=str(path)):
        read_depth_image(path)
    with pytest.raises(DepthImageError, match="no such file"):
        read_depth_image(tmp_path / "missing.exr")


def test_huge_header_refused_before_allocating(image, tmp_path):
    path = tmp_path / "a.exr"
    write_depth_image(image, path)
    with pytest.raises(DepthImageError, match="over the limit"):
        read_depth_image(path, max_pixels=50)


def test_file_with_nan_depth_reads_as_no_depth(tmp_path):
    path = tmp_path / "nan.exr"
    data = np.ones((3, 3, 5))
    data[1, 1, 4] = np.nan
    _write_raw(path, data, "RGBAZ")
    img = read_depth_image(path)
    assert img.z.dtype == np.float32
    assert np.isposinf(img.z[1, 1]) and np.isfinite(np.delete(img.z, 4)).all()


def test_negative_depth_in_a_file_is_a_typed_error(tmp_path):
    path = tmp_path / "neg.exr"
    data = np.ones((3, 3, 5))
    data[0, :, 4] = -2.0
    _write_raw(path, data, "RGBAZ")
    with pytest.raises(NegativeDepthError) as exc:
        read_depth_image(path)
    assert (exc.value.name, exc.value.count) == (str(path), 3)


def test_data_window_placed_in_display_window(tmp_path):
    spec = oiio.ImageSpec(2, 2, 5, oiio.FLOAT)
    spec.channelnames = tuple("RGBAZ")
    spec.x, spec.y = 1, 1
    spec.full_x, spec.full_y, spec.full_width, spec.full_height = 0, 0, 4, 3
    buf = oiio.ImageBuf(spec)
    buf.set_pixels(oiio.ROI(), np.full((2, 2, 5), 2.0, np.float32))
    path = tmp_path / "dw.exr"
    assert buf.write(str(path))
    img = read_depth_image(path)
    assert img.shape == (3, 4)
    assert np.isinf(img.z[0]).all() and (img.z[1:3, 1:3] == 2).all()


@pytest.mark.parametrize("compression, tiled", [
    ("zip", False), ("dwab", False), ("none", False), ("piz", False), ("zip", True),
])  # fmt: skip
def test_strips_read_every_row_of_a_data_window(tmp_path, compression, tiled):
    # 300 rows from row 7 of the display window: several strips (DWAB's 256-row
    # chunks too) and a part strip, each channel to its own array; the values
    # as OpenImageIO's whole read gives them (DWAB is lossy)
    h, w = 300, 9
    rng = np.random.default_rng(3)
    data = rng.uniform(0.5, 4.0, (h, w, 7)).astype(np.float32)
    spec = oiio.ImageSpec(w, h, 7, oiio.FLOAT)
    spec.channelnames = ("R", "G", "B", "A", "Z", "id", "shadow")
    spec.x, spec.y = 2, 7
    spec.full_x, spec.full_y, spec.full_width, spec.full_height = 0, 0, w + 2, h + 9
    spec.attribute("compression", compression)
    buf = oiio.ImageBuf(spec)
    buf.set_pixels(oiio.ROI(), data)
    if tiled:
        buf.set_write_tiles(32, 32)
    path = tmp_path / "s.exr"
    assert buf.write(str(path))
    inp = oiio.ImageInput.open(str(path))
    assert bool(inp.spec().tile_width) == tiled
    want = inp.read_image(0, 0, 0, 7, oiio.FLOAT).reshape(h, w, 7)
    inp.close()
    img = read_depth_image(path)
    assert img.shape == (h + 9, w + 2)
    rows, cols = slice(7, 7 + h), slice(2, 2 + w)
    np.testing.assert_array_equal(img.rgba[rows, cols], want[..., :4])
    np.testing.assert_array_equal(img.z[rows, cols], want[..., 4])
    for k, name in ((5, "id"), (6, "shadow")):
        np.testing.assert_array_equal(img.channels[name][rows, cols], want[..., k])
    assert np.isinf(img.z[:7]).all() and np.isinf(img.z[:, :2]).all()


def test_missing_camera_says_so(tmp_path):
    img = DepthImage(None, np.ones((2, 2)), source="x.png")
    with pytest.raises(DepthImageError, match="drop the camera matrices"):
        img.require_camera("reshadowing")


def test_writes_are_bit_identical_between_runs(image, tmp_path):
    import time

    write_depth_image(image, tmp_path / "a.exr")
    time.sleep(1.1)  # OIIO's time stamp has a resolution of one second
    write_depth_image(image, tmp_path / "b.exr")
    assert (tmp_path / "a.exr").read_bytes() == (tmp_path / "b.exr").read_bytes()


@pytest.mark.parametrize("rows", [16, 128])
def test_depth_image_strips_write_what_to_imagebuf_holds(image, tmp_path, rows):
    from reshadow.io import (
        DepthImageStrips,
        atomic_write,
        atomic_write_strips,
        to_imagebuf,
    )

    src = DepthImageStrips(image, rows=rows)
    buf = to_imagebuf(image)
    assert src.spec.serialize() == buf.spec().serialize()
    assert src.to_buf().spec().serialize() == buf.spec().serialize()
    strips = list(src.strips())
    assert [y0 for y0, _, _ in strips] == list(range(0, image.shape[0], rows))
    got = np.concatenate([px for _, _, px in strips])
    np.testing.assert_array_equal(got, buf.get_pixels(oiio.FLOAT))
    # the same file, byte for byte, as the whole ImageBuf written at once
    a, b = tmp_path / "a.exr", tmp_path / "b.exr"
    atomic_write(buf, a)
    atomic_write_strips(src.spec, src.strips(), b)
    assert a.read_bytes() == b.read_bytes()


def test_depth_image_strips_rows_are_whole_exr_chunks(image):
    from reshadow.io import DepthImageStrips

    with pytest.raises(ValueError, match="multiple of 16"):
        DepthImageStrips(image, rows=20)
