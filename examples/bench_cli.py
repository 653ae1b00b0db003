"""Whole-command timings of the reshadow CLI against oiiotool, same files, same run.

    PYTHONPATH=. python examples/bench_cli.py [--size 1920x1080] [--repeat 5]
        [--scene bump|boxes] [--frames N]

Times, as separate processes (start-up, reading, compositing and writing
included), on the same two 1080p RGBA+Z EXR files (``bump``: two opaque
layers, a tilted plane and a plane with a bump; ``boxes``: the two
antialiased rounded boxes of ``bench_composite.py``, tilted planes that
cross, each covering part of the image):

* ``reshadow A.exr B.exr --zcomposite -o C.exr`` (antialiased, filter=auto)
* ``reshadow A.exr B.exr --zcomposite:filter=none -o C.exr`` (point test)
* ``reshadow A.exr B.exr --zover -o C.exr`` (delegated to ImageBufAlgo.zover)
* ``oiiotool A.exr B.exr --zover -o C.exr`` (the anchor)
* ``reshadow --help`` (start-up alone) and ``python -c 'import numpy'``

With ``--frames N`` the same commands run over a sequence of N frames (the
inputs copied as ``A.0001.exr`` ...; ``--frames 1-N A.#.exr B.#.exr ... -o
C.#.exr``): one start-up, N reads, composites and writes.

The commands are interleaved round by round, so that a slower moment of the
machine hits them all alike. Reported: each command's median time, and the
median (with the quartiles) of its time over the oiiotool anchor's *in the
same round*: a paired ratio, steadier on a shared machine than the ratio of
two medians.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np
from benchutil import REPO, quartiles, reshadow_cmd, timed

from reshadow.camera import Camera
from reshadow.image import DepthImage
from reshadow.io import write_depth_image


def make_inputs(
    directory: Path, width: int, height: int, scene: str = "bump"
) -> tuple[str, str]:
    """Two views of the same camera: a tilted plane and a sphere-ish bump, or
    bench_composite's two boxes."""
    cam = Camera.look_at((0, 2, 8), (0, 0, 0), fov=40, width=width, height=height)
    if scene == "boxes":
        sys.path.insert(0, str(Path(__file__).parent))
        from bench_composite import scene as boxes

        (ca, za), (cb, zb) = boxes(height, width)
        a, b = directory / "A.exr", directory / "B.exr"
        write_depth_image(DepthImage(ca, za, cam), a)
        write_depth_image(DepthImage(cb, zb, cam), b)
        return str(a), str(b)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    za = 4.0 + 3.0 * yy / height  # a ramp: crosses B along a line
    zb = np.full((height, width), 5.5, np.float32)
    r2 = ((xx - width / 2) ** 2 + (yy - height / 2) ** 2) / (0.3 * height) ** 2
    zb[r2 < 1] = 3.0 + r2[r2 < 1]
    ca = np.zeros((height, width, 4), np.float32)
    ca[..., 0], ca[..., 3] = 0.8, 1.0
    cb = np.zeros((height, width, 4), np.float32)
    cb[..., 2], cb[..., 3] = 0.7, 1.0
    a, b = directory / "A.exr", directory / "B.exr"
    write_depth_image(DepthImage(ca, za, cam), a)
    write_depth_image(DepthImage(cb, zb, cam), b)
    return str(a), str(b)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="1920x1080")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--scene", choices=("bump", "boxes"), default="bump")
    parser.add_argument("--frames", type=int, default=None)
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    tool = shutil.which("oiiotool")
    if tool is None:
        raise SystemExit("oiiotool is not on PATH")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    rs = reshadow_cmd()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        a, b = make_inputs(d, width, height, args.scene)
        out = str(d / "C.exr")
        seq = []
        if args.frames:
            for path in (a, b):
                for f in range(1, args.frames + 1):
                    shutil.copyfile(path, path.replace(".exr", f".{f:04d}.exr"))
            a, b, out = (str(d / f"{n}.#.exr") for n in "ABC")
            seq = ["--frames", f"1-{args.frames}"]
        cases = {
            "oiiotool --zover": [tool, *seq, a, b, "--zover", "-o", out],
            "reshadow --zcomposite": [*rs, *seq, a, b, "--zcomposite", "-o", out],
            "reshadow --zcomposite:filter=none": [
                *rs,
                *seq,
                a,
                b,
                "--zcomposite:filter=none",
                "-o",
                out,
            ],  # fmt: skip
            "reshadow --zover": [*rs, *seq, a, b, "--zover", "-o", out],
            "reshadow --help": [*rs, "--help"],
            "python -c 'import numpy'": [sys.executable, "-c", "import numpy"],
        }

        def run(cmd):
            return timed(cmd, env)

        for case in cases.values():  # warm caches (files, numba's kernel cache)
            run(case)
        times: dict[str, list[float]] = {k: [] for k in cases}
        for _ in range(args.repeat):
            for name, case in cases.items():
                times[name].append(run(case))
    anchor = times["oiiotool --zover"]
    frames = f", {args.frames} frames a command" if args.frames else ""
    print(
        f"{width}x{height} RGBA+Z float EXR ({args.scene}{frames}), "
        f"{args.repeat} rounds"
    )
    print(f"{'command':<40} {'median s':>9} {'x oiiotool':>11} {'quartiles':>12}")
    for name, values in times.items():
        ratios = [v / a for v, a in zip(values, anchor, strict=True)]
        q1, q2, q3 = quartiles(ratios)
        print(
            f"{name:<40} {statistics.median(values):9.3f} {q2:11.2f} {q1:6.2f}-{q3:.2f}"
        )


if __name__ == "__main__":
    main()
