"""The reshadow command line: stack, outputs, errors, help, metadata, --diff."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from _helpers import channel_names, oiiotool, read_pixels, run_module

import reshadow.io.atomic
from oiio_plugins._registry import COMMANDS
from oiio_plugins.cli import help_text, main
from reshadow.camera import Camera
from reshadow.io import read_depth_image


def err_of(capsys) -> str:
    return capsys.readouterr().err


# --------------------------------------------------------------------------
# Stack semantics


def test_inputs_reach_the_command_in_command_line_order(pair, tmp_path):
    a, b = pair
    out = tmp_path / "d.exr"
    assert main([a, b, "--sub", "-o", str(out)]) == 0
    rgba = read_pixels(out)
    # A - B: red minus blue
    assert np.allclose(rgba[0, 0, :3], [1, 0, -1])


def test_swap_reverses_the_order(pair, tmp_path):
    a, b = pair
    out = tmp_path / "d.exr"
    assert main([a, b, "--swap", "--sub", "-o", str(out)]) == 0
    assert np.allclose(read_pixels(out)[0, 0, :3], [-1, 0, 1])


def test_dup_and_pop(pair, tmp_path):
    a, b = pair
    dup = tmp_path / "dup.exr"
    assert main([a, "--dup", "--add", "-o", str(dup)]) == 0
    assert np.allclose(read_pixels(dup)[0, 0, :4], [2, 0, 0, 2])
    popped = tmp_path / "pop.exr"
    assert main([a, b, "--pop", "-o", str(popped)]) == 0
    assert np.allclose(read_pixels(popped)[0, 0, :3], [1, 0, 0])


def test_too_few_inputs_is_an_error(pair, tmp_path, capsys):
    a, _ = pair
    out = tmp_path / "c.exr"
    rc = main([a, "--zcomposite", "-o", str(out)])
    err = err_of(capsys)
    assert rc == 1
    assert err.startswith(
        "reshadow ERROR: -zcomposite : needs 2 images on the stack, but there is 1"
    )
    assert "Full command line was:\n> reshadow " in err
    assert not out.exists()


def test_command_before_its_inputs_is_postponed(pair, tmp_path):
    a, b = pair
    early, late = tmp_path / "early.exr", tmp_path / "late.exr"
    assert main(["--sub", a, b, "-o", str(early)]) == 0
    assert main([a, b, "--sub", "-o", str(late)]) == 0
    assert np.array_equal(read_pixels(early), read_pixels(late))


def test_output_on_empty_stack_is_an_error(tmp_path, capsys):
    rc = main(["-o", str(tmp_path / "x.exr")])
    assert rc == 1
    assert err_of(capsys).startswith("reshadow ERROR: -o : needs 1 image")


def test_one_and_two_dashes_are_the_same(pair, tmp_path):
    a, b = pair
    one, two = tmp_path / "one.exr", tmp_path / "two.exr"
    assert main([a, b, "-zcomposite", "-o", str(one)]) == 0
    assert main([a, b, "--zcomposite", "--o", str(two)]) == 0
    assert np.array_equal(read_pixels(one), read_pixels(two))


def test_unknown_command(pair, capsys):
    rc = main([pair[0], "--nosuchcommand"])
    assert rc == 1
    assert err_of(capsys).startswith(
        "reshadow ERROR: -nosuchcommand : unknown command '--nosuchcommand'"
    )


def test_missing_argument(pair, capsys):
    rc = main([pair[0], "--resize"])
    assert rc == 1
    assert err_of(capsys).startswith(
        "reshadow ERROR: -resize : needs 1 argument (GEOM), got 0"
    )


def test_no_error_exit_goes_on(pair, tmp_path, capsys):
    a, b = pair
    out = tmp_path / "c.exr"
    rc = main(["--no-error-exit", a, "--blur", "bad", "-o", str(out)])
    assert rc == 1  # the error still makes the exit status non-zero
    assert err_of(capsys).startswith("reshadow ERROR: -blur : invalid size 'bad'")
    assert out.exists()  # ...but the next command ran, on the stack as it was


# --------------------------------------------------------------------------
# Outputs


def test_output_refuses_to_overwrite_an_input(pair, tmp_path, capsys):
    a, b = pair
    before = Path(a).read_bytes()
    rc = main([a, b, "--zcomposite", "-o", os.path.join(tmp_path, ".", "a.exr")])
    assert rc == 1
    assert err_of(capsys).startswith(
        f"reshadow ERROR: -o : refusing to overwrite the input {a}"
    )
    assert Path(a).read_bytes() == before


def test_output_refuses_to_overwrite_a_depth_input(pair, tmp_path, capsys):
    a, b = pair
    before = Path(b).read_bytes()
    rc = main([f"-i:depth={b}", a, "-o", b])
    assert rc == 1
    assert err_of(capsys).startswith(
        f"reshadow ERROR: -o : refusing to overwrite the input {b}"
    )
    assert Path(b).read_bytes() == before


def test_sigterm_raises_terminated_while_main_runs(pair, tmp_path, monkeypatch):
    import signal

    from oiio_plugins import cli
    from oiio_plugins.cli import EXIT_TERMINATED

    a, b = pair

    def terminated(*args, **kwargs):
        signal.raise_signal(signal.SIGTERM)  # as `kill` sends it, mid-run

    monkeypatch.setattr(cli, "_check_paths", terminated)
    assert main([a, b, "--zcomposite", "-o", str(tmp_path / "c.exr")]) == (
        EXIT_TERMINATED
    )
    assert list(tmp_path.glob("*c*")) == []


def test_output_checks_run_before_any_processing(pair, tmp_path, capsys):
    a, b = pair
    first = tmp_path / "first.exr"
    bad = tmp_path / "missing" / "c.exr"
    rc = main([a, "-o", str(first), b, "--zcomposite", "-o", str(bad)])
    assert rc == 1
    assert "output directory" in err_of(capsys)
    assert not first.exists()  # nothing ran: the check came first


def test_output_directory_that_is_a_file(pair, tmp_path, capsys):
    a, _ = pair
    rc = main([a, "-o", os.path.join(a, "x.exr")])
    assert rc == 1
    assert err_of(capsys).startswith("reshadow ERROR: -o : ")


@pytest.mark.skipif(
    hasattr(os, "geteuid") and os.geteuid() == 0, reason="root writes anywhere"
)
def test_unwritable_output_directory(pair, tmp_path, capsys):
    a, _ = pair
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        rc = main([a, "-o", str(locked / "x.exr")])
        assert rc == 1
        assert "not writable" in err_of(capsys)
    finally:
        locked.chmod(0o700)


def test_failed_write_leaves_nothing_and_keeps_the_old_file(
    pair, tmp_path, capsys, monkeypatch
):
    a, b = pair
    out = tmp_path / "c.exr"
    out.write_bytes(b"old content")

    def boom(src, dst):
        raise OSError(28, "No space left on device", str(dst))

    monkeypatch.setattr(reshadow.io.atomic.os, "replace", boom)
    rc = main([a, b, "--zcomposite", "-o", str(out)])
    assert rc == 1
    assert "No space left on device" in err_of(capsys)
    assert out.read_bytes() == b"old content"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.exr", "b.exr", "c.exr"]


def test_half_output_keeps_depth_float(pair, tmp_path):
    a, b = pair
    for args in (["-d", "half"], []):
        out = tmp_path / f"c{len(args)}.exr"
        extra = [] if args else ["-o:half=1"]
        cmd = [a, b, *args, "--zcomposite", *(extra or ["-o"]), str(out)]
        assert main(cmd) == 0
        spec = oiio.ImageInput.open(str(out)).spec()
        formats = dict(zip(spec.channelnames, spec.channelformats, strict=True))
        assert formats["R"] == oiio.HALF and formats["A"] == oiio.HALF
        assert formats["Z"] == oiio.FLOAT


def test_bad_data_type(pair, tmp_path, capsys):
    rc = main([pair[0], "-d", "float7", "-o", str(tmp_path / "x.exr")])
    assert rc == 1
    assert err_of(capsys).startswith("reshadow ERROR: -d : unknown data type 'float7'")


def test_quantized_png_output_and_back(pair, tmp_path):
    a, b = pair
    png = tmp_path / "c.png"
    assert main([a, b, "--zcomposite", "-o:zbytes=2", str(png)]) == 0
    assert (tmp_path / "c.Z.png").exists()  # the contract's depth sidecar
    back = read_depth_image(png)
    step = (5.0 - 3.0) / (2**16 - 2)
    assert np.allclose(back.z[:, :16], 3.0, atol=step)


def test_dry_run_prints_and_writes_nothing(pair, tmp_path, capsys):
    a, b = pair
    out = tmp_path / "c.exr"
    rc = main(["-n", a, b, "--zcomposite:filter=none", "-o", str(out)])
    assert rc == 0
    assert capsys.readouterr().out == (
        f"reshadow {a} {b} --zcomposite:filter=none -o {out}\n"
    )
    assert not out.exists()


# --------------------------------------------------------------------------
# Bad input files: a clear error naming the file, exit 1, nothing written


def _write_buf(path, names, data, attrs=()):
    spec = oiio.ImageSpec(data.shape[1], data.shape[0], len(names), oiio.FLOAT)
    spec.channelnames = tuple(names)
    for name, value in attrs:
        spec.attribute(name, value)
    buf = oiio.ImageBuf(spec)
    buf.set_pixels(oiio.ROI(), np.ascontiguousarray(data, np.float32))
    assert buf.write(str(path)), buf.geterror()
    return str(path)


def _rgbaz(z):
    data = np.zeros((*np.shape(z), 5), np.float32)
    data[..., 0] = data[..., 3] = 1
    data[..., 4] = z
    return data


def _bad_file(kind, tmp_path, camera):
    path = tmp_path / "bad.exr"
    z = np.full((camera.height, camera.width), 2.0, np.float32)
    if kind == "missing":
        return str(path), "no such file"
    if kind == "no Z":
        return _write_buf(path, "RGBA", _rgbaz(z)[..., :4]), "no depth channel"
    if kind == "negative Z":
        z[0, :3] = -1
        return _write_buf(path, "RGBAZ", _rgbaz(z)), "3 pixel(s) have negative depth"
    if kind == "all-NaN Z":
        return _write_buf(path, "RGBAZ", _rgbaz(z * np.nan)), "NaN at every pixel"
    if kind == "empty":
        path.write_bytes(b"")
        return str(path), "empty file"
    if kind == "truncated":
        rng = np.random.RandomState(5)
        full = _write_buf(path, "RGBAZ", rng.rand(64, 64, 5))
        data = Path(full).read_bytes()
        path.write_bytes(data[: len(data) // 2])
        return str(path), "corrupted"
    if kind == "not an image":
        path.write_text("this is not an image\n" * 20)
        return str(path), "cannot read"
    if kind == "unknown format":
        other = tmp_path / "bad.xyz"
        other.write_bytes(b"\x00\x01\x02" * 100)
        return str(other), "cannot read"
    if kind == "bad lights":
        attrs = [("reshadow:lights", '[{"type": "point", "position": [1, 2')]
        return _write_buf(path, "RGBAZ", _rgbaz(z), attrs), "not valid JSON"
    raise AssertionError(kind)


@pytest.mark.parametrize(
    "kind",
    [
        "missing",
        "no Z",
        "negative Z",
        "all-NaN Z",
        "empty",
        "truncated",
        "not an image",
        "unknown format",
        "bad lights",
    ],
)
def test_bad_input_is_a_clear_error(kind, pair, tmp_path, camera, capsys):
    a, _ = pair
    bad, reason = _bad_file(kind, tmp_path, camera)
    out = tmp_path / "c.exr"
    before = sorted(p.name for p in tmp_path.iterdir())
    rc = main([a, bad, "--zcomposite", "-o", str(out)])
    err = err_of(capsys)
    assert rc == 1
    assert err.startswith("reshadow ERROR: -")
    first = err.splitlines()[0]
    assert bad in first and reason in first, first
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def test_mismatched_views_are_an_error(pair, tmp_path, write_image, camera, capsys):
    a, _ = pair
    other = Camera.look_at(
        (0.0, 2.0, 8.0), (0.0, 0.0, 0.0), fov=45, width=32, height=24
    )
    b = write_image(tmp_path / "wide.exr", np.full((24, 32), 4.0), cam=other)
    out = tmp_path / "c.exr"
    rc = main([a, b, "--zcomposite", "-o", str(out)])
    err = err_of(capsys)
    assert rc == 1
    assert err.startswith(
        f"reshadow ERROR: -zcomposite : {a} and {b} are not the same view"
    )
    assert "horizontal field of view" in err
    assert not out.exists()


def test_maxpixels_refuses_large_images(pair, tmp_path, capsys):
    rc = main(["--maxpixels", "100", pair[0], "-o", str(tmp_path / "x.exr")])
    assert rc == 1
    assert "over the limit of 100" in err_of(capsys)


# --------------------------------------------------------------------------
# Help, version, info


def test_help_lists_every_command_with_its_options(capsys):
    assert main(["--help"]) == 0
    text = capsys.readouterr().out
    assert text == help_text()
    lines = text.splitlines()
    for cmd in COMMANDS.values():
        line = next(
            (
                ln
                for ln in lines
                if ln.strip().startswith((cmd.name + " ", cmd.name + ","))
            ),
            None,
        )
        assert line is not None, f"{cmd.name} missing from --help"
        for option, default in cmd.options.items():
            assert f"{option}={default}" in line, (cmd.name, option)
    for name in ("--zcomposite", "--zover", "--diff", "--frames", "-o", "--pd"):
        assert name in COMMANDS or f"-{name.lstrip('-')}" in text


def test_module_help_runs_as_a_subprocess():
    proc = run_module("--help")
    assert proc.returncode == 0, proc.stderr
    assert "--zcomposite" in proc.stdout and "Depth compositing:" in proc.stdout


@pytest.mark.parametrize(
    "given, want",
    [({}, "1"), ({"OPENBLAS_NUM_THREADS": "3"}, "3"), ({"OMP_NUM_THREADS": "2"}, "")],
)
def test_blas_threads_default_to_one_and_the_users_setting_wins(given, want):
    import sys

    code = (
        "import os; from oiio_plugins.cli import main; main(['--version']); "
        "print('BLAS=' + os.environ.get('OPENBLAS_NUM_THREADS', ''))"
    )
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
    }
    env["PYTHONPATH"] = os.pathsep.join(sys.path)
    proc = subprocess.run(
        [sys.executable, "-c", code],
        env={**env, **given},
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[-1] == f"BLAS={want}"


def test_program_exits_quietly_after_a_composite(tmp_path):
    # Regression: objects frozen for the collector before exit made
    # OpenImageIO's bindings print hundreds of "leaked instance" lines
    from reshadow.camera import Camera
    from reshadow.image import DepthImage
    from reshadow.io import write_depth_image

    cam = Camera.look_at((0, 0, 5), (0, 0, 0), fov=40, width=8, height=6)
    for name, depth in (("a", 2.0), ("b", 3.0)):
        rgba = np.ones((6, 8, 4), np.float32)
        write_depth_image(
            DepthImage(rgba, np.full((6, 8), depth, np.float32), cam),
            tmp_path / f"{name}.exr",
        )
    proc = run_module(
        str(tmp_path / "a.exr"), str(tmp_path / "b.exr"), "--zcomposite",
        "-o", str(tmp_path / "c.exr"),
    )  # fmt: skip
    assert proc.returncode == 0
    assert proc.stderr == ""
    assert (tmp_path / "c.exr").exists()


def _program(code: str, *args: str, tmp_path: Path):
    """Run `code` then the console entry point on `args`, in a fresh process."""
    import sys

    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(sys.path)
    env.pop("PYTHONUNBUFFERED", None)  # block-buffered: the flush is tested
    script = (
        "import sys\n"
        f"{code}\n"
        f"sys.argv = ['reshadow', *{list(args)!r}]\n"
        "from oiio_plugins.cli import console_main\n"
        "console_main()\n"
        "print('not reached')\n"
    )
    return subprocess.run(
        [sys.executable, "-c", script],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_program_runs_exit_handlers_and_flushes_its_output(pair, tmp_path):
    # the program skips the interpreter's teardown: what libraries registered
    # to run at exit still runs, after the command's own output
    a, _ = pair
    code = "import atexit; atexit.register(lambda: print('handler ran'))"
    proc = _program(code, "--info", a, tmp_path=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith(a) and lines[-1] == "handler ran"
    assert "not reached" not in proc.stdout and proc.stderr == ""


def test_program_exit_status_is_the_commands(pair, tmp_path):
    a, _ = pair
    proc = _program("", a, "--nosuchcommand", tmp_path=tmp_path)
    assert proc.returncode == 1
    assert "reshadow ERROR" in proc.stderr and "not reached" not in proc.stdout


def test_program_waits_for_a_thread_still_running(tmp_path):
    # a non-daemon thread started by a library takes the normal exit, which
    # waits for it
    code = (
        "import threading, time\n"
        "def work():\n"
        "    time.sleep(0.3)\n"
        "    open('done.txt', 'w').write('yes')\n"
        "threading.Thread(target=work).start()"
    )
    proc = _program(code, "--version", tmp_path=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("reshadow ")
    assert (tmp_path / "done.txt").read_text() == "yes"


def test_start_up_loads_no_heavy_module():
    # every command pays for what the command line imports before the first
    # file is read: none of these (all were once imported there)
    import sys

    heavy = ("numpy", "OpenImageIO", "dataclasses", "inspect", "json", "pkgutil", "pxr")
    code = (
        "import sys\n"
        "before = set(sys.modules)\n"
        "import oiio_plugins.cli\n"
        "from oiio_plugins._registry import load_commands\n"
        "load_commands()\n"
        f"print(sorted(m for m in {heavy!r} if m in set(sys.modules) - before))\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("reshadow ")


def test_info_and_verbose_info(pair, capsys):
    a, _ = pair
    assert main(["--info", a]) == 0
    out = capsys.readouterr().out
    assert out.startswith(a) and "32 x   24, 5 channel, float openexr" in out
    assert main(["--info", "-v", a]) == 0
    out = capsys.readouterr().out
    assert "channel list: R, G, B, A, Z" in out and "worldToCamera" in out


# --------------------------------------------------------------------------
# Metadata and channels


def test_attrib_types(pair, tmp_path):
    a, _ = pair
    out = tmp_path / "x.exr"
    m = " ".join(str(float(v)) for v in np.eye(4).ravel() * 2)
    rc = main(
        [
            a,
            "--attrib",
            "count",
            "3",
            "--attrib",
            "gain",
            "0.5",
            "--attrib",
            "who",
            "me",
        ]
        + ["--attrib:type=matrix", "worldToCamera", m.replace(" ", ","), "-o", str(out)]
    )
    assert rc == 0
    spec = oiio.ImageBuf(str(out)).spec()
    assert spec.getattribute("count") == 3
    assert spec.getattribute("gain") == 0.5
    assert spec.getattribute("who") == "me"
    assert np.allclose(spec.getattribute("worldToCamera"), np.eye(4).ravel() * 2)


def test_attrib_wrong_count(pair, tmp_path, capsys):
    rc = main(
        [pair[0], "--attrib:type=matrix", "m", "1,2,3", "-o", str(tmp_path / "x.exr")]
    )
    assert rc == 1
    assert "needs 16 values, got 3" in err_of(capsys)


def test_ch_selects_renames_and_fills(pair, tmp_path):
    a, _ = pair
    out = tmp_path / "x.exr"
    assert main([a, "--ch", "R=B,G,B=R,A=0.25,depth=Z", "-o", str(out)]) == 0
    # OpenEXR sorts channels by name: compare by name
    px = dict(zip(channel_names(out), read_pixels(out)[0, 0], strict=True))
    assert px == {"R": 0.0, "G": 0.0, "B": 1.0, "A": 0.25, "depth": 3.0}
    # selection by index drops the others
    sel = tmp_path / "sel.exr"
    assert main([a, "--ch", "0,4", "-o", str(sel)]) == 0
    assert channel_names(sel) == ["R", "Z"]
    # the renamed depth channel is still found as depth
    assert np.allclose(read_depth_image(out).z[0, 0], 3.0)


def test_ch_unknown_channel(pair, tmp_path, capsys):
    rc = main([pair[0], "--ch", "R,Q", "-o", str(tmp_path / "x.exr")])
    assert rc == 1
    assert "has no channel 'Q'" in err_of(capsys)


def test_chnames(pair, tmp_path):
    out = tmp_path / "x.exr"
    assert main([pair[0], "--chnames", "r,,b", "-o", str(out)]) == 0
    assert channel_names(out) == ["r", "G", "b", "A", "Z"]


@pytest.mark.parametrize(
    "op",
    [["--blur", "3x3"], ["--colorconvert", "linear", "sRGB"], ["--add"], ["--over"]],
)
def test_metadata_survives_ops(op, pair, tmp_path):
    a, b = pair
    out = tmp_path / "x.exr"
    inputs = [a, b] if op[0] in ("--add", "--over") else [a]
    assert main([*inputs, *op, "-o", str(out)]) == 0
    src, got = read_depth_image(a), read_depth_image(out)
    assert got.camera is not None
    assert got.camera.view_differences(src.camera) == []
    assert got.lights == src.lights


def test_resize_and_crop_keep_a_valid_camera(pair, tmp_path):
    a, _ = pair
    half, crop = tmp_path / "half.exr", tmp_path / "crop.exr"
    assert main([a, "--resize", "50%", "-o", str(half)]) == 0
    small = read_depth_image(half)
    assert small.shape == (12, 16)
    src = read_depth_image(a).camera
    assert small.camera.view_differences(src.with_size(16, 12)) == []
    assert main([a, "--crop", "8x8+4+2", "-o", str(crop)]) == 0
    cropped = read_depth_image(crop)
    assert cropped.shape == (24, 32)  # the display window stays
    assert np.isinf(cropped.z[0, 0]) and cropped.z[2, 4] == 3.0


def test_flop_mirrors_the_camera(pair, tmp_path):
    a, _ = pair
    out = tmp_path / "x.exr"
    assert main([a, "--flop", "-o", str(out)]) == 0
    src, got = read_depth_image(a), read_depth_image(out)
    assert np.array_equal(got.z, src.z[:, ::-1])
    _, d_src = src.camera.rays()
    _, d_got = got.camera.rays()
    assert np.allclose(d_got, d_src[:, ::-1], atol=1e-6)


def test_flip_twice_is_identity(pair, tmp_path):
    a, _ = pair
    out = tmp_path / "x.exr"
    assert main([a, "--flip", "--flip", "-o", str(out)]) == 0
    src, got = read_depth_image(a), read_depth_image(out)
    assert np.array_equal(got.z, src.z)
    assert np.allclose(got.camera.world_to_ndc, src.camera.world_to_ndc)


# --------------------------------------------------------------------------
# --diff


def test_diff_pass_and_failure(pair, capsys):
    a, b = pair
    assert main([a, a, "--diff"]) == 0
    assert capsys.readouterr().out.endswith("PASS\n")
    assert main([a, b, "--diff"]) == 1
    out = capsys.readouterr().out
    assert "Mean error = " in out and out.endswith("FAILURE\n")


def test_diff_thresholds(pair, capsys):
    a, b = pair
    # every pixel differs: allowed by --failpercent 100, but over the warning
    assert main(["--failpercent", "100", a, b, "--diff"]) == 0
    assert capsys.readouterr().out.endswith("WARNING\n")
    assert main(["--fail", "10", "--warn", "10", a, b, "--diff"]) == 0
    assert capsys.readouterr().out.endswith("PASS\n")
    # --hardfail fails on one pixel even when the percentage allows it
    assert main(["--failpercent", "100", "--hardfail", "0.5", a, b, "--diff"]) == 1
    assert capsys.readouterr().out.endswith("FAILURE\n")


def test_diff_prints_as_oiiotool(pair):
    tool = oiiotool()
    a, b = pair
    ours = run_module(a, b, "--diff")
    theirs = subprocess.run([tool, a, b, "--diff"], capture_output=True, text=True)
    assert ours.returncode == theirs.returncode == 1
    assert ours.stdout == theirs.stdout


def test_integer_first_input_does_not_narrow_computed_depth(pair, tmp_path):
    a, b = pair
    png = tmp_path / "a.png"
    assert main([a, "-o", str(png)]) == 0  # the contract's 16-bit quantized pair
    out = tmp_path / "c.exr"
    assert main([str(png), b, "--zcomposite", "-o", str(out)]) == 0
    spec = oiio.ImageInput.open(str(out)).spec()
    assert spec.format == oiio.FLOAT and not spec.channelformats
    assert np.allclose(read_depth_image(out).z[:, :16], 3.0, atol=1e-4)


def test_input_modifier_zeroisinf(tmp_path, write_image):
    z = np.full((24, 32), 2.0, np.float32)
    z[:, :10] = 0.0  # a renderer that writes no depth as 0
    a = write_image(tmp_path / "a.exr", z)
    b = write_image(tmp_path / "b.exr", np.full((24, 32), 3.0), (0, 0, 1))
    plain, zero = tmp_path / "plain.exr", tmp_path / "zero.exr"
    assert main([a, b, "--zcomposite:filter=none", "-o", str(plain)]) == 0
    assert (
        main(["-i:zeroisinf=1", a, b, "--zcomposite:filter=none", "-o", str(zero)]) == 0
    )
    assert np.allclose(read_pixels(plain)[0, 0, :3], [1, 0, 0])  # 0 is nearest
    assert np.allclose(read_pixels(zero)[0, 0, :3], [0, 0, 1])  # 0 is no depth


def test_verbose_and_quiet(pair, tmp_path, capsys):
    a, b = pair
    out = tmp_path / "c.exr"
    assert main(["-v", a, b, "--zcomposite", "-o", str(out)]) == 0
    said = capsys.readouterr().out
    assert "reshadow: --zcomposite" in said and f"reshadow: -o {out}" in said
    assert main(["-q", "--info", a]) == 0
    assert capsys.readouterr().out == ""


def test_only_the_librarys_warnings_are_said(tmp_path, capsys, monkeypatch):
    # A ResourceWarning (the interpreter's own, hidden by Python) raised while
    # a command runs is not printed; a UserWarning is, on one line
    import warnings

    from oiio_plugins import cli

    def noisy(ctx, path, options):
        warnings.warn("an unclosed file", ResourceWarning, stacklevel=1)
        warnings.warn("x.exr: something to know", UserWarning, stacklevel=1)
        from reshadow.errors import DepthImageError

        raise DepthImageError("x.exr: stop here")

    import numpy as np

    from reshadow.image import DepthImage
    from reshadow.io import write_depth_image

    src = tmp_path / "x.exr"
    write_depth_image(DepthImage(None, np.ones((2, 3), np.float32)), src)
    monkeypatch.setattr(cli, "_read", noisy)
    main([str(src), "-o", str(tmp_path / "o.exr")])
    err = capsys.readouterr().err
    assert "reshadow WARNING: -i : x.exr: something to know" in err
    assert "unclosed file" not in err


@pytest.mark.parametrize("blender", [False, True])
def test_depth_of_an_image_read_in_the_background_is_the_files(tmp_path, blender):
    # start_read's ImageBuf converts to the DepthImage read_depth_image gives
    # (a multi-part render is read as before)
    from oiio_plugins._runtime import Image
    from reshadow.image import DepthImage
    from reshadow.io import write_depth_image

    if blender:
        path = str(Path(__file__).resolve().parents[1] / "data" / "blender")
        path = sorted(Path(path).glob("*.exr"))[0]
    else:
        z = np.linspace(1, 3, 30, dtype=np.float32).reshape(5, 6)
        z[0, 0] = np.inf
        img = DepthImage(np.full((5, 6, 4), 0.25, np.float32), z, None)
        img.channels["id"] = np.arange(30, dtype=np.float32).reshape(5, 6)
        path = tmp_path / "a.exr"
        write_depth_image(img, path)
    want = read_depth_image(path)
    image = Image.from_file(str(path))
    image.start_read()
    got = image.depth()
    np.testing.assert_array_equal(got.z, want.z)
    np.testing.assert_array_equal(got.rgba, want.rgba)
    assert list(got.channels) == list(want.channels)
    for k, v in want.channels.items():
        np.testing.assert_array_equal(got.channels[k], v)
    assert got.attributes == want.attributes


def test_start_depth_reads_in_another_thread_and_raises_in_the_callers(
    tmp_path, monkeypatch
):
    # The DepthImage is the file's, made in a background thread; a bad file's
    # error reaches depth(), in the thread that asks for it
    import threading

    import reshadow.io
    from oiio_plugins._runtime import Image
    from reshadow.errors import ReshadowError
    from reshadow.image import DepthImage
    from reshadow.io import write_depth_image

    z = np.linspace(1, 3, 30, dtype=np.float32).reshape(5, 6)
    path = tmp_path / "a.exr"
    write_depth_image(DepthImage(np.full((5, 6, 4), 0.5, np.float32), z, None), path)
    threads = []
    real = reshadow.io.read_depth_image

    def spy(*args, **kw):
        threads.append(threading.current_thread())
        return real(*args, **kw)

    monkeypatch.setattr(reshadow.io, "read_depth_image", spy)
    image = Image.from_file(str(path))
    image.start_depth()
    got = image.depth()
    assert threads and threads[0] is not threading.current_thread()
    np.testing.assert_array_equal(got.z, real(path).z)
    assert image.depth() is got  # made once

    # The header reads (from_file), the pixels do not
    rng = np.random.default_rng(0)
    big = rng.uniform(1, 3, (200, 300)).astype(np.float32)
    full = tmp_path / "full.exr"
    write_depth_image(DepthImage(None, big, None), full)
    data = full.read_bytes()
    cut = tmp_path / "cut.exr"
    cut.write_bytes(data[: len(data) * 2 // 3])
    bad = Image.from_file(str(cut))
    bad.start_depth()
    with pytest.raises(ReshadowError, match="cut.exr"):
        bad.depth()


def test_segment_reads_its_input_in_the_background_and_names_a_bad_one(
    tmp_path, capsys, monkeypatch
):
    # --segment makes its depth image while its modules load: the labels of
    # the file's own depth image; a truncated file is one line, no output
    from oiio_plugins._runtime import Image
    from reshadow.image import DepthImage
    from reshadow.io import write_depth_image
    from segmentation import segment_depth

    started = []
    real = Image.start_depth

    def spy(self):
        started.append(self.path)
        return real(self)

    monkeypatch.setattr(Image, "start_depth", spy)
    h, w = 120, 160
    z = np.full((h, w), 5.0, np.float32)
    z[30:90, 40:120] = 2.0  # a box in front of a wall: two regions
    src = tmp_path / "a.exr"
    write_depth_image(DepthImage(np.full((h, w, 4), 0.5, np.float32), z, None), src)
    out = tmp_path / "s.exr"
    assert main([str(src), "--segment", "-o", str(out)]) == 0
    assert started == [str(src)]
    labels = read_depth_image(out).channels["segment.id"]
    np.testing.assert_array_equal(labels, segment_depth(z))
    assert len(np.unique(labels)) >= 2
    data = src.read_bytes()
    cut = tmp_path / "cut.exr"
    cut.write_bytes(data[: len(data) * 2 // 3])
    bad = tmp_path / "bad.exr"
    assert main([str(cut), "--segment", "-o", str(bad)]) == 1
    err = capsys.readouterr().err
    line = err.splitlines()[0]
    assert line.startswith("reshadow ERROR: -segment : ") and str(cut) in line
    assert "Traceback" not in err and not bad.exists()
