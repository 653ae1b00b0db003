"""Hostile outputs, interrupts and messages: one regression test per case.

Outputs never replace an input, an input's PNG depth sidecar or each other;
a frame range needs a wildcard in every output; a PNG pair is never colour
of one write with depth of another and never half in place; Ctrl-C and
SIGTERM stop a run with one line, exit 130 / 143 and leave no temporary;
bad job keys, Q files, schedulers, formats and modifiers are one line that
names the file or option and the reason.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from oiio_plugins.cli import EXIT_INTERRUPTED, EXIT_TERMINATED, main
from reshadow.image import DepthImage
from reshadow.io import read_depth_image, write_depth_image
from reshadow.io.write import PAIR_ATTRIBUTE

REPO = Path(__file__).resolve().parents[2]


def _image(value=2.0, colour=1.0, shape=(6, 8)) -> DepthImage:
    rgba = np.full((*shape, 4), colour, np.float32)
    rgba[..., 3] = 1.0
    return DepthImage(rgba, np.full(shape, value, np.float32))


def _snapshot(folder: Path) -> dict[str, bytes]:
    """Every file of `folder` (hidden ones too) and its bytes."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _fails(capsys, argv, cmd, *needles) -> str:
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 1, err
    assert err.startswith(f"reshadow ERROR: {cmd} : "), err
    assert "Traceback" not in err
    first = err.splitlines()[0]
    for n in needles:
        assert n in first, err
    return first


@pytest.fixture
def files(tmp_path):
    """A.exr, B.exr and the PNG pair a.png + a.Z.png, in tmp_path."""
    for name, z in (("A.exr", 2.0), ("B.exr", 3.0), ("a.png", 2.0)):
        write_depth_image(_image(z), tmp_path / name)
    assert (tmp_path / "a.Z.png").exists()
    return tmp_path


# --------------------------------------------------------------------------
# Outputs that would replace an input or each other


def test_output_over_an_inputs_depth_sidecar_is_refused(files, capsys):
    before = _snapshot(files)
    _fails(
        capsys,
        [str(files / "a.png"), "-o", str(files / "a.Z.png")],
        "-o",
        "refusing to overwrite the input",
        "a.Z.png",
    )
    assert _snapshot(files) == before


def test_png_output_whose_sidecar_is_an_input_is_refused(files, capsys):
    # b.png's sidecar is b.Z.png: the input here
    write_depth_image(_image(), files / "b.Z.exr")
    os.replace(files / "b.Z.exr", files / "b.Z.png")
    before = _snapshot(files)
    _fails(
        capsys,
        [str(files / "b.Z.png"), "-o", str(files / "b.png")],
        "-o",
        "refusing to overwrite the input",
    )
    assert _snapshot(files) == before


def test_two_outputs_of_one_run_to_the_same_file_are_refused(files, capsys):
    before = _snapshot(files)
    out = str(files / "o.exr")
    argv = [str(files / "A.exr"), str(files / "B.exr"), "--zcomposite"]
    _fails(capsys, [*argv, "-o", out, "-o", out], "-o", "written twice", "o.exr")
    assert _snapshot(files) == before


def test_png_output_whose_sidecar_is_another_output_is_refused(files, capsys):
    before = _snapshot(files)
    argv = [str(files / "A.exr"), str(files / "B.exr"), "--zcomposite"]
    argv += ["-o", str(files / "o.png"), "-o", str(files / "o.Z.png")]
    _fails(capsys, argv, "-o", "written twice", "o.Z.png")
    assert _snapshot(files) == before


def test_frame_range_output_without_a_wildcard_is_refused(files, capsys):
    for f in range(1, 5):
        for n in "AB":
            write_depth_image(_image(), files / f"{n}.{f:04d}.exr")
    before = _snapshot(files)
    argv = ["--frames", "1-4", str(files / "A.#.exr"), str(files / "B.#.exr")]
    argv += ["--zcomposite", "-o", str(files / "c.exr")]
    _fails(capsys, argv, "-o", "c.exr", "wildcard")
    assert _snapshot(files) == before


JOB_OVER_A_LAYER = """
output = "{output}"
[[layers]]
file = "w/A.exr"
[[layers]]
file = "w/B.exr"
"""


@pytest.mark.parametrize("output", ["w/B.exr", "w/../w/B.exr", "./w//B.exr"])
def test_job_whose_output_is_one_of_its_layers_is_refused(files, capsys, output):
    w = files / "w"
    w.mkdir()
    for name in ("A.exr", "B.exr"):
        (w / name).write_bytes((files / name).read_bytes())
    job = files / "j.toml"
    job.write_text(JOB_OVER_A_LAYER.format(output=output))
    before = _snapshot(w)
    first = _fails(capsys, ["--job", str(job)], "-job", "refusing to overwrite")
    assert "B.exr" in first
    assert _snapshot(w) == before


