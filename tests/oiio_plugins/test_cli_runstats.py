"""--runstats: each command's time and runs, the start-up, the memory."""

from __future__ import annotations

import re
import shutil

import pytest
from _helpers import run_module

from oiio_plugins.cli import RunStats, help_text, main

#: A command's line: label, seconds, (runs), optional memory after it
_LINE = re.compile(r"^ {6}(.+?)\s+(\d+\.\d+) s  \((\d+)\)(?:  (\d+\.\d+) MB)?$")


def _summary(text: str, name: str) -> float:
    """The number of a summary line (``  Time:  0.123 s``)."""
    found = re.search(rf"^  {name}:\s+(\d+\.\d+) (s|MB)", text, re.M)
    assert found, (name, text)
    return float(found.group(1))


def _commands(text: str) -> list[tuple[str, float, int]]:
    rows = [_LINE.match(line) for line in text.splitlines()]
    return [(m.group(1), float(m.group(2)), int(m.group(3))) for m in rows if m]


def test_each_command_of_the_chain_has_its_line_in_order(pair, tmp_path, capsys):
    a, b = pair
    out = str(tmp_path / "c.exr")
    assert main(["-i", a, b, "--zcomposite", "-o", out, "--runstats"]) == 0
    text = capsys.readouterr().out
    rows = _commands(text)
    assert [r[0] for r in rows] == [
        f"-i {a}",
        f"-i {b}",
        "--zcomposite",
        f"-o {out}",
    ]
    assert [r[2] for r in rows] == [1, 1, 1, 1]
    total = _summary(text, "Time")
    startup = _summary(text, "Start-up")
    assert all(r[1] >= 0 for r in rows) and startup >= 0
    # printed to 3 decimals: each rounded by at most half a millisecond
    assert startup + sum(r[1] for r in rows) <= total + 0.0005 * (len(rows) + 2)
    assert _summary(text, "Peak memory") > 0
    assert text.startswith("reshadow runtime statistics:\n")


def test_the_stats_object_has_the_same_numbers(pair, tmp_path, capsys):
    a, b = pair
    stats = RunStats()
    argv = [a, b, "--zcomposite", "-o", str(tmp_path / "c.exr")]
    assert main(argv, stats=stats) == 0
    assert capsys.readouterr().out == ""  # filled without the flag, not printed
    labels = [c.label for c in stats.commands]
    assert labels == [f"-i {a}", f"-i {b}", "--zcomposite", f"-o {tmp_path}/c.exr"]
    assert all(c.seconds >= 0 and c.count == 1 for c in stats.commands)
    assert 0 <= stats.startup
    assert stats.startup + sum(c.seconds for c in stats.commands) <= stats.total
    assert stats.peak_rss is None or stats.peak_rss > 0
    assert stats.report() == stats.report()  # the run is over: fixed numbers


def test_peak_memory_is_positive_where_it_is_known():
    stats = RunStats()
    stats.finish()
    pytest.importorskip("resource")
    assert stats.peak_rss > 0


def test_frames_count_the_runs(tmp_path, pair, capsys):
    a, b = pair
    for f in (1, 2, 3):
        shutil.copyfile(a, tmp_path / f"a.{f:04d}.exr")
        shutil.copyfile(b, tmp_path / f"b.{f:04d}.exr")
    seq = [str(tmp_path / f"{n}.#.exr") for n in "abc"]
    stats = RunStats()
    argv = [seq[0], seq[1], "--zcomposite", "-o", seq[2], "--runstats"]
    assert main(argv, stats=stats) == 0
    rows = _commands(capsys.readouterr().out)
    assert [r[0] for r in rows] == [f"-i {seq[0]}", f"-i {seq[1]}", "--zcomposite"] + [
        f"-o {seq[2]}"
    ]
    assert [r[2] for r in rows] == [3, 3, 3, 3]
    assert stats.startup + sum(c.seconds for c in stats.commands) <= stats.total


def test_a_failing_chain_still_fails_with_its_one_line_error(pair, tmp_path, capsys):
    a, b = pair
    argv = [a, b, "--zcomposite", "--ch", "Q", "-o", str(tmp_path / "c.exr")]
    assert main([*argv, "--runstats"]) == 1
    got = capsys.readouterr()
    errors = [line for line in got.err.splitlines() if "ERROR" in line]
    assert len(errors) == 1 and errors[0].startswith("reshadow ERROR: -ch : ")
    rows = _commands(got.out)  # the statistics are printed at exit all the same
    assert [r[2] for r in rows] == [1, 1, 1, 1, 0]  # -ch ran and failed; no -o
    assert not (tmp_path / "c.exr").exists()


def test_help_lists_the_flag():
    assert "--runstats" in help_text()


def test_the_program_prints_them(pair, tmp_path):
    a, b = pair
    proc = run_module(a, b, "--zcomposite", "-o", tmp_path / "c.exr", "--runstats")
    assert proc.returncode == 0, proc.stderr
    text = proc.stdout
    assert [r[0] for r in _commands(text)][2] == "--zcomposite"
    assert _summary(text, "Start-up") > 0  # the interpreter's start and imports
    assert _summary(text, "Time") >= _summary(text, "Start-up")
    assert _summary(text, "Peak memory") > 0


def test_peak_memory_is_the_commands_own_not_its_parents():
    # ru_maxrss survives exec: a command started from a large process would
    # report that process's size as its own peak
    import os
    import subprocess
    import sys

    import numpy as np

    big = np.ones(40_000_000)  # 320 MB held while the child runs
    code = "from oiio_plugins._runstats import peak_rss; print(peak_rss())"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env
    )
    assert proc.returncode == 0, proc.stderr
    assert 0 < int(proc.stdout) < big.nbytes / 4
