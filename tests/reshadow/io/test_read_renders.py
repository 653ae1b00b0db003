"""Reading renders as renderers write them: Blender's multi-part EXRs and
multi-layer single-part files (``<layer>.R`` ... ``<layer>.Z``)."""

from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from reshadow.errors import DepthImageError
from reshadow.io import read_depth_image, write_depth_image
from reshadow.io.read import BLENDER_NO_DEPTH

BLENDER = Path(__file__).resolve().parents[2] / "data" / "blender"
RENDERS = sorted(BLENDER.glob("*.exr"))


def _part(path, name):
    """Pixels of the part called `name`, as OIIO reads it: (H, W, C) float32."""
    inp = oiio.ImageInput.open(str(path))
    s = 0
    while inp.seek_subimage(s, 0):
        if inp.spec().getattribute("name") == name:
            inp.close()
            buf = oiio.ImageBuf(str(path), s, 0)
            return buf.get_pixels(oiio.FLOAT)
        s += 1
    inp.close()
    raise AssertionError(f"{path}: no part {name}")


def test_the_blender_files_are_there():
    assert len(RENDERS) == 9


@pytest.mark.parametrize("path", RENDERS, ids=lambda p: p.name)
def test_blender_beauty_and_depth(path):
    img = read_depth_image(path)
    combined = _part(path, "ViewLayer.Combined")
    depth = _part(path, "ViewLayer.Depth")[..., 0]
    np.testing.assert_array_equal(img.rgba, combined)
    expected = np.where(depth >= np.float32(1e10), np.inf, depth).astype(np.float32)
    np.testing.assert_array_equal(img.z, expected)
    assert (depth == np.float32(BLENDER_NO_DEPTH)).any()
    assert img.z.dtype == np.float32


@pytest.mark.parametrize("path", RENDERS, ids=lambda p: p.name)
def test_blender_other_parts_kept_under_their_names(path):
    img = read_depth_image(path)
    crypto = _part(path, "ViewLayer.CryptoObject00")
    for k, c in enumerate("rgba"):
        np.testing.assert_array_equal(
            img.channels[f"ViewLayer.CryptoObject00.{c}"], crypto[..., k]
        )
    groups = {n.rsplit(".", 1)[0] for n in img.channels if "Combined_" in n}
    expected = {"ball_point": 1, "ball_two": 2, "ball_area": 1}[path.name.split(".")[0]]
    assert len(groups) == expected
    for g in groups:
        np.testing.assert_array_equal(
            np.stack([img.channels[f"{g}.{c}"] for c in "RGB"], axis=-1),
            _part(path, g),
        )
    assert not any(n in img.channels for n in ("R", "G", "B", "A", "Z"))
    attrs = {name: value for name, _, value in img.attributes}
    assert attrs["Software"].startswith("Blender")
    assert "cryptomatte/542cafa/manifest" in attrs
    assert "name" not in attrs


def test_blender_ball_depth_finite_where_it_hit():
    path = BLENDER / "ball_point.ball.exr"
    img = read_depth_image(path)
    depth = _part(path, "ViewLayer.Depth")[..., 0]
    np.testing.assert_array_equal(np.isfinite(img.z), depth < 1e10)
    assert 0 < np.isfinite(img.z).sum() < img.z.size
    assert img.z[np.isfinite(img.z)].min() == pytest.approx(8.528, abs=1e-3)


def test_blender_layer_by_name():
    path = BLENDER / "ball_two.full.exr"
    a = read_depth_image(path)
    b = read_depth_image(path, layer="ViewLayer")
    np.testing.assert_array_equal(a.z, b.z)
    with pytest.raises(DepthImageError, match=r"no layer 'Nope'.*'ViewLayer'"):
        read_depth_image(path, layer="Nope")


def test_blender_round_trip(tmp_path):
    img = read_depth_image(BLENDER / "ball_two.full.exr")
    write_depth_image(img, tmp_path / "out.exr")
    back = read_depth_image(tmp_path / "out.exr")
    np.testing.assert_array_equal(back.z, img.z)
    np.testing.assert_array_equal(back.rgba, img.rgba)
    assert set(back.channels) == set(img.channels)
    for n, v in img.channels.items():
        np.testing.assert_array_equal(back.channels[n], v)


def _write(path, names, data, attrs=()):
    h, w = data.shape[:2]
    spec = oiio.ImageSpec(w, h, len(names), "float")
    spec.channelnames = tuple(names)
    for name, value in attrs:
        spec.attribute(name, value)
    buf = oiio.ImageBuf(spec)
    buf.set_pixels(oiio.ROI(), np.ascontiguousarray(data, np.float32))
    assert buf.write(str(path)), buf.geterror()
    return path


