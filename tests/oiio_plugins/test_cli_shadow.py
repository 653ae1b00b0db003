"""Shadow commands: --reshadow, --shadowmap, --reconstruct."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from oiio_plugins.cli import main
from reshadow.camera import Camera
from reshadow.image import DepthImage
from reshadow.io import read_depth_image, write_depth_image
from reshadow.shadows.lights import Light, light_shares

pytest.importorskip("embreex")

SCENES = Path(__file__).resolve().parents[2] / "examples" / "scenes"
W, H = 64, 48


@pytest.fixture(scope="module")
def scene_files(tmp_path_factory):
    """ball_over_plane at 64x48: the ball layer, the plane layer, the whole."""
    render = pytest.importorskip("reshadow.testing.render")
    d = tmp_path_factory.mktemp("ball_over_plane")
    kw = dict(width=W, height=H, supersample=2)
    path = SCENES / "ball_over_plane.toml"
    files = {}
    for name, layers in (("ball", ["ball"]), ("plane", ["plane"]), ("full", None)):
        img = render.render(path, layers=layers, **kw)
        files[name] = str(d / f"{name}.exr")
        write_depth_image(img, files[name])
    return files


def composite_of(*args, tmp_path, name="c.exr"):
    out = tmp_path / name
    assert main([*args, "--zcomposite", "-o", str(out)]) == 0
    return read_depth_image(out)


def shadow_iou(out, base, full, *, strength=1.0):
    """IoU of the pixels `out` darkened against those the full render darkened.

    Both against the plain composite `base`, by half the weakest light's
    share (times `strength` for `out`, the fraction of a blocked light its
    reshadowing takes away: 1 for strength=auto, which takes what the light
    gave), so that a dome's darkening counts alike on both sides (the ball's
    underside, whose sky the plane hides, is one); over opaque pixels that
    the layers alone leave lit (a shadow a layer casts on itself is in its
    own file already).
    """
    from reshadow.testing.metrics import darkened

    # Lights without a share (the dome) put nothing in the shadow channel
    shares = light_shares(full.lights)
    tau = 0.5 * shares[shares > 0].min()
    opaque = full.rgba[..., 3] > 0.99
    opaque &= ~(base.channels.get("shadow", np.zeros(base.shape)) > tau)
    truth = darkened(full.rgba, base.rgba, tau, opaque=opaque)
    ours = darkened(out.rgba, base.rgba, strength * tau, opaque=opaque)
    return (truth & ours).sum() / max((truth | ours).sum(), 1)


def test_reshadow_then_zcomposite_matches_full_render(scene_files, tmp_path):
    f = scene_files
    base = composite_of(f["ball"], f["plane"], tmp_path=tmp_path, name="base.exr")
    full = read_depth_image(f["full"])
    # The exact chain of the issue, no options: the default preset
    out = tmp_path / "out.exr"
    argv = [f["ball"], f["plane"], "--reshadow", "--zcomposite", "-o", str(out)]
    assert main(argv) == 0
    got = read_depth_image(out)
    assert shadow_iou(got, base, full) >= 0.95
    assert (got.rgba[..., :3] <= base.rgba[..., :3] + 1e-6).all()
    # The thesis' configuration grows the shadow by the box filter's ring
    thesis = composite_of(
        f["ball"], f["plane"], "--reshadow:quality=thesis", tmp_path=tmp_path
    )
    # (its strength 0.5 takes half of a blocked light)
    thesis_iou = shadow_iou(thesis, base, full, strength=0.5)
    assert thesis_iou < shadow_iou(got, base, full)
    assert "shadow" in got.channels and got.channels["shadow"].max() > 0.5


def test_reshadow_options_reach_the_core(scene_files, tmp_path):
    from reshadow.composite import zcomposite
    from reshadow.shadows import reshadow_pair

    f = scene_files
    mods = "filter=box:width=2:strength=0.7:back=mirror:double=none:segment=0"
    got = composite_of(f["ball"], f["plane"], f"--reshadow:{mods}", tmp_path=tmp_path)
    a, b = read_depth_image(f["ball"]), read_depth_image(f["plane"])
    a2, b2 = reshadow_pair(
        a, b, filter="box", width=2, strength=0.7, back="mirror", double="none"
    )
    rgba, _ = zcomposite(a2.rgba, a2.z, b2.rgba, b2.z)
    np.testing.assert_allclose(got.rgba, rgba, atol=1e-6)


def test_mutual_off_leaves_a_unchanged(scene_files, tmp_path):
    f = scene_files
    a_out = tmp_path / "a.exr"
    argv = [f["ball"], f["plane"], "--reshadow:mutual=0", "--pop", "-o", str(a_out)]
    assert main(argv) == 0
    assert np.array_equal(
        read_depth_image(a_out).rgba, read_depth_image(f["ball"]).rgba
    )


def test_verbose_says_how_each_shadow_is_darkened(scene_files, tmp_path, capsys):
    f = scene_files
    argv = [f["ball"], f["plane"], "--reshadow", "-o", str(tmp_path / "o.exr")]
    assert main(argv) == 0
    assert "each shadow removes" not in capsys.readouterr().out
    assert main(["-v", *argv]) == 0
    out = capsys.readouterr().out.splitlines()
    said = [line for line in out if line.startswith("reshadow:   ")]
    assert any("plane.exr" in line and "each shadow removes" in line for line in said)
    assert out[0] == "reshadow: --reshadow"


@pytest.mark.parametrize(
    "mod",
    [
        '--reshadow:light=\'{"type": "point", "position": [2, 7\'',
        "--reshadow:light={not json}",
        '--reshadow:light={"type":"point"}',  # no position
        "--reshadow:lights=[1, 2]",
    ],
)
def test_bad_light_json_is_an_error(scene_files, tmp_path, capsys, mod):
    f = scene_files
    out = tmp_path / "out.exr"
    assert main([f["ball"], f["plane"], mod, "--zcomposite", "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("reshadow ERROR: -reshadow : ")
    assert "light" in err.splitlines()[0]
    assert not out.exists() and not list(tmp_path.iterdir())


def test_not_the_same_view_is_an_error(tmp_path, capsys):
    z = np.full((12, 16), 5.0, np.float32)
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=16, height=12)
    other = Camera.look_at((0, 0, 0), (0, 0, 1), fov=45, width=16, height=12)
    light = [Light("point", (0.0, 5.0, 2.0))]
    a, b = str(tmp_path / "a.exr"), str(tmp_path / "b.exr")
    write_depth_image(DepthImage(None, z, cam, light), a)
    write_depth_image(DepthImage(None, z + 1, other, light), b)
    out = tmp_path / "out.exr"
    assert main([a, b, "--reshadow", "--zcomposite", "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("reshadow ERROR: -reshadow : ")
    assert "not the same view" in err and "field of view" in err
    assert not out.exists()


@pytest.mark.parametrize("bad", ["a", "b", "both"])
def test_a_truncated_input_is_named_a_first(scene_files, tmp_path, capsys, bad):
    # One line names the truncated file (A when both are), no traceback,
    # no output
    paths = {}
    for key, name in (("a", "ball"), ("b", "plane")):
        data = Path(scene_files[name]).read_bytes()
        paths[key] = tmp_path / f"{key}.exr"
        cut = bad in (key, "both")
        paths[key].write_bytes(data[: len(data) // 2] if cut else data)
    out = tmp_path / "out.exr"
    args = [str(paths["a"]), str(paths["b"]), "--reshadow", "--zcomposite"]
    assert main([*args, "-o", str(out)]) == 1
    err = capsys.readouterr().err
    named, other = ("a", "b") if bad != "b" else ("b", "a")
    line = err.splitlines()[0]
    assert line.startswith("reshadow ERROR: -reshadow : ") and "Traceback" not in err
    assert str(paths[named]) in line and str(paths[other]) not in line
    assert not out.exists()


def _unlit(src, dst):
    img = read_depth_image(src)
    img.lights = []
    write_depth_image(img, dst)
    return str(dst)


def test_no_lights_passes_through(scene_files, tmp_path, capsys):
    a = _unlit(scene_files["ball"], tmp_path / "a.exr")
    b = _unlit(scene_files["plane"], tmp_path / "b.exr")
    plain = composite_of(a, b, tmp_path=tmp_path, name="plain.exr")
    capsys.readouterr()
    out = tmp_path / "out.exr"
    assert main(["-v", a, b, "--reshadow", "--zcomposite", "-o", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert "-reshadow : no lights" in stdout and "unchanged" in stdout
    assert np.array_equal(read_depth_image(out).rgba, plain.rgba)
    # Quiet without -v
    assert main([a, b, "--reshadow", "--zcomposite", "-o", str(out)]) == 0
    assert "no lights" not in capsys.readouterr().out


def test_unlit_files_are_composited_as_without_reshadow(scene_files, tmp_path):
    # Files whose headers hold no light: no pixel read for --reshadow, no
    # shadow engine or numba loaded, the composite streamed from the files
    import os
    import subprocess
    import sys

    a = _unlit(scene_files["ball"], tmp_path / "a.exr")
    b = _unlit(scene_files["plane"], tmp_path / "b.exr")
    plain = composite_of(a, b, tmp_path=tmp_path, name="plain.exr")
    out = tmp_path / "out.exr"
    code = (
        "import sys\n"
        "from oiio_plugins.cli import main\n"
        f"rc = main([{a!r}, {b!r}, '--reshadow', '--zcomposite', '-o', {str(out)!r}])\n"
        "heavy = ('numba', 'reshadow.shadows.engine', 'embreex', 'cv2')\n"
        "print(rc, sorted(m for m in heavy if m in sys.modules))\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split("\n")[-2] == "0 []"
    assert np.array_equal(read_depth_image(out).rgba, plain.rgba)


def test_the_unread_pass_through_takes_only_unlit_single_part_exr(
    scene_files, tmp_path, capsys
):
    # A TIFF keeps its lights in its description, not in a header attribute
    # of its own: it is read and reshadowed, not passed through
    a = read_depth_image(scene_files["ball"])
    b = read_depth_image(scene_files["plane"])
    write_depth_image(a, tmp_path / "a.tif")
    write_depth_image(b, tmp_path / "b.tif")
    ta, tb = str(tmp_path / "a.tif"), str(tmp_path / "b.tif")
    plain = composite_of(ta, tb, tmp_path=tmp_path, name="plain.exr")
    out = tmp_path / "out.exr"
    assert main(["-v", ta, tb, "--reshadow", "--zcomposite", "-o", str(out)]) == 0
    assert "no lights" not in capsys.readouterr().out
    assert not np.array_equal(read_depth_image(out).rgba, plain.rgba)
    # unlit files still have their modifiers checked
    ua = _unlit(scene_files["ball"], tmp_path / "ua.exr")
    ub = _unlit(scene_files["plane"], tmp_path / "ub.exr")
    argv = [ua, ub, "--reshadow:method=raycast:steps=4", "--zcomposite",
            "-o", str(tmp_path / "x.exr")]  # fmt: skip
    assert main(argv) == 1
    assert "steps" in capsys.readouterr().err


def test_light_modifier_adds_and_lights_replaces(scene_files, tmp_path):
    a = _unlit(scene_files["ball"], tmp_path / "a.exr")
    b = _unlit(scene_files["plane"], tmp_path / "b.exr")
    plain = composite_of(a, b, tmp_path=tmp_path, name="plain.exr")
    full = read_depth_image(scene_files["full"])
    # The scene's own light, given on the command line (unquoted JSON)
    pos = list(full.lights[0].position)
    light = json.dumps({"type": "point", "position": pos}).replace(" ", "")
    lit = composite_of(a, b, f"--reshadow:light={light}:filter=none", tmp_path=tmp_path)
    # A light given without its intensity: strength=auto falls back to the
    # thesis' 0.5
    assert shadow_iou(lit, plain, full, strength=0.5) >= 0.9
    assert len(lit.lights) == 1 and np.allclose(lit.lights[0].position, pos)
    # lights= replaces the files' lights: an empty list leaves no light
    f = scene_files
    none = composite_of(
        f["ball"], f["plane"], "--reshadow:lights=[]", tmp_path=tmp_path
    )
    base = composite_of(f["ball"], f["plane"], tmp_path=tmp_path, name="base.exr")
    assert np.array_equal(none.rgba, base.rgba)


def test_empty_caster_passes_through(scene_files, tmp_path, capsys):
    src = read_depth_image(scene_files["ball"])
    empty = str(tmp_path / "empty.exr")
    write_depth_image(
        DepthImage(None, np.full(src.shape, np.inf), src.camera, src.lights), empty
    )
    out = tmp_path / "out.exr"
    plane = scene_files["plane"]
    argv = ["-v", empty, plane, "--reshadow", "--swap", "--pop", "-o", str(out)]
    assert main(argv) == 0
    assert "empty.exr has no depth" in capsys.readouterr().out
    assert np.array_equal(read_depth_image(out).rgba, read_depth_image(plane).rgba)


def test_shadowmap(scene_files, tmp_path):
    import OpenImageIO as oiio

    f = scene_files
    out = tmp_path / "map.exr"
    assert main([f["plane"], f["ball"], "--shadowmap", "-o", str(out)]) == 0
    buf = oiio.ImageBuf(str(out))
    assert list(buf.spec().channelnames) == ["shadowmap"]
    assert buf.spec().getattribute("worldToCamera") is not None
    m = buf.get_pixels(oiio.FLOAT)[..., 0]
    assert 0.0 <= m.min() and m.max() <= 1.0
    # Dark exactly where the full render's plane is in the ball's shadow
    full = read_depth_image(f["full"])
    on_plane = read_depth_image(f["ball"]).rgba[..., 3] == 0
    truth = (full.channels["shadow"] > 0.5) & on_plane
    dark = (m < 0.5) & on_plane
    assert (truth & dark).sum() / (truth | dark).sum() >= 0.8
    out2 = tmp_path / "per.exr"
    assert main([f["plane"], f["ball"], "--shadowmap:perlight=1", "-o", str(out2)]) == 0
    names = list(oiio.ImageBuf(str(out2)).spec().channelnames)
    assert names == [f"shadowmap.{i}" for i in range(len(full.lights))]


@pytest.mark.parametrize(
    "mods",
    [
        ":method=shadowmap:resolution=512",
        ":method=screenspace",
        ":quality=draft",
        ":quality=final:perlight=1",
    ],
)
def test_shadowmap_method_and_quality(scene_files, tmp_path, mods):
    import OpenImageIO as oiio

    f = scene_files
    out = tmp_path / "m.exr"
    assert main([f["plane"], f["ball"], f"--shadowmap{mods}", "-o", str(out)]) == 0
    m = oiio.ImageBuf(str(out)).get_pixels(oiio.FLOAT)[..., 0]
    full = read_depth_image(f["full"])
    on_plane = read_depth_image(f["ball"]).rgba[..., 3] == 0
    truth = (full.channels["shadow"] > 0.5) & on_plane
    dark = (m < 0.5) & on_plane
    # every backend and preset finds the ball's shadow on the plane
    assert (truth & dark).sum() / (truth | dark).sum() >= 0.6


def test_shadowmap_bad_method_is_an_error(scene_files, tmp_path, capsys):
    f = scene_files
    out = tmp_path / "m.exr"
    argv = [f["plane"], f["ball"], "--shadowmap:method=magic", "-o", str(out)]
    assert main(argv) == 1
    assert capsys.readouterr().err.startswith("reshadow ERROR: -shadowmap : ")
    assert not out.exists()


def test_reconstruct_writes_a_mesh(scene_files, tmp_path, capsys):
    import trimesh

    from reshadow.surface import reconstruct

    img = read_depth_image(scene_files["ball"])
    expect = reconstruct(img.z, img.camera)
    ply = tmp_path / "ball.ply"
    assert main([scene_files["ball"], "--reconstruct", "-o", str(ply)]) == 0
    mesh = trimesh.load(ply, process=False)
    assert len(mesh.faces) == len(expect.faces)
    assert np.allclose(mesh.vertices, expect.vertices, atol=1e-5)
    # A closed back roughly doubles the triangles; world coordinates
    closed = tmp_path / "closed.obj"
    argv = [scene_files["ball"], "--reconstruct:back=auto:world=1", "-o", str(closed)]
    assert main(argv) == 0
    back = trimesh.load(closed, process=False)
    assert len(back.faces) > 2 * len(expect.faces)
    centre = np.asarray(back.vertices).mean(0)
    assert np.linalg.norm(centre - [0.0, 1.2, 0.0]) < 0.5  # the ball, in world
    # Not an image format, and not for image commands
    capsys.readouterr()
    bad = tmp_path / "ball.exr"
    assert main([scene_files["ball"], "--reconstruct", "-o", str(bad)]) == 1
    assert "written as .ply" in capsys.readouterr().err and not bad.exists()
    argv = [scene_files["ball"], "--reconstruct", scene_files["plane"], "--zcomposite"]
    assert main(argv) == 1
    assert "is a mesh" in capsys.readouterr().err


def test_help_and_unknown_modifier(scene_files, tmp_path, capsys):
    from oiio_plugins.cli import help_text

    text = help_text()
    for name in ("--reshadow", "--shadowmap", "--reconstruct"):
        assert name in text
    assert "pushes both reshadowed" in text and "light=, lights=" in text
    out = tmp_path / "o.exr"
    f = scene_files
    assert main([f["ball"], f["plane"], "--reshadow:biass=1", "-o", str(out)]) == 0
    assert "unknown modifier 'biass'" in capsys.readouterr().err


@pytest.mark.parametrize(
    "mods",
    [
        ":quality=draft",
        ":method=shadowmap:resolution=256",
        ":quality=final",
        ":receiver_density=3",
    ],
)
def test_quality_and_method_modifiers(scene_files, tmp_path, mods):
    from reshadow.io import read_depth_image

    ball, plane = scene_files["ball"], scene_files["plane"]
    out = tmp_path / "q.exr"
    plain = tmp_path / "p.exr"
    assert main([ball, plane, f"--reshadow{mods}", "--zcomposite", "-o", str(out)]) == 0
    assert main([ball, plane, "--zcomposite", "-o", str(plain)]) == 0
    got, base = read_depth_image(out), read_depth_image(plain)
    # The ball's shadow darkens the plane whatever the backend or preset
    darker = got.rgba[..., :3].sum(-1) < base.rgba[..., :3].sum(-1) - 1e-3
    assert darker.sum() > 20


def test_bad_quality_is_an_error(scene_files, tmp_path, capsys):
    ball, plane = scene_files["ball"], scene_files["plane"]
    out = tmp_path / "q.exr"
    assert main([ball, plane, "--reshadow:quality=ultra", "-o", str(out)]) == 1
    assert capsys.readouterr().err.startswith("reshadow ERROR: -reshadow : ")
    assert not out.exists()


def test_receiver_density_modifier_casts_fewer_rays(scene_files, tmp_path):
    from reshadow import _instrument

    ball, plane = scene_files["ball"], scene_files["plane"]
    work = []
    # one ray a pixel in both, so that only the receiver pass differs
    for mods in (":antialias=1", ":antialias=1:receiver_density=3"):
        out = tmp_path / f"r{len(work)}.exr"
        with _instrument.counting() as c:
            assert main([ball, plane, f"--reshadow{mods}", "-o", str(out)]) == 0
            work.append(c["shadow_points"])
    # a small image: its edges are a large share of its pixels
    assert 0 < work[1] < 0.8 * work[0]


# --- one engine, one settings object ------------------------------------------


def _run_counting(argv):
    from reshadow._instrument import counting

    with counting() as c:
        assert main(argv) == 0
    return dict(c)


@pytest.mark.parametrize("command", ["--reshadow", "--shadowmap"])
def test_an_explicit_modifier_wins_over_the_preset(scene_files, tmp_path, command):
    # draft segments its casters; segment=0 given with it runs no segmentation
    # (the whole scene as the caster: the ball on the plane is a depth jump)
    f = scene_files
    args = [f["full"], f["plane"]]
    if command == "--shadowmap":  # the receiver first
        args = args[::-1]
    out = str(tmp_path / "o.exr")
    draft = _run_counting([*args, f"{command}:quality=draft", "-o", out])
    off = _run_counting([*args, f"{command}:quality=draft:segment=0", "-o", out])
    assert draft.get("segmentation_pixels", 0) > 0
    assert off.get("segmentation_pixels", 0) == 0
    # ... and samples=1 given with the default preset casts one ray per
    # point of an area light
    sphere = ':lights={"type":"sphere","position":[2,6,3],"radius":0.8}'
    one = _run_counting([*args, f"{command}{sphere}:samples=1", "-o", out])
    sixteen = _run_counting([*args, f"{command}{sphere}", "-o", out])
    assert 8 * one["shadow_queries"] < sixteen["shadow_queries"]


@pytest.mark.parametrize("command", ["--reshadow", "--shadowmap"])
def test_plain_command_is_the_default_preset_bit_for_bit(
    scene_files, tmp_path, command
):
    f = scene_files
    outs = []
    for i, mod in enumerate(("", ":quality=default")):
        out = tmp_path / f"o{i}.exr"
        extra = ["--zcomposite"] if command == "--reshadow" else []
        assert main([f["ball"], f["plane"], command + mod, *extra, "-o", str(out)]) == 0
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]


def test_invalid_settings_are_one_line_errors(scene_files, tmp_path, capsys):
    f = scene_files
    out = tmp_path / "x.exr"
    bad = [
        (":double=selfmap:method=shadowmap", "needs method='raycast'"),
        (":resolution=512", "knob of method='shadowmap'"),
        (":samples=0", "modifier 'samples'"),
        (":quality=ultra", "modifier 'quality'"),
    ]
    for mod, match in bad:
        assert main([f["ball"], f["plane"], "--reshadow" + mod, "-o", str(out)]) != 0
        err = capsys.readouterr().err
        assert match in err and "Traceback" not in err, err
        assert not out.exists()


@pytest.fixture(scope="module")
def crypto_files(tmp_path_factory):
    """two_spheres at 64x48 with Cryptomatte: the spheres' layer and the plane."""
    render = pytest.importorskip("reshadow.testing.render")
    from segmentation.experiments import EXTRA_SCENES

    d = tmp_path_factory.mktemp("two_spheres")
    kw = dict(width=W, height=H, supersample=2, cryptomatte=True)
    files = {}
    for name in ("caster", "plane"):
        img = render.render(EXTRA_SCENES["two_spheres"], layers=[name], **kw)
        files[name] = str(d / f"{name}.exr")
        write_depth_image(img, files[name])
    return files


