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


def test_blender_layers_reshadowed_with_the_stage_camera_and_lights(tmp_path):
    import OpenImageIO as oiio

    ball, ground = DATA / "ball_point.ball.exr", DATA / "ball_point.ground.exr"
    out, plain = tmp_path / "out.exr", tmp_path / "plain.exr"
    stage = str(DATA / "ball_point.usda")
    args = [str(ball), str(ground)]
    assert (
        main(["--scene", stage, *args, "--reshadow", "--zcomposite", "-o", str(out)])
        == 0
    )
    assert main([*args, "--zcomposite", "-o", str(plain)]) == 0
    got, base = read_depth_image(out), read_depth_image(plain)
    full = oiio.ImageBuf(str(DATA / "ball_point.full.exr")).get_pixels(oiio.FLOAT)
    # The ball's shadow lands on the ground: the composite moves towards
    # Blender's own render of both together
    darker = got.rgba[..., :3].sum(-1) < base.rgba[..., :3].sum(-1) - 1e-4
    assert darker.sum() > 50
    assert _psnr(got.rgba, full) > _psnr(base.rgba, full) + 3.0
    assert got.camera is not None and got.lights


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
