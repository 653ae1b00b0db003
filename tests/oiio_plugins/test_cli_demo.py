"""The README's main job: reshadow --demo on the embedded default example."""

import OpenImageIO as oiio
import pytest

from oiio_plugins.cli import main

pytest.importorskip("embreex")


def test_demo_writes_depth_images_and_the_side_by_side(tmp_path, capsys):
    out = tmp_path / "demo"
    rc = main(["--demo:width=96:height=72:supersample=2", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    for name in ("ball.exr", "plane.exr", "full.exr", "composite.exr", "demo.png"):
        assert (out / name).exists(), name
    png = oiio.ImageBuf(str(out / "demo.png"))
    assert png.spec().width == 3 * 96 + 2 * 4 and png.spec().height == 72
    iou = float(text.split("shadow IoU vs full render:")[1].split()[0])
    assert iou > 0.8
    psnr = text.split("PSNR vs full render: reshadowed")[1].split()
    assert float(psnr[0]) > float(psnr[4])  # reshadowed beats the plain composite


def test_demo_times_the_work_apart_from_loading_the_kernels(tmp_path, monkeypatch):
    # the reported reshadow time is the second call's: the first one loads
    # (on a fresh install compiles) the kernels, as the untimed layer renders
    # do for the renderer; both are reported
    import reshadow.shadows.engine as engine
    import reshadow.testing.demo as demo

    calls = []
    real = engine.reshadow_pair

    def counted(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(engine, "reshadow_pair", counted)
    res = demo.run_demo(tmp_path / "d", width=48, height=36, supersample=1)
    assert len(calls) == 2
    assert res.seconds_first_call > 0 and res.seconds_reshadow > 0
    assert f"first reshadow in this run {res.seconds_first_call:.2f} s" in (
        demo.format_result(res)
    )
