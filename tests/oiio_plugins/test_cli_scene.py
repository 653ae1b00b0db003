"""--scene: the shot's camera and lights from a USD stage, on Blender's files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from oiio_plugins.cli import main
from reshadow.io import read_depth_image

pytest.importorskip("pxr")
pytest.importorskip("embreex")

DATA = Path(__file__).resolve().parents[1] / "data" / "blender"


def _psnr(x, y):
    return 10 * np.log10(1.0 / np.mean((x[..., :3] - y[..., :3]) ** 2))


@pytest.mark.parametrize("shot", ["ball_point", "ball_two", "ball_area"])
def test_blender_layers_reshadowed_with_the_stage_camera_and_lights(tmp_path, shot):
    from reshadow.io import read_shot
    from reshadow.testing.metrics import darkened, half_weakest_share, shadow_iou

    ball, ground = DATA / f"{shot}.ball.exr", DATA / f"{shot}.ground.exr"
    out, plain = tmp_path / "out.exr", tmp_path / "plain.exr"
    stage = str(DATA / f"{shot}.usda")
    args = [str(ball), str(ground)]
    assert (
        main(["--scene", stage, *args, "--reshadow", "--zcomposite", "-o", str(out)])
        == 0
    )
    assert main([*args, "--zcomposite", "-o", str(plain)]) == 0
    got, base = read_depth_image(out), read_depth_image(plain)
    full = read_depth_image(DATA / f"{shot}.full.exr").rgba
    assert got.camera is not None and got.lights
    # The ball's shadow lands on the ground where Blender's does, and the
    # composite moves towards Blender's own render of both together: each
    # light group loses its own blocked light
    lights = read_shot(stage, width=64, height=48).lights
    tau = half_weakest_share([read_depth_image(ball), read_depth_image(ground)], lights)
    truth = darkened(full, base.rgba, tau)
    assert truth.sum() > 50
    # 64x48 at 16 samples: the shadows' outlines are a few noisy pixels wide
    assert shadow_iou(darkened(got.rgba, base.rgba, tau), truth) > 0.85
    assert _psnr(got.rgba, full) > _psnr(base.rgba, full) + 3.0


def test_reshadow_without_a_camera_or_scene_is_a_one_line_error(tmp_path, capsys):
    ball, ground = DATA / "ball_point.ball.exr", DATA / "ball_point.ground.exr"
    rc = main([str(ball), str(ground), "--reshadow", "-o", str(tmp_path / "x.exr")])
    err = capsys.readouterr().err
    assert rc == 1 and "worldToCamera" in err.splitlines()[0]


def test_a_stage_without_a_camera_is_a_one_line_error(tmp_path, capsys):
    stage = tmp_path / "empty.usda"
    stage.write_text('#usda 1.0\n(\n    upAxis = "Z"\n)\n\ndef Xform "root"\n{\n}\n')
    ball, ground = DATA / "ball_point.ball.exr", DATA / "ball_point.ground.exr"
    argv = ["--scene", str(stage), str(ball), str(ground), "--reshadow",
            "-o", str(tmp_path / "x.exr")]  # fmt: skip
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "empty.usda" in err.splitlines()[0] and "Traceback" not in err
    assert not (tmp_path / "x.exr").exists()


def _animated_stage(tmp_path, samples: str) -> str:
    """ball_point's stage with the key light's position sampled in time."""
    text = (DATA / "ball_point.usda").read_text()
    fixed = "double3 xformOp:translate = (2.5, -1.5, 5)"
    assert text.count(fixed) == 1
    path = tmp_path / "anim.usda"
    path.write_text(
        text.replace(fixed, f"double3 xformOp:translate.timeSamples = {samples}")
    )
    return str(path)


def _key_light(image):
    (light,) = image.lights
    return np.asarray(light.position)


def test_the_stage_is_read_at_the_files_frame(tmp_path):
    from oiio_plugins._runtime import Image

    # Blender's files say Frame "001": the light of frame 1, not of the
    # stage's earliest sample (frame 0)
    stage = _animated_stage(tmp_path, "{0: (-9, -9, 9), 1: (2.5, -1.5, 5)}")
    img = Image.from_file(str(DATA / "ball_point.ball.exr"), scene=(stage, None, None))
    np.testing.assert_allclose(_key_light(img.depth()), [2.5, -1.5, 5], atol=1e-6)
    img = Image.from_file(str(DATA / "ball_point.ball.exr"), scene=(stage, None, 0))
    np.testing.assert_allclose(_key_light(img.depth()), [-9, -9, 9], atol=1e-6)


def test_each_frame_of_a_sequence_takes_its_time_samples(tmp_path):
    import shutil

    stage = _animated_stage(tmp_path, "{1: (2.5, -1.5, 5), 2: (-2.5, -1.5, 5)}")
    for f in (1, 2):
        for layer in ("ball", "ground"):
            shutil.copy(
                DATA / f"ball_point.{layer}.exr", tmp_path / f"{layer}.{f:04d}.exr"
            )
    argv = ["--frames", "1-2", "--scene", stage, str(tmp_path / "ball.#.exr"),
            str(tmp_path / "ground.#.exr"), "--reshadow", "--zcomposite",
            "-o", str(tmp_path / "out.#.exr")]  # fmt: skip
    assert main(argv) == 0
    one, two = (read_depth_image(tmp_path / f"out.{f:04d}.exr").rgba for f in (1, 2))
    # The light moves from the right of the ball to its left: so does the shadow
    cols = np.arange(one.shape[1])

    def shadow_col(rgba, plain):
        dark = plain[..., :3].sum(-1) - rgba[..., :3].sum(-1) > 1e-3
        return cols[dark.any(0)].mean()

    assert main([str(DATA / "ball_point.ball.exr"), str(DATA / "ball_point.ground.exr"),
                 "--zcomposite", "-o", str(tmp_path / "plain.exr")]) == 0  # fmt: skip
    plain = read_depth_image(tmp_path / "plain.exr").rgba
    assert shadow_col(one, plain) < shadow_col(two, plain) - 5


def test_two_cameras_need_scene_camera(tmp_path, capsys):
    from pxr import Sdf, Usd, UsdGeom

    stage = Usd.Stage.Open(str(DATA / "ball_point.usda"))
    path = tmp_path / "two.usda"
    stage.GetRootLayer().Export(str(path))
    stage = Usd.Stage.Open(str(path))
    src = stage.GetPrimAtPath("/root/Camera/Camera")
    other = UsdGeom.Camera.Define(stage, Sdf.Path("/root/Other"))
    other.CreateFocalLengthAttr(src.GetAttribute("focalLength").Get() * 2)
    stage.GetRootLayer().Save()

    ball, ground = DATA / "ball_point.ball.exr", DATA / "ball_point.ground.exr"
    out = tmp_path / "x.exr"
    tail = [str(ball), str(ground), "--reshadow", "--zcomposite", "-o", str(out)]
    assert main(["--scene", str(path), *tail]) == 1
    first = capsys.readouterr().err.splitlines()[0]  # then oiiotool's echo
    assert "two.usda" in first and "2 cameras" in first and "/root/Other" in first
    assert not out.exists()
    assert main(["--scene:camera=/root/Camera/Camera", str(path), *tail]) == 0
    assert read_depth_image(out).camera is not None


def test_a_background_read_with_a_stage_reads_the_stage_before_the_thread():
    # Regression: USD's libraries loaded in the reading thread (a dlopen,
    # holding the loader's lock, waiting for the GIL) while the main thread
    # held the GIL in an OpenImageIO call waiting for that lock: the two
    # waited for each other for ever. The stage (whose first read loads
    # USD and its plug-ins) is read in the caller's thread before the
    # reading thread starts, and the reading thread reads none. In a fresh
    # process, so that USD is not loaded yet
    import subprocess
    import sys

    code = (
        "import sys, threading\n"
        "import oiio_plugins._runtime as rt\n"
        "seen, started = [], []\n"
        "real, thread = rt._shot, rt._InThread\n"
        "def shot(*a):\n"
        "    seen.append(threading.current_thread() is threading.main_thread())\n"
        "    return real(*a)\n"
        "class Held(thread):\n"
        "    def __init__(self, fn, name):\n"
        "        started.append(('pxr.Usd' in sys.modules, len(seen)))\n"
        "        super().__init__(fn, name)\n"
        "rt._shot, rt._InThread = shot, Held\n"
        f"img = rt.Image(path={str(DATA / 'ball_point.ball.exr')!r}, "
        f"scene=({str(DATA / 'ball_point.usda')!r}, None, None))\n"
        "assert 'pxr.Usd' not in sys.modules\n"
        "img.start_depth()\n"
        "assert started == [(True, 1)], started\n"
        "depth = img.depth()\n"
        "assert all(seen) and depth.camera is not None and depth.lights\n"
        "assert len(rt._SHOTS) == 1, 'the stage read twice'\n"
        "assert img.depth() is depth\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr


def test_a_background_reads_imagebuf_has_the_stages_camera(monkeypatch):
    # Regression: the ImageBuf of an image whose DepthImage was read in the
    # background was read again from the file, without the stage's camera
    # and lights, and disagreed with its depth()
    import oiio_plugins._runtime as rt
    import reshadow.io as rio

    img = rt.Image(path=str(DATA / "ball_point.ball.exr"),
                   scene=(str(DATA / "ball_point.usda"), None, None))  # fmt: skip
    img.start_depth()
    reads = []
    real = rio.read_depth_image
    monkeypatch.setattr(rio, "read_depth_image",
                        lambda *a, **k: reads.append(1) or real(*a, **k))  # fmt: skip
    spec = img.buf.spec()
    assert spec.getattribute("worldToCamera") is not None
    assert spec.getattribute("reshadow:lights")
    assert not reads and img.depth().camera is not None
