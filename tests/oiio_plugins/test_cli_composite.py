"""Depth-compositing commands: --zcomposite, --zover, --pd, --position, --zmerge."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from _helpers import channel_names, oiiotool, read_pixels
from _tolerances import atol, rtol

from oiio_plugins.cli import main
from reshadow.composite import porter_duff, zcomposite
from reshadow.io import read_depth_image


def test_zcomposite_matches_the_core(pair, tmp_path):
    a, b = pair
    out = tmp_path / "c.exr"
    assert main([a, b, "--zcomposite:filter=center", "-o", str(out)]) == 0
    A, B = read_depth_image(a), read_depth_image(b)
    rgba, z = zcomposite(A.rgba, A.z, B.rgba, B.z, filter="center")
    got = read_depth_image(out)
    np.testing.assert_allclose(
        got.rgba, rgba, rtol=rtol(np.float32), atol=atol(np.float32)
    )
    np.testing.assert_array_equal(got.z, z)
    # red (A, depth 3) in front on the left, blue (B, depth 4) on the right
    assert np.allclose(got.rgba[0, 0], [1, 0, 0, 1]) and got.z[0, 0] == 3
    assert np.allclose(got.rgba[0, -1], [0, 0, 1, 1]) and got.z[0, -1] == 4
    # A's camera, and both files' lights
    assert got.camera.view_differences(A.camera) == []
    assert len(got.lights) == 2


def test_zcomposite_swapped_inputs(pair, tmp_path):
    a, b = pair
    ab, ba = tmp_path / "ab.exr", tmp_path / "ba.exr"
    assert main([a, b, "--zcomposite", "-o", str(ab)]) == 0
    assert main([b, a, "--zcomposite", "-o", str(ba)]) == 0
    np.testing.assert_allclose(
        read_depth_image(ab).rgba, read_depth_image(ba).rgba, atol=atol(np.float32)
    )


def test_zcomposite_of_n_inputs(pair, tmp_path, write_image):
    a, b = pair
    near = np.full((24, 32), 10.0, np.float32)
    near[:4] = 1.0  # a green band nearest of all at the top
    c = write_image(tmp_path / "g.exr", near, (0, 1, 0))
    out3, chain = tmp_path / "three.exr", tmp_path / "chain.exr"
    assert main([a, b, c, "--zcomposite:n=3:filter=none", "-o", str(out3)]) == 0
    assert (
        main(
            [
                a,
                b,
                "--zcomposite:filter=none",
                c,
                "--zcomposite:filter=none",
                "-o",
                str(chain),
            ]
        )
        == 0
    )
    three = read_depth_image(out3)
    assert np.array_equal(three.rgba, read_depth_image(chain).rgba)
    assert np.allclose(three.rgba[0, -1], [0, 1, 0, 1])
    assert np.allclose(three.rgba[10, 0], [1, 0, 0, 1])


def test_zcomposite_bad_n(pair, capsys):
    a, b = pair
    assert main([a, b, "--zcomposite:n=0"]) == 1
    assert capsys.readouterr().err.startswith("reshadow ERROR: -zcomposite : ")


def test_zcomposite_bad_filter(pair, tmp_path, capsys):
    a, b = pair
    rc = main([a, b, "--zcomposite:filter=bogus", "-o", str(tmp_path / "c.exr")])
    assert rc == 1
    err = capsys.readouterr().err
    assert err.startswith("reshadow ERROR: -zcomposite : ") and "bogus" in err


def test_zcomposite_keeps_extra_channels_of_the_nearer(tmp_path, write_image):
    h, w = 24, 32
    za = np.full((h, w), 5.0)
    za[:, :16] = 3.0
    shadow = np.full((h, w), 0.75, np.float32)
    a = write_image(tmp_path / "a.exr", za, channels={"shadow": shadow})
    b = write_image(tmp_path / "b.exr", np.full((h, w), 4.0), (0, 0, 1))
    out = tmp_path / "c.exr"
    assert main([a, b, "--zcomposite:filter=none", "-o", str(out)]) == 0
    got = read_depth_image(out)
    assert np.all(got.channels["shadow"][:, :16] == 0.75)
    assert np.all(got.channels["shadow"][:, 16:] == 0)  # B is nearer and has none


def test_zover_equals_oiiotool(pair, tmp_path):
    tool = oiiotool()
    a, b = pair
    ours, theirs = tmp_path / "ours.exr", tmp_path / "theirs.exr"
    assert main([a, b, "--zover", "-o", str(ours)]) == 0
    subprocess.run([tool, a, b, "--zover", "-o", str(theirs)], check=True)
    assert np.array_equal(read_pixels(ours), read_pixels(theirs))
    assert channel_names(ours) == channel_names(theirs)


def test_zover_zeroisinf_equals_oiiotool(tmp_path, write_image):
    tool = oiiotool()
    z = np.full((24, 32), 2.0, np.float32)
    z[:, :10] = 0.0  # no depth, written as 0
    a = write_image(tmp_path / "a.exr", z)
    b = write_image(tmp_path / "b.exr", np.full((24, 32), 3.0), (0, 0, 1))
    ours, theirs = tmp_path / "ours.exr", tmp_path / "theirs.exr"
    assert main([a, b, "--zover:zeroisinf=1", "-o", str(ours)]) == 0
    subprocess.run([tool, a, b, "--zover:zeroisinf=1", "-o", str(theirs)], check=True)
    assert np.array_equal(read_pixels(ours), read_pixels(theirs))
    assert np.allclose(read_pixels(ours)[0, 0, :3], [0, 0, 1])  # B shows where A is 0


def test_zcomposite_none_equals_zover_on_opaque_layers(pair, tmp_path):
    a, b = pair
    zc, zo = tmp_path / "zc.exr", tmp_path / "zo.exr"
    assert main([a, b, "--zcomposite:filter=none", "-o", str(zc)]) == 0
    assert main([a, b, "--zover", "-o", str(zo)]) == 0
    assert np.array_equal(read_depth_image(zc).rgba, read_depth_image(zo).rgba)


@pytest.mark.parametrize("op", ["over", "in", "out", "atop", "xor", "under"])
def test_porter_duff_commands(op, tmp_path, write_image):
    h, w = 24, 32
    za = np.full((h, w), np.inf, np.float32)
    za[:, :20] = 2.0
    zb = np.full((h, w), np.inf, np.float32)
    zb[:, 12:] = 3.0
    a = write_image(tmp_path / "a.exr", za)
    b = write_image(tmp_path / "b.exr", zb, (0, 0, 1))
    out = tmp_path / "c.exr"
    assert main([a, b, "--pd", op, "-o", str(out)]) == 0
    A, B = read_depth_image(a), read_depth_image(b)
    got = read_depth_image(out)
    np.testing.assert_allclose(got.rgba, porter_duff(op, A.rgba, B.rgba), atol=1e-6)
    covered = got.rgba[..., 3] > 0
    assert np.all(np.isfinite(got.z[covered])) and np.all(np.isinf(got.z[~covered]))


def test_pd_lists_the_cores_operators():
    from oiio_plugins.commands.composite import _PD_OPS
    from reshadow.composite import PORTER_DUFF_OPS

    assert _PD_OPS == PORTER_DUFF_OPS


def test_pd_unknown_operator(pair, capsys):
    a, b = pair
    assert main([a, b, "--pd", "sideways"]) == 1
    assert capsys.readouterr().err.startswith(
        "reshadow ERROR: -pd : unknown Porter-Duff operator 'sideways'"
    )


def test_position_pass(pair, tmp_path):
    a, _ = pair
    out = tmp_path / "p.exr"
    assert main([a, "--position", "-o", str(out)]) == 0
    assert channel_names(out) == ["P.X", "P.Y", "P.Z"]
    src = read_depth_image(a)
    want = src.camera.to_world(src.camera.points(src.z))
    np.testing.assert_allclose(read_pixels(out), want, rtol=1e-5, atol=1e-5)
    # keeps the metadata (camera)
    assert oiio.ImageBuf(str(out)).spec().getattribute("worldToCamera") is not None


def test_position_append_and_no_depth_is_nan(tmp_path, write_image):
    z = np.full((24, 32), 4.0, np.float32)
    z[0, 0] = np.inf
    a = write_image(tmp_path / "a.exr", z)
    out = tmp_path / "p.exr"
    assert main([a, "--position:append=1", "-o", str(out)]) == 0
    got = read_depth_image(out)
    assert set(got.channels) == {"P.X", "P.Y", "P.Z"}
    assert np.isnan(got.channels["P.X"][0, 0]) and np.isfinite(
        got.channels["P.X"][1, 1]
    )


def test_position_without_camera_is_a_clear_error(tmp_path, write_image, capsys):
    a = write_image(tmp_path / "a.exr", np.full((24, 32), 4.0), cam=None)
    assert main([a, "--position", "-o", str(tmp_path / "p.exr")]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"reshadow ERROR: -position : {a}: a position pass needs")
    assert "worldToCamera" in err
    assert not (tmp_path / "p.exr").exists()


def test_zmerge_attaches_depth(pair, tmp_path):
    a, _ = pair
    rgba, depth, out = (tmp_path / n for n in ("rgba.exr", "z.exr", "m.exr"))
    assert main([a, "--ch", "R,G,B,A", "-o", str(rgba)]) == 0
    assert main([a, "--ch", "Z", "-o", str(depth)]) == 0
    assert main([str(rgba), str(depth), "--zmerge", "-o", str(out)]) == 0
    got, src = read_depth_image(out), read_depth_image(a)
    assert np.array_equal(got.z, src.z) and np.array_equal(got.rgba, src.rgba)


def test_preview_png(pair, tmp_path):
    a, b = pair
    png = tmp_path / "look.png"
    assert main([a, b, "--zcomposite", "--preview", str(png)]) == 0
    px = read_pixels(png)
    assert px.shape == (24, 32, 3)
    assert np.allclose(px[0, 0], [1, 0, 0]) and np.allclose(px[0, -1], [0, 0, 1])


def _crossing(tmp_path, write_image, camera):
    """Two planes crossing at a slant, and an antialiased silhouette of B."""
    h, w = camera.height, camera.width
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    za = 3.0 + 0.11 * xx + 0.02 * yy
    zb = np.full((h, w), 4.5, np.float32)
    zb[:, -3:] = np.inf  # B stops before the right edge
    a = write_image(tmp_path / "a.exr", za, (1, 0, 0))
    b = write_image(tmp_path / "b.exr", zb, (0, 0, 1))
    img = read_depth_image(b)
    img.rgba[:, -4] *= 0.5  # a partly covered column
    from reshadow.io import write_depth_image

    write_depth_image(img, b)
    return a, b


def _bits(x):
    return np.ascontiguousarray(x).view(np.uint32)


@pytest.mark.parametrize("modifiers", ["", ":filter=none", ":supersample=4"])
def test_zcomposite_is_the_kernel_bit_for_bit(modifiers, tmp_path, write_image, camera):
    a, b = _crossing(tmp_path, write_image, camera)
    out = tmp_path / "c.exr"
    assert main([a, b, f"--zcomposite{modifiers}", "-o", str(out)]) == 0
    A, B = read_depth_image(a), read_depth_image(b)
    kw = {"filter": "none"} if "none" in modifiers else {}
    if "supersample" in modifiers:
        kw["supersample"] = 4
    rgba, z = zcomposite(A.rgba, A.z, B.rgba, B.z, engine="numba", **kw)
    got = read_depth_image(out)
    np.testing.assert_array_equal(_bits(got.rgba), _bits(rgba))
    np.testing.assert_array_equal(_bits(got.z), _bits(z))
    if not kw:  # the crossing blends: not the point test
        assert 0 < np.count_nonzero(got.rgba[..., 0] * got.rgba[..., 2])
    assert oiio.ImageBuf(str(out)).spec().getattribute("compression") == "zip"


def test_supersample_modifier_changes_the_crossing(tmp_path, write_image, camera):
    a, b = _crossing(tmp_path, write_image, camera)
    one, four = tmp_path / "1.exr", tmp_path / "4.exr"
    assert main([a, b, "--zcomposite:supersample=1", "-o", str(one)]) == 0
    assert main([a, b, "--zcomposite:supersample=4", "-o", str(four)]) == 0
    assert not np.array_equal(read_pixels(one), read_pixels(four))


def test_zcomposite_starts_without_numba(tmp_path, write_image, camera):
    # a single command pays for every module it imports: none of these, which
    # it does not need (numpy.ma came with np.unique, ~10 ms; logging and
    # tempfile a few ms each), unless the interpreter's start-up loaded them
    import os
    import sys

    a, b = _crossing(tmp_path, write_image, camera)
    unneeded = ("numba", "scipy", "numpy.ma", "logging", "tempfile", "pxr")
    code = (
        "import sys; before = set(sys.modules); from oiio_plugins.cli import main; "
        f"rc = main([{a!r}, {b!r}, '--zcomposite', '-o', {str(tmp_path / 'c.exr')!r}]);"
        f" print(rc, sorted(m for m in {unneeded!r} if m in set(sys.modules) - before))"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env
    )
    assert out.stdout.strip() == "0 []", out.stderr


def test_zcomposite_negative_depth_names_the_file(tmp_path, write_image, capsys):
    z = np.full((24, 32), 2.0, np.float32)
    z[3, 4] = -1.0
    a = write_image(tmp_path / "a.exr", z)
    b = write_image(tmp_path / "b.exr", np.full((24, 32), 3.0), (0, 0, 1))
    assert main([a, b, "--zcomposite", "-o", str(tmp_path / "c.exr")]) == 1
    err = capsys.readouterr().err
    assert f"{a}: 1 pixel(s) have negative depth" in err


@pytest.mark.parametrize(
    "command, after",
    [
        ("--zcomposite", ["-o", "c.exr"]),  # the strips, computed as written
        ("--zcomposite", ["--pop"]),  # the strips, computed at once
        ("--zcomposite:filter=center", ["-o", "c.exr"]),  # through DepthImage
        ("--zcomposite:n=3", ["-o", "c.exr"]),  # a fold of strips
        ("--pd", ["over", "-o", "c.exr"]),
    ],
)
def test_negative_depth_is_one_error_line(
    tmp_path, write_image, capsys, command, after
):
    z = np.full((24, 32), 2.0, np.float32)
    z[3, 4:7] = -1.0
    a = write_image(tmp_path / "a.exr", np.full((24, 32), 3.0))
    b = write_image(tmp_path / "b.exr", np.full((24, 32), 4.0))
    neg = write_image(tmp_path / "neg.exr", z, (0, 0, 1))
    inputs = [a, b, neg] if command.endswith("n=3") else [a, neg]
    after = [str(tmp_path / x) if x.endswith(".exr") else x for x in after]
    argv = [*inputs, command, *after]
    assert main(argv) == 1
    captured = capsys.readouterr()
    name = command.split(":")[0].lstrip("-")
    assert captured.err.splitlines() == [
        f"reshadow ERROR: -{name} : {neg}: 3 pixel(s) have negative depth",
        "Full command line was:",
        f"> reshadow {' '.join(argv)}",
    ]
    assert not (tmp_path / "c.exr").exists()


def test_zcomposite_truncated_input_is_a_clear_error(pair, tmp_path, capsys):
    # the inputs are read in the background: the error is the same
    a, b = pair
    data = Path(b).read_bytes()
    bad = tmp_path / "bad.exr"
    bad.write_bytes(data[: len(data) * 3 // 4])
    out = tmp_path / "c.exr"
    assert main([a, str(bad), "--zcomposite", "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"reshadow ERROR: -zcomposite : {bad}: cannot read: "), err
    assert not out.exists()


def test_output_streams_the_composite_and_other_commands_compute_it(
    tmp_path, write_image, camera, monkeypatch
):
    # the last -o writes the composite strip by strip as it is computed;
    # anywhere else it is computed whole: the files hold the same pixels as
    # the core's fold, and the streamed file is the same file
    import reshadow.io as rio

    streamed = []
    real = rio.atomic_write_strips

    def spy(spec, strips, path):
        streamed.append(Path(path).name)
        return real(spec, strips, path)

    monkeypatch.setattr(rio, "atomic_write_strips", spy)
    a, b = _crossing(tmp_path, write_image, camera)
    near = np.full((camera.height, camera.width), 9.0, np.float32)
    near[5:9] = 3.5  # crosses both layers
    c = write_image(tmp_path / "g.exr", near, (0, 1, 0))
    one, two, fold, three = (tmp_path / f"{n}.exr" for n in ("1", "2", "f", "3"))
    assert main([a, b, "--zcomposite", "-o", str(one)]) == 0
    assert (
        main([a, b, "--zcomposite", "-o", str(tmp_path / "x.exr"), "-o", str(two)]) == 0
    )
    assert main([a, b, "--zcomposite", c, "--zcomposite", "-o", str(fold)]) == 0
    assert main([a, b, c, "--zcomposite:n=3", "-o", str(three)]) == 0
    assert streamed == ["1.exr", "f.exr", "3.exr"]
    A, B, C = (read_depth_image(p) for p in (a, b, c))
    rgba, z = zcomposite(A.rgba, A.z, B.rgba, B.z, engine="numba")
    np.testing.assert_array_equal(_bits(read_depth_image(one).rgba), _bits(rgba))
    assert Path(one).read_bytes() == Path(two).read_bytes()
    rgba, z = zcomposite(rgba, z, C.rgba, C.z, engine="numba")
    for path in (fold, three):
        got = read_depth_image(path)
        np.testing.assert_array_equal(_bits(got.rgba), _bits(rgba))
        np.testing.assert_array_equal(_bits(got.z), _bits(z))


def test_output_of_another_type_computes_the_composite_whole(pair, tmp_path):
    a, b = pair
    full, half = tmp_path / "f.exr", tmp_path / "h.exr"
    assert main([a, b, "--zcomposite", "-o", str(full)]) == 0
    assert main([a, b, "--zcomposite", "-o:type=half", str(half)]) == 0
    spec = oiio.ImageBuf(str(half)).spec()
    assert [f.basetype for f in spec.channelformats][:4] == [oiio.HALF] * 4
    np.testing.assert_allclose(
        read_depth_image(half).rgba, read_depth_image(full).rgba, atol=1e-3
    )
    np.testing.assert_array_equal(read_depth_image(half).z, read_depth_image(full).z)


def test_an_error_found_while_writing_is_the_composites(tmp_path, write_image, capsys):
    # the all-NaN depth shows once every strip is computed: reported as the
    # composite's, and the output is not written
    a = write_image(tmp_path / "a.exr", np.full((24, 32), 2.0))
    b = write_image(tmp_path / "b.exr", np.full((24, 32), 3.0), (0, 0, 1))
    img = read_depth_image(b)
    img.z[:] = np.nan
    import reshadow.io as rio

    rio.write_depth_image(img, b)
    out = tmp_path / "c.exr"
    assert main([a, b, "--zcomposite", "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"reshadow ERROR: -zcomposite : {b}"), err
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.exr", "b.exr"]


@pytest.mark.parametrize(
    "after", [[], ["--pop"], ["--info"], ["-o", "x.exr", "-o", "y.exr"]]
)
def test_an_error_in_the_pixels_fails_whatever_follows(
    tmp_path, write_image, after, capsys
):
    # negative depth is found in the pixels: computed at once unless only an
    # output follows, so the run fails and nothing is written in every case
    z = np.full((24, 32), 2.0, np.float32)
    z[3, 4] = -1.0
    a = write_image(tmp_path / "a.exr", np.full((24, 32), 3.0))
    neg = write_image(tmp_path / "neg.exr", z, (0, 0, 1))
    args = [a, neg, "--zcomposite"] + [
        str(tmp_path / x) if x.endswith(".exr") else x for x in after
    ]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert f"reshadow ERROR: -zcomposite : {neg}: 1 pixel(s) have negative depth" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.exr", "neg.exr"]


def test_no_error_exit_goes_on_with_the_composites_inputs(
    tmp_path, write_image, capsys
):
    # as for any command: the failed composite's inputs stay on the stack
    z = np.full((24, 32), 2.0, np.float32)
    z[3, 4] = -1.0
    a = write_image(tmp_path / "a.exr", np.full((24, 32), 3.0))
    neg = write_image(tmp_path / "neg.exr", z, (0, 0, 1))
    out = tmp_path / "top.exr"
    assert main(["--no-error-exit", a, neg, "--zcomposite", "-o", str(out)]) == 1
    assert capsys.readouterr().err.count("reshadow ERROR:") == 1
    np.testing.assert_array_equal(read_pixels(out), read_pixels(neg))


@pytest.mark.parametrize("bad", ["a", "b", "both"])
def test_zcomposite_of_images_with_extra_channels_names_the_bad_input(
    tmp_path, camera, capsys, bad
):
    # Images with channels beyond RGBAZ composite as depth images, the
    # second read while the first is: one line names the truncated file
    # (the first when both are), no output
    from reshadow.image import DepthImage
    from reshadow.io import write_depth_image

    rng = np.random.default_rng(1)
    h, w = 120, 160
    paths = {}
    for key in ("a", "b"):
        z = rng.uniform(2, 6, (h, w)).astype(np.float32)
        img = DepthImage(np.full((h, w, 4), 0.5, np.float32), z, None)
        img.channels["id"] = rng.random((h, w)).astype(np.float32)
        full = tmp_path / f"{key}_full.exr"
        write_depth_image(img, full)
        data = full.read_bytes()
        paths[key] = tmp_path / f"{key}.exr"
        cut = bad in (key, "both")
        paths[key].write_bytes(data[: len(data) * 2 // 3] if cut else data)
    out = tmp_path / "c.exr"
    argv = [str(paths["a"]), str(paths["b"]), "--zcomposite", "-o", str(out)]
    assert main(argv) == 1
    err = capsys.readouterr().err
    named, other = ("a", "b") if bad != "b" else ("b", "a")
    line = err.splitlines()[0]
    assert line.startswith("reshadow ERROR: -zcomposite : ") and "Traceback" not in err
    assert str(paths[named]) in line and str(paths[other]) not in line
    assert not out.exists()
