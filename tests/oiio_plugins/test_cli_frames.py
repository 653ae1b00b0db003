"""Frame sequences: wildcards, ranges, --frames, --parallel-frames, bad frames."""

from __future__ import annotations

import numpy as np
import OpenImageIO as oiio
import pytest
from _helpers import read_pixels, run_module

from oiio_plugins.cli import main
from reshadow.jobs import load_job


def test_command_line_and_job_find_the_same_frames(tmp_path, monkeypatch, capsys):
    # Regression: a job matched any number of digits for '#' (b.7.exr as frame
    # 7, then read b.0007.exr) and the command line at least four, which
    # missed frame -1 (b.-001.exr); both now find the frames whose expanded
    # names exist, through reshadow.frames
    for name in ("b.0003.exr", "b.-001.exr", "b.12345.exr", "b.7.exr", "b.00005.exr"):
        (tmp_path / name).write_bytes(b"x")
    monkeypatch.chdir(tmp_path)
    for padding in (4, 1):
        job = load_job(
            {"layers": [{"name": "b", "file": "b.#.exr"}], "framepadding": padding},
            base_dir=tmp_path,
        )
        from_job = job.frame_list()
        argv = ["-n", "--framepadding", str(padding), "b.#.exr", "-o", "out.#.exr"]
        assert main(argv) == 0
        lines = capsys.readouterr().out.splitlines()
        from_cli = [int(line.split()[1].split(".")[1]) for line in lines]
        assert from_cli == from_job == ([-1, 3, 12345] if padding == 4 else [7, 12345])


@pytest.fixture
def sequence(tmp_path, write_image):
    """a.0001-3.exr (red, a step moving right) and b.0001-3.exr (blue, flat)."""
    for f in (1, 2, 3):
        za = np.full((24, 32), 5.0, np.float32)
        za[:, : 8 * f] = 3.0
        write_image(tmp_path / f"a.{f:04d}.exr", za)
        write_image(tmp_path / f"b.{f:04d}.exr", np.full((24, 32), 4.0), (0, 0, 1))
    return tmp_path


def _pixels(paths):
    return [read_pixels(p) for p in paths]


def test_frames_run_the_command_line_per_frame(sequence):
    d = sequence
    args = [str(d / "a.#.exr"), str(d / "b.#.exr"), "--zcomposite"]
    assert main(["--frames", "1-3", *args, "-o", str(d / "c.#.exr")]) == 0
    for f in (1, 2, 3):
        single = d / f"single.{f}.exr"
        assert (
            main(
                [str(d / f"a.{f:04d}.exr"), str(d / f"b.{f:04d}.exr")]
                + ["--zcomposite", "-o", str(single)]
            )
            == 0
        )
        assert np.array_equal(read_pixels(d / f"c.{f:04d}.exr"), read_pixels(single))
    # frame f has red over the first 8 f columns
    red = [
        int((read_pixels(d / f"c.{f:04d}.exr")[0, :, 0] > 0.5).sum()) for f in (1, 2, 3)
    ]
    assert red == [8, 16, 24]


def test_frames_found_on_disk(sequence):
    d = sequence
    rc = main(
        [
            str(d / "a.#.exr"),
            str(d / "b.#.exr"),
            "--zcomposite",
            "-o",
            str(d / "c.@@.exr"),
        ]
    )
    assert rc == 0
    assert sorted(p.name for p in d.glob("c.*.exr")) == [
        "c.01.exr",
        "c.02.exr",
        "c.03.exr",
    ]


def test_no_matching_files(tmp_path, capsys):
    assert main([str(tmp_path / "x.#.exr"), "-o", str(tmp_path / "y.#.exr")]) == 1
    assert "no files match" in capsys.readouterr().err


def test_parallel_frames_match_serial(sequence):
    d = sequence
    args = ["--frames", "1-3", str(d / "a.#.exr"), str(d / "b.#.exr"), "--zcomposite"]
    assert main([*args, "-o", str(d / "serial.#.exr")]) == 0
    assert main(["--parallel-frames", *args, "-o", str(d / "par.#.exr")]) == 0
    for f in (1, 2, 3):
        s, p = d / f"serial.{f:04d}.exr", d / f"par.{f:04d}.exr"
        assert np.array_equal(read_pixels(s), read_pixels(p))
        hs, hp = oiio.ImageBuf(str(s)).spec(), oiio.ImageBuf(str(p)).spec()
        assert hs.channelnames == hp.channelnames
        assert hs.getattribute("worldToNDC") == hp.getattribute("worldToNDC")


def test_parallel_frames_print_in_frame_order(sequence, capfd):
    d = sequence
    rc = main(["--parallel-frames", "--frames", "1-3", "--info", str(d / "a.#.exr")])
    assert rc == 0
    lines = capfd.readouterr().out.splitlines()
    assert [ln.split()[0] for ln in lines] == [
        str(d / f"a.{f:04d}.exr") for f in (1, 2, 3)
    ]


def test_skip_bad_frames(sequence, capsys):
    d = sequence
    (d / "a.0002.exr").unlink()
    args = [
        str(d / "a.#.exr"),
        str(d / "b.#.exr"),
        "--zcomposite",
        "-o",
        str(d / "c.#.exr"),
    ]
    assert main(["--frames", "1-3", *args]) == 1
    assert not list(d.glob("c.*"))  # checked before anything ran
    assert f"{d / 'a.0002.exr'}: no such file" in capsys.readouterr().err
    assert main(["--frames", "1-3", "--skip-bad-frames", *args]) == 1
    assert sorted(p.name for p in d.glob("c.*")) == ["c.0001.exr", "c.0003.exr"]


def test_progress_bar_goes_to_stderr(sequence, capsys):
    d = sequence
    rc = main(
        ["--progress", "--frames", "1-3", str(d / "a.#.exr"), "-o", str(d / "x.#.exr")]
    )
    assert rc == 0
    captured = capsys.readouterr()
    assert captured.out == "" and "3/3" in captured.err


def test_dry_run_prints_every_frame(sequence, capsys):
    d = sequence
    assert (
        main(["-n", "--frames", "1-2", str(d / "a.#.exr"), "-o", str(d / "x.#.exr")])
        == 0
    )
    out = capsys.readouterr().out.splitlines()
    assert out == [
        f"reshadow {d / 'a.0001.exr'} -o {d / 'x.0001.exr'}",
        f"reshadow {d / 'a.0002.exr'} -o {d / 'x.0002.exr'}",
    ]
    assert not list(d.glob("x.*"))


def test_parallel_frames_from_the_module_entry_point(sequence):
    d = sequence
    proc = run_module(
        "--parallel-frames",
        "a.#.exr",
        "b.#.exr",
        "--zcomposite",
        "-o",
        "p.#.exr",
        cwd=d,
    )
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in d.glob("p.*")) == [
        f"p.{f:04d}.exr" for f in (1, 2, 3)
    ]