def test_job_then_output_over_a_job_layer_is_refused(files, capsys):
    job = files / "j.toml"
    job.write_text('[[layers]]\nfile = "A.exr"\n[[layers]]\nfile = "B.exr"\n')
    before = _snapshot(files)
    _fails(
        capsys,
        ["--job", str(job), "-o", str(files / "A.exr")],
        "-o",
        "refusing to overwrite the input",
    )
    assert _snapshot(files) == before


def test_job_library_refuses_an_output_over_a_layer(files):
    from reshadow.jobs import JobError, run_job

    (files / "w").mkdir()
    for name in ("A.exr", "B.exr"):
        (files / "w" / name).write_bytes((files / name).read_bytes())
    job = files / "j.toml"
    job.write_text(JOB_OVER_A_LAYER.format(output="w/../w/B.exr"))
    before = _snapshot(files / "w")
    with pytest.raises(JobError, match="refusing to overwrite the input"):
        run_job(str(job))
    assert _snapshot(files / "w") == before


# --------------------------------------------------------------------------
# PNG pairs


def test_png_pair_files_carry_one_write_id(tmp_path):
    write_depth_image(_image(), tmp_path / "x.png")
    ids = {
        oiio.ImageBuf(str(tmp_path / n)).spec().getattribute(PAIR_ATTRIBUTE)
        for n in ("x.png", "x.Z.png")
    }
    assert len(ids) == 1 and None not in ids
    again = tmp_path / "y.png"
    write_depth_image(_image(), again)
    assert oiio.ImageBuf(str(again)).spec().getattribute(PAIR_ATTRIBUTE) not in ids


def test_colour_and_depth_of_two_writes_are_not_read_as_one(tmp_path):
    import shutil

    from reshadow.errors import DepthImageError

    write_depth_image(_image(), tmp_path / "x.png")
    write_depth_image(_image(), tmp_path / "y.png")
    shutil.copy(tmp_path / "y.Z.png", tmp_path / "x.Z.png")  # a mixed pair
    with pytest.raises(
        DepthImageError, match=r"x.png and .*x.Z.png are from different"
    ):
        read_depth_image(tmp_path / "x.png")
    assert read_depth_image(tmp_path / "y.png").z.shape  # a pair of one write


def _pair_of(path: Path) -> tuple[int, float, set]:
    """(writer of the colour, depth, pair ids) of the PNG pair at `path`."""
    got = read_depth_image(path)
    ids = {
        oiio.ImageBuf(str(p)).spec().getattribute(PAIR_ATTRIBUTE)
        for p in (path, path.with_name(f"{path.stem}.Z.png"))
    }
    return round(float(got.rgba[0, 0, 0]) * 4), float(got.z[0, 0]), ids


def test_concurrent_png_pair_writes_never_mix_colour_and_depth(tmp_path):
    path = tmp_path / "x.png"
    # writer k: colour k / 4, depth k + 1 (both exact in 16-bit PNGs)
    images = {k: _image(float(k + 1), k / 4, shape=(128, 128)) for k in (1, 2)}
    rounds = 12
    start = threading.Barrier(len(images))
    done = threading.Barrier(len(images) + 1)
    errors = []

    def write(img):
        try:
            for _ in range(rounds):
                start.wait()
                write_depth_image(img, path, zmin=0.0, zmax=4.0)
                done.wait()
                done.wait()  # while the pair is read
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)
            start.abort()
            done.abort()

    threads = [threading.Thread(target=write, args=(img,)) for img in images.values()]
    for t in threads:
        t.start()
    pairs = []
    try:
        for _ in range(rounds):
            done.wait()
            pairs.append(_pair_of(path))
            done.wait()
    finally:
        for t in threads:
            t.join()
    assert not errors, errors
    for writer, depth, ids in pairs:
        assert writer in images and depth == pytest.approx(writer + 1, rel=1e-3)
        assert len(ids) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.Z.png", "x.png"]


def test_png_pair_interrupted_mid_write_leaves_neither_file(tmp_path, monkeypatch):
    from reshadow.io import write as write_module

    real = write_module._write_buf
    calls = []

    def interrupted(buf, tmp, path, fileformat=""):
        calls.append(path)
        real(buf, tmp, path, fileformat)
        if len(calls) == 2:  # the colour, after the depth is complete
            raise KeyboardInterrupt

    monkeypatch.setattr(write_module, "_write_buf", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_depth_image(_image(), tmp_path / "x.png")
    assert list(tmp_path.iterdir()) == []  # no orphan depth, no temporary


# --------------------------------------------------------------------------
# Ctrl-C and SIGTERM: one line, 130 / 143, no temporary, inputs unchanged


def _child_env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _default_signals() -> None:
    """The child's SIGINT and SIGTERM at their defaults: a runner that
    starts the tests in the background (a shell's ``&``) leaves SIGINT
    ignored, and a process that starts with it ignored keeps it so."""
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_DFL)