def test_reshadow_segment_takes_the_sources_and_the_old_bools(crypto_files, tmp_path):
    from reshadow.shadows import reshadow_pair
    from segmentation import cryptomatte_labels

    f = crypto_files
    a, b = read_depth_image(f["caster"]), read_depth_image(f["plane"])
    out = tmp_path / "o.exr"
    got = {}
    for value in ("ids", "both", "depth", "none", "auto", "1", "0"):
        # the top image: the plane as the caster layer shadows it
        argv = [f["caster"], f["plane"], f"--reshadow:segment={value}", "-o", str(out)]
        assert main(argv) == 0, value
        got[value] = read_depth_image(out).rgba
    # segment=ids reshadows with the objects of the file's Cryptomatte
    _, want = reshadow_pair(a, b, labels_a=cryptomatte_labels(a).labels)
    np.testing.assert_allclose(got["ids"], want.rgba, atol=1e-6)
    # the old bools: 1 is auto, 0 none
    np.testing.assert_array_equal(got["1"], got["auto"])
    np.testing.assert_array_equal(got["0"], got["none"])
    np.testing.assert_array_equal(got["auto"], got["both"])
    assert not np.array_equal(got["ids"], got["none"])


def test_reshadow_bad_segment_is_a_one_line_error(crypto_files, tmp_path, capsys):
    f = crypto_files
    out = tmp_path / "o.exr"
    argv = [f["caster"], f["plane"], "--reshadow:segment=objects", "-o", str(out)]
    assert main(argv) == 1
    line = capsys.readouterr().err.splitlines()[0]
    assert line.startswith("reshadow ERROR: -reshadow : Invalid value 'objects' ")
    assert "modifier 'segment' (expected one of auto, depth, ids, both, none" in line
    assert not out.exists()
    # ids on a file without Cryptomatte: says so, in one line
    plain = tmp_path / "plain.exr"
    img = read_depth_image(f["caster"])
    img.attributes = []
    write_depth_image(img, plain)
    argv = [str(plain), f["plane"], "--reshadow:segment=ids", "-o", str(out)]
    assert main(argv) == 1
    line = capsys.readouterr().err.splitlines()[0]
    assert line.startswith("reshadow ERROR: -reshadow : ")
    assert "plain.exr: no Cryptomatte layers" in line


