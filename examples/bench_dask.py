"""A frame sequence on a Dask cluster against the serial run, same files, same run.

    PYTHONPATH=. python examples/bench_dask.py [--frames 24] [--reshadow-frames 8]
        [--size 1920x1080] [--workers 2] [--repeat 3]
        [--pipelines zcomposite,reshadow] [--csv examples/out/bench_dask.csv]

The two layers of examples/scenes/ball_over_plane.toml ("ball" and "plane")
are rendered once by the reference renderer at 1080p and linked as a
sequence (every frame the same files: the page cache serves all runs
alike). Each command line then runs as a separate process (start-up,
reading, compositing and writing included), per frame ``--zcomposite``
(`--frames` frames) and, when the command line has it, ``--reshadow
--zcomposite`` (`--reshadow-frames` frames: it takes seconds a frame), as:

* serial (the anchor);
* ``--scheduler local:N``: the command starts its own cluster of N worker
  processes and closes it (cluster start-up included);
* ``--scheduler tcp://...`` to a cluster of N workers that is already
  running (started once by this script, as a farm would be);
* (``--zcomposite`` only) the same with one worker: its seconds per frame
  less the serial run's are what Dask adds per frame (scheduling, the
  task's start, the text sent back).

Each variant runs for all frames and for one frame; seconds per frame are
the slope between the two, so start-up (Python, imports, a local cluster)
cancels. Rounds are interleaved, so that a slower moment of the shared
machine hits every variant alike, and each round also times N copies of a
fixed CPU-bound process at once against in turn: the speed-up the machine
itself allows at that moment (N on an idle machine with N free cores).
Medians are reported; speed-ups are the serial median over the variant's.
Every variant's outputs are compared, byte for byte, with the serial run's.
"""

from __future__ import annotations

import argparse
import csv
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "examples" / "scenes" / "ball_over_plane.toml"


def make_sequence(directory: Path, frames: int, width: int, height: int) -> None:
    """ball.####.exr and plane.####.exr: one render each, linked per frame."""
    from reshadow.io import write_depth_image
    from reshadow.testing import load_scene
    from reshadow.testing.render import render

    scene = load_scene(SCENE)
    for layer in ("ball", "plane"):
        image = render(scene, layers=[layer], width=width, height=height, supersample=1)
        first = directory / f"{layer}.0001.exr"
        write_depth_image(image, first)
        for f in range(2, frames + 1):
            os.symlink(first.name, directory / f"{layer}.{f:04d}.exr")


def reshadow_cmd() -> list[str]:
    """The installed entry point, else ``python -m oiio_plugins`` on this tree."""
    exe = shutil.which("reshadow")
    return [exe] if exe else [sys.executable, "-m", "oiio_plugins"]


def has_command(name: str) -> bool:
    from oiio_plugins._registry import lookup

    return lookup(name) is not None


def timed(cmd: list[str], env: dict, cwd: Path) -> tuple[float, float]:
    """(wall seconds, CPU seconds of the process and its children)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"failed: {' '.join(cmd)}\n{proc.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return dt, cpu


def same_bytes(directory: Path, stem: str, anchor: str, frames: int) -> bool:
    return all(
        (directory / f"{stem}.{f:04d}.exr").read_bytes()
        == (directory / f"{anchor}.{f:04d}.exr").read_bytes()
        for f in range(1, frames + 1)
    )


def local_cluster(n: int):
    from distributed import LocalCluster

    return LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        scheduler_kwargs={"dashboard_address": ":0"},
    )


#: A fixed CPU-bound job (about a second): the anchor of the machine's parallelism.
_BUSY = "sum(i * i for i in range(12_000_000))"


def parallelism(n: int) -> float:
    """How much faster n copies of a CPU-bound process run at once than in turn.

    n on an idle machine of n free cores; less when others use the cores. The
    speed-up of the frames is read against it, measured in the same round.
    """
    cmd = [sys.executable, "-c", _BUSY]
    t0 = time.perf_counter()
    for _ in range(n):
        subprocess.run(cmd, check=True)
    in_turn = time.perf_counter() - t0
    t0 = time.perf_counter()
    procs = [subprocess.Popen(cmd) for _ in range(n)]
    for p in procs:
        p.wait()
    return in_turn / (time.perf_counter() - t0)


def command(rs, inputs, count, stem, extra) -> list[str]:
    """The per-frame command line over frames 1..count, written to stem.#.exr."""
    return [*rs, "--frames", f"1-{count}", *inputs, "-o", f"{stem}.#.exr", *extra]


