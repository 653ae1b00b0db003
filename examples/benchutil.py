"""Helpers of the whole-command benchmarks.

Used by bench_cli.py, bench_interactive.py and accuracy_vs_time.py. Each
command runs as its own process; its wall time is taken around the child,
its peak resident memory is the child's own ``ru_maxrss`` (from
``os.wait4``, in a small launcher process: see :func:`run_child`), and
ratios are taken against an anchor timed in the same round, so that a slower
moment of a shared machine hits both alike.
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def reshadow_cmd() -> list[str]:
    """The installed entry point, else ``python -m oiio_plugins`` on this tree.

    The entry point is looked for on PATH, then beside this Python (a virtual
    environment's bin that is not on PATH).
    """
    exe = shutil.which("reshadow") or shutil.which(
        "reshadow", path=str(Path(sys.executable).parent)
    )
    return [exe] if exe else [sys.executable, "-m", "oiio_plugins"]


def oiiotool() -> str | None:
    """``oiiotool`` on PATH, else beside this Python; None where neither has it."""
    return shutil.which("oiiotool") or shutil.which(
        "oiiotool", path=str(Path(sys.executable).parent)
    )


def bench_env() -> dict:
    """The environment with this checkout first on PYTHONPATH, bytecode on."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    # As installed: bytecode cached after the first run (pip compiles it at
    # install), not every module compiled again in every timed process
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


#: Runs argv[2:] and writes "<wall seconds> <ru_maxrss> <exit status>" to
#: argv[1]. A process forked from a large one starts with the parent's resident
#: memory in its ru_maxrss; this launcher imports little, so what the child
#: inherits is a few MB, not the benchmark's renders and arrays.
_LAUNCHER = """
import os, sys, time
out, cmd = sys.argv[1], sys.argv[2:]
t0 = time.perf_counter()
pid = os.posix_spawnp(cmd[0], cmd, os.environ)
_, status, usage = os.wait4(pid, 0)
dt = time.perf_counter() - t0
code = os.waitstatus_to_exitcode(status)
with open(out, "w") as f:
    f.write(f"{dt!r} {usage.ru_maxrss} {code}")
"""


def run_child(
    cmd: list[str], env: dict | None = None, *, stdout: bool = False
) -> tuple[float, int | None, str]:
    """Run `cmd` to its end: (wall seconds, peak resident memory in bytes, stdout).

    The time is taken around the child alone (by a small launcher process
    that starts it and waits for it, where ``os.wait4`` exists), the memory
    is the child's ``ru_maxrss`` (None without ``os.wait4``); its stdout is
    kept only when `stdout`. A command that fails raises SystemExit with its
    stderr.
    """
    sink = subprocess.PIPE if stdout else subprocess.DEVNULL
    with tempfile.TemporaryDirectory() as tmp:
        if hasattr(os, "wait4") and hasattr(os, "posix_spawnp"):
            result = Path(tmp) / "result"
            argv = [sys.executable, "-S", "-c", _LAUNCHER, str(result), *cmd]
            proc = subprocess.run(argv, env=env, stdout=sink, stderr=subprocess.PIPE)
            if proc.returncode == 0 and result.exists():
                dt, maxrss, _ = result.read_text().split()
                # Linux gives kilobytes, macOS bytes
                scale = 1 if sys.platform == "darwin" else 1024
                rss = int(maxrss) * scale
                seconds = float(dt)
        else:
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, env=env, stdout=sink, stderr=subprocess.PIPE)
            seconds, rss = time.perf_counter() - t0, None
    if proc.returncode != 0:
        text = proc.stderr.decode(errors="replace")
        raise SystemExit(f"failed: {' '.join(cmd)}\n{text}")
    out = proc.stdout.decode(errors="replace") if stdout else ""
    return seconds, rss, out


def timed(cmd: list[str], env: dict | None = None) -> float:
    """Wall seconds of `cmd` as its own process."""
    return run_child(cmd, env)[0]


def quartiles(values: list[float]) -> tuple[float, float, float]:
    """First quartile, median and third quartile (the median for one value)."""
    if len(values) < 2:
        m = statistics.median(values)
        return m, m, m
    q1, q2, q3 = statistics.quantiles(values, n=4)
    return q1, statistics.median(values), q3
