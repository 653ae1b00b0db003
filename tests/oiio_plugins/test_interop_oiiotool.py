"""A real chain through the oiiotool binary on a 3-frame sequence."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
from _helpers import oiiotool, read_pixels, run_module

from reshadow.io import read_depth_image


def _tool(*args, cwd):
    proc = subprocess.run([oiiotool(), *args], cwd=cwd, capture_output=True, text=True)
    return proc


@pytest.mark.slow
def test_oiiotool_sequence_through_reshadow_and_back(tmp_path):
    oiiotool()
    # oiiotool writes the inputs: A's depth a vertical ramp moving with the
    # frame, B flat at 2.5, so the surfaces cross at a different row each frame
    made = _tool(
        "--frames", "1-3",
        "--pattern", "fill:top=1,0,0,1,{FRAME_NUMBER}:bottom=1,0,0,1,{FRAME_NUMBER+2}",
        "32x24", "5", "--chnames", "R,G,B,A,Z", "-o", "x.#.exr",
        cwd=tmp_path,
    )  # fmt: skip
    assert made.returncode == 0, made.stderr
    made = _tool(
        "--frames", "1-3", "--pattern", "constant:color=0,0,1,1,2.5", "32x24", "5",
        "--chnames", "R,G,B,A,Z", "-o", "y.#.exr",
        cwd=tmp_path,
    )  # fmt: skip
    assert made.returncode == 0, made.stderr
    ref = _tool("x.#.exr", "y.#.exr", "--zover", "-o", "ref.#.exr", cwd=tmp_path)
    assert ref.returncode == 0, ref.stderr

    # reshadow on the sequence; then oiiotool compares every frame
    ours = run_module(
        "x.#.exr", "y.#.exr", "--zcomposite:filter=none", "-o", "z.#.exr", cwd=tmp_path
    )
    assert ours.returncode == 0, ours.stderr
    diff = _tool("z.#.exr", "ref.#.exr", "--diff", cwd=tmp_path)
    assert diff.returncode == 0, diff.stdout + diff.stderr
    assert diff.stdout.count("PASS") == 3

    # the antialiased default differs only along the crossing, and stays a
    # valid depth image oiiotool can read back
    aa = run_module(
        "x.#.exr", "y.#.exr", "--zcomposite", "-o", "aa.#.exr", cwd=tmp_path
    )
    assert aa.returncode == 0, aa.stderr
    for f in (1, 2, 3):
        got = read_pixels(tmp_path / f"aa.{f:04d}.exr")
        want = read_pixels(tmp_path / f"ref.{f:04d}.exr")
        rows = np.nonzero(np.any(np.abs(got - want) > 1e-6, axis=(1, 2)))[0]
        assert rows.size <= 2, (f, rows)
        assert np.all(np.isfinite(read_depth_image(tmp_path / f"aa.{f:04d}.exr").z))
    stats = _tool("aa.0002.exr", "--printstats", cwd=tmp_path)
    assert stats.returncode == 0, stats.stderr