def bench(d, rs, env, pipeline, ops, variants, frames, repeat, workers):
    """Time every variant at `frames` frames and at 1 frame, interleaved."""
    inputs = ["ball.#.exr", "plane.#.exr", *ops]
    stems = {name: f"{pipeline}-{i}" for i, name in enumerate(variants)}
    runs = [(name, count) for name in variants for count in (frames, 1)]

    def run(name, count):
        return timed(command(rs, inputs, count, stems[name], variants[name]), env, d)

    for name in variants:  # warm: page cache, numba's cache, the workers
        run(name, 1)
    times = {key: [] for key in runs}
    cpus = {key: [] for key in runs}
    anchor = []
    for _ in range(repeat):
        anchor.append(parallelism(workers))
        for key in runs:
            wall, cpu = run(*key)
            times[key].append(wall)
            cpus[key].append(cpu)
    whole = {key: statistics.median(v) for key, v in times.items()}
    # Per frame: the slope from 1 to N frames, where start-up costs cancel
    slope = {
        name: (whole[name, frames] - whole[name, 1]) / (frames - 1) for name in variants
    }
    # Cores a serial frame keeps busy (its CPU seconds per wall second, both
    # per-frame slopes): N workers on N cores can be at most N / that faster
    # (CPU of the workers of a running cluster is not the client's: serial
    # only)
    cpu = {key: statistics.median(v) for key, v in cpus.items()}
    serial_cpu = (cpu["serial", frames] - cpu["serial", 1]) / (frames - 1)
    busy = serial_cpu / slope["serial"]
    return [
        {
            "pipeline": pipeline,
            "variant": name,
            "frames": frames,
            "whole_s": round(whole[name, frames], 3),
            "one_frame_s": round(whole[name, 1], 3),
            "per_frame_s": round(slope[name], 4),
            "speedup_whole": round(whole["serial", frames] / whole[name, frames], 2),
            "speedup_per_frame": round(slope["serial"] / slope[name], 2),
            "same_bytes": same_bytes(d, stems[name], stems["serial"], frames),
            "workers": workers,
            "machine_parallelism": round(statistics.median(anchor), 2),
            "serial_cores_busy": round(busy, 2),
            "speedup_bound": round(workers / busy, 2),
        }
        for name in variants
    ]


def print_table(rows: list[dict], width: int, height: int, repeat: int) -> None:
    r0 = rows[0]
    print(
        f"\n{r0['pipeline']}: {r0['frames']} frames of {width}x{height}, medians of "
        f"{repeat} runs; s/frame is the slope from 1 to N frames (start-up "
        f"excluded); {r0['workers']} CPU-bound processes ran "
        f"{r0['machine_parallelism']:.2f}x faster at once than in turn (the "
        "ceiling of the speed-up on this machine at the time); a serial frame "
        f"keeps {r0['serial_cores_busy']:.2f} cores busy, so {r0['workers']} "
        f"workers on {r0['workers']} cores can be at most "
        f"{r0['speedup_bound']:.2f}x faster\n"
    )
    print(
        "| variant | whole s | 1 frame s | s/frame | speed-up whole"
        " | speed-up s/frame | same bytes |"
    )
    print("|---|---:|---:|---:|---:|---:|---|")
    for r in rows:
        print(
            f"| {r['variant']} | {r['whole_s']:.2f} | {r['one_frame_s']:.2f} | "
            f"{r['per_frame_s']:.3f} | {r['speedup_whole']:.2f}x | "
            f"{r['speedup_per_frame']:.2f}x | {r['same_bytes']} |"
        )
    per_frame = {r["variant"]: r["per_frame_s"] for r in rows}
    if "running cluster, 1 worker" in per_frame:
        overhead = per_frame["running cluster, 1 worker"] - per_frame["serial"]
        print(
            f"\nDask adds {overhead * 1e3:+.0f} ms per frame (a running 1-worker "
            "cluster's seconds per frame minus the serial run's)"
        )
    sys.stdout.flush()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument(
        "--reshadow-frames",
        type=int,
        default=8,
        help="frames of the --reshadow --zcomposite pipeline (seconds per frame)",
    )
    parser.add_argument("--size", default="1920x1080")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument(
        "--pipelines", default="zcomposite,reshadow", help="comma-separated"
    )
    parser.add_argument("--csv", type=Path, default=None)
    args = parser.parse_args()
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise SystemExit(
            "needs dask[distributed]: pip install 'reshadow[dask]'"
        ) from None
    width, height = (int(v) for v in args.size.split("x"))
    n = args.workers
    if min(args.frames, args.reshadow_frames) < 2:
        raise SystemExit("frames must be at least 2 (the per-frame slope)")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    rs = reshadow_cmd()
    wanted = args.pipelines.split(",")
    # name: (operations, frames, with the 1-worker cluster for the overhead)
    pipelines = {}
    if "zcomposite" in wanted:
        pipelines["zcomposite"] = (["--zcomposite"], args.frames, True)
    if "reshadow" in wanted and has_command("--reshadow"):
        pipelines["reshadow+zcomposite"] = (
            ["--reshadow", "--zcomposite"],
            args.reshadow_frames,
            False,
        )

    rows: list[dict] = []
    with (
        tempfile.TemporaryDirectory() as tmp,
        local_cluster(n) as farm,
        local_cluster(1) as single,
    ):
        d = Path(tmp)
        t0 = time.perf_counter()
        make_sequence(d, max(p[1] for p in pipelines.values()), width, height)
        print(
            f"rendered two {width}x{height} layers in {time.perf_counter() - t0:.1f} s"
        )
        for pipeline, (ops, frames, overhead) in pipelines.items():
            variants = {
                "serial": [],
                f"local:{n}": ["--scheduler", f"local:{n}"],
                f"running cluster, {n} workers": [
                    "--scheduler",
                    farm.scheduler_address,
                ],
            }
            if overhead:
                variants["running cluster, 1 worker"] = [
                    "--scheduler",
                    single.scheduler_address,
                ]
            got = bench(d, rs, env, pipeline, ops, variants, frames, args.repeat, n)
            print_table(got, width, height, args.repeat)
            rows.extend(got)
            if args.csv is not None:
                args.csv.parent.mkdir(parents=True, exist_ok=True)
                with open(args.csv, "w", newline="") as f:
                    writer = csv.DictWriter(f, fieldnames=list(rows[0]))
                    writer.writeheader()
                    writer.writerows(rows)


if __name__ == "__main__":
    main()