def _stop(proc, sig, *, timeout=120) -> tuple[int, str]:
    proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise
    return proc.returncode, err


_SIGNALS = [(signal.SIGINT, EXIT_INTERRUPTED), (signal.SIGTERM, EXIT_TERMINATED)]


@pytest.fixture(scope="module")
def slow_inputs(tmp_path_factory):
    """ball_over_plane's two layers at 640x360: a --reshadow of a few seconds."""
    render = pytest.importorskip("reshadow.testing.render")
    pytest.importorskip("embreex")
    d = tmp_path_factory.mktemp("slow")
    scene = REPO / "examples" / "scenes" / "ball_over_plane.toml"
    for name in ("ball", "plane"):
        img = render.render(scene, layers=[name], width=640, height=360, supersample=1)
        write_depth_image(img, d / f"{name}.exr")
    return d


@pytest.mark.parametrize(("sig", "rc"), _SIGNALS, ids=["SIGINT", "SIGTERM"])
def test_signal_during_reshadow_is_one_line_and_leaves_nothing(
    slow_inputs, tmp_path, sig, rc
):
    before = _snapshot(slow_inputs)
    out = tmp_path / "out"
    out.mkdir()
    argv = ["-v", str(slow_inputs / "ball.exr"), str(slow_inputs / "plane.exr")]
    # 16 receiver points a pixel: seconds of work, however fast the machine
    argv += ["--reshadow:supersample=4", "-o", str(out / "rs.exr")]
    proc = subprocess.Popen(
        [sys.executable, "-m", "oiio_plugins", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_child_env(),
        preexec_fn=_default_signals,
    )
    # -v prints each command as it starts: the signal lands in --reshadow
    for line in proc.stdout:
        if "-reshadow" in line:
            break
    got, err = _stop(proc, sig)
    assert got == rc, err
    assert err.splitlines() == [
        "reshadow: " + ("interrupted" if rc == 130 else "terminated")
    ], err
    assert list(out.iterdir()) == []
    assert _snapshot(slow_inputs) == before


#: A child whose renames into place wait: its temporary sits there until the
#: test's signal arrives (a write stopped between writing and renaming).
_SLOW_COMMIT = """
import sys, time
import reshadow.io.atomic as atomic
real = atomic.commit
def slow(tmp, path):
    print("written", flush=True)
    time.sleep(60)
    real(tmp, path)
atomic.commit = slow
from oiio_plugins.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize(("sig", "rc"), _SIGNALS, ids=["SIGINT", "SIGTERM"])
def test_signal_mid_write_removes_the_temporary(files, tmp_path, sig, rc):
    out = tmp_path / "out"
    out.mkdir()
    before = _snapshot(files)
    argv = [str(files / "A.exr"), str(files / "B.exr"), "--zcomposite"]
    proc = subprocess.Popen(
        [sys.executable, "-c", _SLOW_COMMIT, *argv, "-o", str(out / "c.exr")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_child_env(),
        preexec_fn=_default_signals,
    )
    assert proc.stdout.readline() == "written\n"
    assert [p.name.startswith(".c.") for p in out.iterdir()] == [True]
    got, err = _stop(proc, sig)
    assert got == rc, err
    assert len(err.splitlines()) == 1 and err.startswith("reshadow: "), err
    assert list(out.iterdir()) == []
    assert _snapshot(files) == before


def test_sigterm_handler_is_put_back_after_main(files, tmp_path):
    before = signal.getsignal(signal.SIGTERM)
    assert main([str(files / "A.exr"), "-o", str(tmp_path / "o.exr")]) == 0
    assert signal.getsignal(signal.SIGTERM) is before


# --------------------------------------------------------------------------
# One line, not a traceback


@pytest.mark.parametrize(
    ("text", "needles"),
    [
        ('output = "o.exr"\nlights = 5\n', ("lights", "list of tables", "5")),
        ('output = "o.exr"\n[fog]\ncolor = "blue"\n', ("[fog] color", "'blue'")),
        ('output = "o.exr"\n[dof]\nfocal_length = "x"\nfstop = 2\nfocus = 3\n',
         ("[dof] focal_length", "a number")),
        ('output = 3\n', ("output", "a string")),
        ('output = "o.exr"\n[composite]\nfilter = 1\n', ("[composite] filter",)),
        ('output = "o.exr"\n[shadows]\nsamples = "many"\n', ("[shadows]", "samples")),
    ],
    ids=["lights", "fog-color", "dof-number", "output", "composite", "shadows"],
)  # fmt: skip
def test_job_key_of_the_wrong_type_names_file_and_key(files, capsys, text, needles):
    job = files / "j.toml"
    job.write_text(text + '[[layers]]\nfile = "A.exr"\n')
    before = _snapshot(files)
    _fails(capsys, ["--job", str(job)], "-job", "j.toml", *needles)
    assert _snapshot(files) == before


def test_job_that_writes_nothing_is_an_error(files, capsys):
    job = files / "j.toml"
    job.write_text('[[layers]]\nfile = "A.exr"\n[[layers]]\nfile = "B.exr"\n')
    before = _snapshot(files)
    _fails(capsys, ["--job", str(job)], "-job", "j.toml", "writes nothing")
    assert _snapshot(files) == before
    # with -o after it, the one-frame job's composite is written
    assert main(["--job", str(job), "-o", str(files / "c.exr")]) == 0
    assert (files / "c.exr").exists()


@pytest.mark.parametrize(
    ("name", "text"),
    [
        ("q.yml", "%YAML:1.0\nQ: [1, 2\n"),
        ("q.xml", '<?xml version="1.0"?><opencv_storage><Q>1 2</Q>'),
        ("q.json", ""),
        ("q.yml", "%YAML:1.0\nQ: !!opencv-matrix\n  rows: 4\n  cols: 4\n"
                  "  dt: d\n  data: [1, 2]\n"),
        ("q.yml", '%YAML:1.0\nQ: "text"\n'),
        ("q.npy", "not an array"),
        ("q.txt", "this is not a matrix\n"),
    ],
    ids=["yaml-syntax", "xml", "empty-json", "short-matrix", "not-a-matrix", "npy",
         "text"],
)  # fmt: skip
def test_malformed_q_file_is_one_line(tmp_path, capsys, name, text):
    cv2 = pytest.importorskip("cv2")
    for k in (0, 1):
        cv2.imwrite(str(tmp_path / f"im{k}.png"), np.full((16, 24, 3), 99, np.uint8))
    q = tmp_path / name
    q.write_text(text)
    argv = [str(tmp_path / "im0.png"), str(tmp_path / "im1.png")]
    argv += [f"--stereo:q={q}", "-o", str(tmp_path / "s.exr")]
    _fails(capsys, argv, "-stereo", name)
    assert not (tmp_path / "s.exr").exists()


@pytest.mark.parametrize(
    ("address", "needle"),
    [("bogus://x", "unknown address scheme 'bogus'"),
     ("missing.json", "no such scheduler file")],
    ids=["bogus-scheme", "missing-file"],
)  # fmt: skip
def test_bad_scheduler_fails_fast_with_one_line(files, address, needle):
    pytest.importorskip("distributed")
    for f in (1, 2):
        write_depth_image(_image(), files / f"A.{f:04d}.exr")
    argv = ["--scheduler", address, "--frames", "1-2", str(files / "A.#.exr")]
    argv += ["-o", str(files / "q.#.exr")]
    # in a child: a hang would otherwise be the test run's
    done = subprocess.run(
        [sys.executable, "-m", "oiio_plugins", *argv],
        capture_output=True,
        text=True,
        env=_child_env(),
        cwd=files,
        timeout=120,
    )
    assert done.returncode == 1, done.stderr
    assert done.stderr.startswith("reshadow ERROR: -scheduler : "), done.stderr
    assert needle in done.stderr.splitlines()[0]
    assert "Traceback" not in done.stderr
    assert not list(files.glob("q.*.exr"))


def test_unknown_output_format_says_why(files, capsys):
    _fails(
        capsys,
        [str(files / "A.exr"), "-o", str(files / "out.xyz")],
        "-o",
        "out.xyz",
        "'.xyz'",
        "no writer",
    )
    assert not list(files.glob("*out*"))


def test_known_modifier_without_a_value_is_a_warning_naming_it(files, capsys):
    out = files / "o.exr"
    assert main([str(files / "A.exr"), "-o:half", str(out)]) == 0
    err = capsys.readouterr().err
    assert err.startswith("reshadow WARNING: -o : modifier 'half' has no value"), err
    assert "half=VALUE" in err
    # ignored: read as its default (float, not half)
    assert oiio.ImageBuf(str(out)).spec().format == oiio.FLOAT


def test_unknown_modifier_without_a_value_is_a_warning(files, capsys):
    assert main([str(files / "A.exr"), "-o:halff", str(files / "o.exr")]) == 0
    err = capsys.readouterr().err
    assert err.startswith("reshadow WARNING: -o : unknown modifier 'halff'"), err


def test_run_wide_flag_modifier_without_a_value_is_a_warning(files, capsys):
    out = files / "o.exr"
    argv = ["--scene:camera", "shot.usda", str(files / "A.exr"), "-o", str(out)]
    main(argv)
    err = capsys.readouterr().err
    assert err.startswith("reshadow WARNING: -scene : modifier 'camera' has no "), err
