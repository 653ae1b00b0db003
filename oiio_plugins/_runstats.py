"""``--runstats``: where a run's time and memory go, as oiiotool reports them.

The command line times each command where it runs them (one loop,
:func:`oiio_plugins.cli.run_steps`) and prints the report after the chain,
also when a command failed. A program that runs the command line in-process
gets the same numbers from a :class:`RunStats` it passes to
:func:`oiio_plugins.cli.main` (``main(argv, stats=s)``), with or without the
flag.

Memory is the process's resident set: its peak from ``getrusage`` (where the
``resource`` module exists), its current size from ``/proc/self/statm``
(Linux only; elsewhere the column is left out).
"""

from __future__ import annotations

import os
import sys
import time

from ._cmdline import _flag

__all__ = ["CommandStats", "RunStats", "current_rss", "peak_rss", "process_age"]

_flag(
    "--runstats",
    "runstats",
    "Print time and memory at the end: in all, at start-up, for each command "
    "(and its runs over frames), and the peak memory",
)


def process_age() -> float | None:
    """Seconds since this process started (Linux: from ``/proc``, 10 ms
    ticks), or None where that is not known."""
    boottime = getattr(time, "CLOCK_BOOTTIME", None)
    if boottime is None:
        return None
    try:
        with open("/proc/self/stat", "rb") as f:
            fields = f.read().rpartition(b")")[2].split()
        ticks = int(fields[19])  # field 22, starttime: ticks since boot
        return max(time.clock_gettime(boottime) - ticks / os.sysconf("SC_CLK_TCK"), 0)
    except (OSError, ValueError, IndexError):
        return None


def peak_rss() -> int | None:
    """The process's peak resident memory in bytes, or None.

    On Linux the high-water mark of this program's own memory (``VmHWM``):
    ``ru_maxrss`` keeps the parent's across ``exec``, so a command started
    from a large process would report that process's size.
    """
    try:
        with open("/proc/self/status", "rb") as f:
            for line in f:
                if line.startswith(b"VmHWM:"):
                    return int(line.split()[1]) * 1024  # kB
    except (OSError, ValueError, IndexError):
        pass
    try:
        import resource
    except ImportError:  # Windows
        return None
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak if sys.platform == "darwin" else peak * 1024  # KiB on Linux


def current_rss() -> int | None:
    """The process's resident memory now in bytes (Linux), or None."""
    try:
        with open("/proc/self/statm", "rb") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError, AttributeError):
        return None


class CommandStats:
    """One command of the chain: its wall time summed over its runs (one per
    frame), how many times it ran, and the resident memory after its last."""

    __slots__ = ("label", "seconds", "count", "rss")

    def __init__(self, label: str):
        self.label = label
        self.seconds = 0.0
        self.count = 0
        self.rss: int | None = None

    def __repr__(self) -> str:
        return f"CommandStats({self.label!r}, {self.seconds:.3f} s, {self.count})"


class RunStats:
    """The numbers of one run of the command line (seconds, bytes).

    Attributes
    ----------
    commands : list of CommandStats
        The chain's commands in command-line order (a file name is ``-i``).
    total : float
        Wall time from the process's start (Linux; elsewhere from the import
        of the command line's module) to the end of the chain.
    startup : float
        Of `total`, the time before the first command: the interpreter's
        start, imports, parsing and the checks before anything runs.
    peak_rss, rss : int or None
        Peak and final resident memory of this process.
    in_workers : bool
        The frames ran in other processes (``--parallel-frames``,
        ``--scheduler``): their commands are not timed here.
    """

    def __init__(self, started: float | None = None):
        now = time.perf_counter()
        age = process_age()
        start = now - age if age is not None else now
        #: perf_counter() at the process's start (never after `started`)
        self.started = start if started is None else min(start, started)
        self.commands: list[CommandStats] = []
        self.first: float | None = None  # perf_counter() at the first command
        self.end: float | None = None
        self.peak_rss: int | None = None
        self.rss: int | None = None
        self.in_workers = False

    def begin(self, steps) -> None:
        """One entry per step of the chain (unexpanded: ``a.#.exr``)."""
        self.commands = [
            CommandStats(f"-i {s.token}" if s.command is None else s.text())
            for s in steps
        ]

    def start(self, index: int) -> float:
        t0 = time.perf_counter()
        if self.first is None:
            self.first = t0
        return t0

    def stop(self, index: int, t0: float) -> None:
        entry = self.commands[index]
        entry.seconds += time.perf_counter() - t0
        entry.count += 1
        entry.rss = current_rss()

    def finish(self) -> None:
        self.end = time.perf_counter()
        self.rss = current_rss()
        # the kernel updates the peak lazily: it can lag the current size
        known = [peak_rss(), self.rss, *(c.rss for c in self.commands)]
        known = [n for n in known if n is not None]
        self.peak_rss = max(known) if known else None

    @property
    def total(self) -> float:
        end = time.perf_counter() if self.end is None else self.end
        return end - self.started

    @property
    def startup(self) -> float:
        first = self.end if self.first is None else self.first
        return (time.perf_counter() if first is None else first) - self.started

    def report(self) -> str:
        """The text ``--runstats`` prints."""
        total = self.total
        startup = min(self.startup, total)
        timed = sum(c.seconds for c in self.commands)
        width = max([len(c.label) for c in self.commands] + [12])
        lines = [
            "reshadow runtime statistics:",
            f"  Time:           {total:.3f} s  (since the process started)",
            f"  Start-up:       {startup:.3f} s  (before the first command: "
            "interpreter, imports, parsing, checks)",
        ]
        if self.in_workers:
            lines.append("  Commands:       not timed (the frames ran in workers)")
        else:
            lines.append("  Commands:       time, (runs), memory after")
            for c in self.commands:
                mem = "" if c.rss is None else f"  {_mb(c.rss)}"
                lines.append(
                    f"      {c.label:<{width}}  {c.seconds:8.3f} s  ({c.count}){mem}"
                )
        lines.append(
            f"  Other:          {max(total - startup - timed, 0.0):.3f} s  "
            "(between and after the commands)"
        )
        if self.peak_rss is not None:
            lines.append(f"  Peak memory:    {_mb(self.peak_rss)}")
        if self.rss is not None:
            lines.append(f"  Current memory: {_mb(self.rss)}")
        return "\n".join(lines) + "\n"


def _mb(n: int) -> str:
    return f"{n / (1 << 20):.1f} MB"