def test_a_receiver_left_as_it_is_still_takes_the_modifiers_lights(
    scene_files, tmp_path, capsys
):
    # The ball is shaded by no ray (the plane cannot shadow it; an empty
    # caster has nothing): its output still carries the light the command
    # line gave, as a shaded image does
    src = read_depth_image(scene_files["ball"])
    ball = _unlit(scene_files["ball"], tmp_path / "ball.exr")
    plane = _unlit(scene_files["plane"], tmp_path / "plane.exr")
    empty = str(tmp_path / "empty.exr")
    write_depth_image(DepthImage(None, np.full(src.shape, np.inf), src.camera), empty)
    pos = [float(x) for x in np.asarray(src.lights[0].position) + [0.0, 5.0, 0.0]]
    light = json.dumps({"type": "point", "position": pos}).replace(" ", "")
    for caster, said in ((plane, "none cast"), (empty, "no depth")):
        out = tmp_path / "out.exr"
        argv = ["-v", caster, ball, f"--reshadow:light={light}", "-o", str(out)]
        assert main(argv) == 0
        assert said in capsys.readouterr().out
        got = read_depth_image(out)
        assert len(got.lights) == 1 and np.allclose(got.lights[0].position, pos)
        np.testing.assert_array_equal(got.rgba, read_depth_image(ball).rgba)
