"""A plane caster's answers against its whole mesh's, on a reshadow's rays.

    python examples/plane_agreement.py
    python examples/plane_agreement.py --scenes yard_1080p --size 1920x1080 --work DIR

Renders each scene's layers with the reference renderer (or reuses them
from ``--work``, as :mod:`bench_interactive` keeps them), then reshadows
the pair at the default quality in process. Every query of a plane caster
(:class:`reshadow.shadows.ray._plane.PlaneScene`) is answered twice: by
the plane and by the heightfield of the caster's whole reconstruction,
built in the same local frame from the same rounded rays. Prints each
scene's plane casters, rays and the rays the two answer differently.
"""

from __future__ import annotations

import argparse
import tempfile
import threading
from pathlib import Path

import numpy as np
from bench_interactive import render_inputs

DEFAULT_SCENES = ("yard_1080p", "ball_over_plane")


def agreement(a, b) -> tuple[int, int, int]:
    """(plane casters, rays, rays answered differently) of reshadow_pair(a, b)."""
    from reshadow.shadows import engine, geometry
    from reshadow.shadows.ray import _heightfield
    from reshadow.shadows.ray._plane import PlaneScene

    made, rays, differ = [], [0], [0]
    lock = threading.Lock()  # the two receivers' passes query side by side
    real_plane, real_occluded = geometry._plane, PlaneScene.occluded

    def plane(z, cam, settings, labels, build):
        found = real_plane(z, cam, settings, labels, build)
        if found is not None:
            scene = found[0]._scene
            mesh = build()
            local = (mesh.vertices - scene.origin).astype(np.float32)
            scene.whole_ = _heightfield.build(
                local, mesh.faces, camera=cam, origin=scene.origin
            )
            made.append(scene)
        return found

    def occluded(self, origins, directions, tmax=None):
        got = real_occluded(self, origins, directions, tmax)
        want = self.whole_.occluded(origins, directions, tmax)
        with lock:
            rays[0] += len(got)
            differ[0] += int(np.count_nonzero(got != want))
        return got

    geometry._plane, PlaneScene.occluded = plane, occluded
    try:
        engine.reshadow_pair(a, b)
    finally:
        geometry._plane, PlaneScene.occluded = real_plane, real_occluded
    return len(made), rays[0], differ[0]


def main(argv=None) -> int:
    from reshadow.io import read_depth_image

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scenes", nargs="+", default=list(DEFAULT_SCENES))
    p.add_argument("--size", default="1920x1080", help="WxH of the renders")
    p.add_argument(
        "--work", type=Path, default=None,
        help="keep the renders here (default: a temporary folder)",
    )  # fmt: skip
    args = p.parse_args(argv)
    w, h = (int(v) for v in args.size.lower().split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        print("| scene | size | plane casters | rays | answered differently |")
        print("|---|---|---:|---:|---:|")
        for name in args.scenes:
            d = render_inputs(name, w, h, work)
            a, b = (read_depth_image(d / f) for f in ("A.exr", "B.exr"))
            n, rays, differ = agreement(a, b)
            print(f"| {name} | {w}x{h} | {n} | {rays:,} | {differ:,} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
