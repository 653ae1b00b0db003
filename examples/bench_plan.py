"""Speed of a composite job with its plan against the same job with plan=all.

The 24 frames of examples/scenes/moving_out.toml (a ball rolling out of a
soft light's reach over frames 12-23) are rendered layer by layer with the
reference renderer, then examples/jobs/moving_out.toml composites them with
the ball's shadow on the floor: once with culling (the plan skips the
reconstruction, BVH and shadow rays of the frames where the ball cannot
reach the floor's shadow volume) and once with ``plan=all``. Both read the
same files and write every frame. Each frame runs in both modes back to back
(in alternating order, so that load from other processes hits both alike);
a job's time is the sum over its frames of each frame's median over the
repeats, in wall-clock and in CPU seconds. Every output frame of the two
runs must be identical, bit for bit.

Run (from the repository root, the package importable):
    PYTHONPATH=. python examples/bench_plan.py [--repeats 5] [--rerender]
Writes examples/out/bench_plan.csv and prints a markdown table.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import tempfile
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np

from reshadow._instrument import counting
from reshadow.io import read_depth_image, write_depth_image
from reshadow.jobs import load_job, run_job
from reshadow.jobs.job import expand_frame
from reshadow.testing import load_scene
from reshadow.testing.render import render

HERE = Path(__file__).resolve().parent
SCENE = HERE / "scenes" / "moving_out.toml"
JOB = HERE / "jobs" / "moving_out.toml"
FRAMES = HERE / "out" / "moving_out"


def render_frames(rerender: bool) -> None:
    """The ball and floor layers of every frame (skipped when present)."""
    scene = load_scene(SCENE)
    FRAMES.mkdir(parents=True, exist_ok=True)
    for frame in range(scene.frames):
        for layer in ("ball", "floor"):
            path = FRAMES / f"{layer}.{frame:04d}.exr"
            if path.exists() and not rerender:
                continue
            write_depth_image(render(scene, layers=layer, frame=frame), path)


def run_frame(job, mode: str, frame: int):
    """(wall s, CPU s, work counters, plan) of one frame of the job."""
    with counting() as work:
        t0, c0 = time.perf_counter(), time.process_time()
        res = run_job(job, plan=mode, frames=[frame])
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
    return dt, dc, dict(work), res.plans[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rerender", action="store_true")
    args = ap.parse_args()
    render_frames(args.rerender)
    base = load_job(JOB)
    frames = base.frame_list()
    modes = ("auto", "all")
    with tempfile.TemporaryDirectory() as tmp:
        jobs = {m: replace(base, output=str(Path(tmp) / f"{m}.#.exr")) for m in modes}
        # Warm-up (numba caches, Embree, file cache)
        for m in modes:
            run_job(jobs[m], plan=m, frames=[frames[0]])
        # Frame by frame, the two modes back to back (in alternating order):
        # load from other processes hits both alike
        wall = {m: {f: [] for f in frames} for m in modes}
        cpu = {m: {f: [] for f in frames} for m in modes}
        work = {m: Counter() for m in modes}
        plans: dict = {m: {} for m in modes}
        for rep in range(args.repeats):
            for f in frames:
                for m in modes if (rep + f) % 2 == 0 else modes[::-1]:
                    dt, dc, w, p = run_frame(jobs[m], m, f)
                    wall[m][f].append(dt)
                    cpu[m][f].append(dc)
                    if rep == 0:
                        work[m].update(w)
                        plans[m][f] = p
        # The two runs wrote every frame: identical, bit for bit
        identical = True
        for f in frames:
            a = read_depth_image(expand_frame(jobs["auto"].output, f))
            b = read_depth_image(expand_frame(jobs["all"].output, f))
            identical &= np.array_equal(a.rgba, b.rgba) and np.array_equal(a.z, b.z)
    culled = [
        f for f in frames if plans["auto"][f].step("shadow ball -> floor").skipped
    ]
    # A job's time: the sum over its frames of each frame's median
    med = {m: sum(statistics.median(wall[m][f]) for f in frames) for m in modes}
    med_cpu = {m: sum(statistics.median(cpu[m][f]) for f in frames) for m in modes}
    rows = []
    for m in modes:
        rows.append(
            {
                "plan": m,
                "median_s": round(med[m], 3),
                "median_cpu_s": round(med_cpu[m], 3),
                "frames": len(frames),
                "frames_culled": len(culled) if m == "auto" else 0,
                "rays": work[m].get("rays", 0),
                "bvh_builds": work[m].get("bvh_builds", 0),
                "triangles": work[m].get("triangles", 0),
                "speedup_vs_all": round(med["all"] / med[m], 2),
                "cpu_speedup_vs_all": round(med_cpu["all"] / med_cpu[m], 2),
            }
        )
    out = HERE / "out" / "bench_plan.csv"
    with open(out, "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    span = f"{culled[0]}-{culled[-1]}" if culled else "none"
    print(f"moving_out: {len(frames)} frames, {args.repeats} repeats, culled: {span}")
    print("| plan | wall s (sum of frame medians) | CPU s | rays | BVH builds "
          "| speed-up (wall) | speed-up (CPU) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['plan']} | {r['median_s']} | {r['median_cpu_s']} | {r['rays']} "
            f"| {r['bvh_builds']} | {r['speedup_vs_all']}x "
            f"| {r['cpu_speedup_vs_all']}x |"
        )
    print(f"speed-up of the plan: {med['all'] / med['auto']:.2f}x (wall), "
          f"{med_cpu['all'] / med_cpu['auto']:.2f}x (CPU); outputs identical: "
          f"{identical}")  # fmt: skip
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
