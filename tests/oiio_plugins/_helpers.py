"""Helpers of the command-line tests (fixtures are in conftest.py)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]


def solid(shape, color, alpha=1.0) -> np.ndarray:
    """Premultiplied RGBA of one colour."""
    rgba = np.zeros((*shape, 4), np.float32)
    rgba[..., :3] = np.asarray(color, np.float32) * alpha
    rgba[..., 3] = alpha
    return rgba


def run_module(*args, cwd=None, timeout=120):
    """Run ``python -m oiio_plugins`` on this source tree; CompletedProcess."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    return subprocess.run(
        [sys.executable, "-m", "oiio_plugins", *map(str, args)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def oiiotool():
    """Path of the oiiotool binary, or skip the test."""
    path = shutil.which("oiiotool")
    if path is None:
        pytest.skip("oiiotool is not on PATH")
    return path


def read_pixels(path) -> np.ndarray:
    """All channels of a file as float32 (H, W, C)."""
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(str(path))
    pixels = buf.get_pixels(oiio.FLOAT)
    assert not buf.has_error, buf.geterror()
    return pixels


def channel_names(path) -> list[str]:
    import OpenImageIO as oiio

    return list(oiio.ImageBuf(str(path)).spec().channelnames)