@pytest.fixture
def two_layers(tmp_path, rng):
    names = [f"{layer}.{c}" for layer in ("left", "right") for c in "RGBAZ"]
    data = rng.uniform(1, 5, (6, 8, 10)).astype(np.float32)
    data[..., [3, 8]] = 1.0
    data[0, 0, 4] = np.inf
    return _write(tmp_path / "two.exr", names, data), data


def test_two_layers_without_a_default_is_an_error(two_layers):
    path, _ = two_layers
    with pytest.raises(DepthImageError) as err:
        read_depth_image(path)
    msg = str(err.value)
    assert "\n" not in msg
    assert "2 layers" in msg and "'left'" in msg and "'right'" in msg
    assert "layer=" in msg


@pytest.mark.parametrize("layer, first", [("left", 0), ("right", 5)])
def test_layer_picks_one(two_layers, layer, first):
    path, data = two_layers
    img = read_depth_image(path, layer=layer)
    np.testing.assert_array_equal(img.rgba, data[..., first : first + 4])
    np.testing.assert_array_equal(img.z, data[..., first + 4])
    other = "right" if layer == "left" else "left"
    assert set(img.channels) == {f"{other}.{c}" for c in "RGBAZ"}


def test_unnamed_layer_is_the_default(tmp_path, rng):
    # Nuke's layout: the main layer unprefixed, others as <layer>.<channel>
    names = ["R", "G", "B", "A", "depth.Z", "left.R", "left.G", "left.B", "left.Z"]
    data = rng.uniform(1, 5, (4, 5, len(names))).astype(np.float32)
    path = _write(tmp_path / "nuke.exr", names, data)
    img = read_depth_image(path)
    np.testing.assert_array_equal(img.z, data[..., 4])
    np.testing.assert_array_equal(img.rgba, data[..., :4])
    left = read_depth_image(path, layer="left")
    np.testing.assert_array_equal(left.z, data[..., 8])
    np.testing.assert_array_equal(left.rgba[..., :3], data[..., 5:8])
    np.testing.assert_array_equal(left.rgba[..., 3], 1.0)


def test_rgba_layer_and_depth(tmp_path, rng):
    names = ["rgba.R", "rgba.G", "rgba.B", "rgba.A", "depth.Z"]
    data = rng.uniform(1, 5, (4, 5, 5)).astype(np.float32)
    img = read_depth_image(_write(tmp_path / "rgba.exr", names, data))
    np.testing.assert_array_equal(img.rgba, data[..., :4])
    np.testing.assert_array_equal(img.z, data[..., 4])


def test_no_depth_in_any_layer(tmp_path, rng):
    names = ["left.R", "left.G", "left.B"]
    path = _write(tmp_path / "flat.exr", names, rng.uniform(0, 1, (3, 3, 3)))
    with pytest.raises(DepthImageError, match=r"no depth channel.*left\.R"):
        read_depth_image(path)
    with pytest.raises(DepthImageError, match=r"no layer 'left'"):
        read_depth_image(path, layer="left")


def test_ambiguous_depth_in_a_layer(tmp_path, rng):
    names = ["left.R", "left.Z", "left.depth.Z"]
    path = _write(tmp_path / "amb.exr", names, rng.uniform(1, 2, (3, 3, 3)))
    with pytest.raises(DepthImageError, match=r"ambiguous depth in layer 'left'"):
        read_depth_image(path)


def test_contract_file_keeps_big_depths(tmp_path, rng):
    # 1e10 is Blender's no-depth only in Blender's files
    data = rng.uniform(0, 1, (3, 4, 5)).astype(np.float32)
    data[..., 4] = 2e10
    path = _write(tmp_path / "far.exr", list("RGBAZ"), data)
    np.testing.assert_array_equal(read_depth_image(path).z, np.float32(2e10))
    path = _write(
        tmp_path / "b.exr", list("RGBAZ"), data, [("Software", "Blender 4.2")]
    )
    assert np.isinf(read_depth_image(path).z).all()


def test_contract_single_part_unchanged(tmp_path, image):
    write_depth_image(image, tmp_path / "c.exr")
    back = read_depth_image(tmp_path / "c.exr")
    np.testing.assert_array_equal(back.z, image.z)
    np.testing.assert_allclose(back.rgba, image.rgba)
    assert set(back.channels) == set(image.channels)
    again = read_depth_image(tmp_path / "c.exr", layer="")
    np.testing.assert_array_equal(again.z, image.z)


def test_reads_as_imagebuf_only_for_plain_single_part_files(tmp_path):
    from reshadow.image import DepthImage
    from reshadow.io import reads_as_imagebuf

    assert not reads_as_imagebuf(RENDERS[0])  # multi-part, view layers
    z = np.full((4, 5), 2.0, np.float32)
    write_depth_image(DepthImage(None, z, None), tmp_path / "plain.exr")
    assert reads_as_imagebuf(tmp_path / "plain.exr")
