"""Time and memory of reshadowing one image by another, stage by stage.

A receiver (a tilted ground plane) is shadowed by a full-frame caster (a
wavy wall, ~8 M triangles at 1080p) under one point light. Each stage is
timed (median of --repeat runs): reconstruct, caster build (bvh_build: the
structure engine 'auto' picks, the heightfield's screen grid when it fits),
occlusion (the shadow rays), filter, apply, composite. In the same process
the *floor* is measured on the same mesh: Embree's own BVH build (the
direct backend's commit, with zero-copy buffers) plus one occlusion query
per pixel with the rays already in Embree's format, without the vertex-gap
retry of :mod:`reshadow.shadows.ray._embree_direct` (the occlusion stage
includes it); beside it the heightfield backend's build and the same
query. The report gives the whole reshadow's ratio to the floor and the
peak memory (resident set, which counts Embree's BVH), and how both grow
from 540p to 4K (each size in its own process).

    python examples/bench_reshadow.py            # 540p, 1080p, 4K
    python examples/bench_reshadow.py --quick    # 540p, 1080p
    python examples/bench_reshadow.py --size 1080 --engine embree
    python examples/bench_reshadow.py --size 1080 --heightfield

``--heightfield`` times only the heightfield backend against the floor, in
this process, interleaved run by run: its build and one occlusion query per
pixel, Embree's build and the same query (median, min and max of
--repeat runs; the hits of each, which must agree but for ties).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

import numpy as np

SIZES = {540: (960, 540), 720: (1280, 720), 1080: (1920, 1080), 2160: (3840, 2160)}


def scene(width, height):
    from reshadow.camera import Camera
    from reshadow.shadows.lights import Light

    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=50, width=width, height=height)
    o, d = cam.rays()
    u = np.linspace(0, 12 * np.pi, width)[None, :]
    v = np.linspace(0, 7 * np.pi, height)[:, None]
    caster = (5.0 + 0.3 * np.sin(u) * np.cos(v)).astype(np.float32)
    # Receiver: a plane 10..14 deep, tilted (planar depth)
    recv = 10.0 + 4.0 * np.linspace(0, 1, height)[:, None] * np.ones((1, width))
    light = Light("point", position=(6.0, 3.0, -2.0))
    return cam, caster, recv.astype(np.float32), light


def run_size(size, repeat, engine):
    from reshadow.composite import zcomposite
    from reshadow.shadows import apply_shadow
    from reshadow.shadows.caster import ShadowCaster, shadow_fraction
    from reshadow.shadows.filtering import filter_shadow_map
    from reshadow.shadows.ray import get_backend
    from reshadow.surface import reconstruct

    w, h = SIZES[size]
    cam, zc, zr, light = scene(w, h)
    rgba = np.full((h, w, 4), 0.8, np.float32)
    rgba[..., 3] = 1
    times: dict[str, list[float]] = {}

    def tick(name, t0):
        times.setdefault(name, []).append(time.perf_counter() - t0)

    # Warm-up: loads the backends' compiled kernels once
    small = reconstruct(zc[:8, :8], cam.with_size(8, 8))
    small_cam = cam.with_size(8, 8)
    ShadowCaster(small, engine=engine, camera=small_cam)
    get_backend("heightfield").build(small.vertices, small.faces, camera=small_cam)
    for _ in range(repeat):
        t0 = time.perf_counter()
        mesh = reconstruct(zc, cam)
        tick("reconstruct", t0)
        t0 = time.perf_counter()
        caster = ShadowCaster(mesh, engine=engine, camera=cam)
        tick("bvh_build", t0)
        caster_backend = caster.backend
        t0 = time.perf_counter()
        pts = cam.points(zr)
        tick("receiver_points", t0)
        t0 = time.perf_counter()
        frac = shadow_fraction(pts, caster, [light], engine=engine)
        tick("occlusion", t0)
        t0 = time.perf_counter()
        smap = filter_shadow_map(1.0 - frac, kind="weighted")
        tick("filter", t0)
        t0 = time.perf_counter()
        out, _ = apply_shadow(rgba, smap)
        tick("apply", t0)
        t0 = time.perf_counter()
        zcomposite(rgba, zc, out, zr)
        tick("composite", t0)
        # Floor: Embree's build + one occlusion query per pixel, same mesh
        direct = get_backend("embree_direct")
        v32 = (mesh.vertices - caster.origin).astype(np.float32)
        t0 = time.perf_counter()
        scene_ = direct.build(v32, mesh.faces)
        tick("floor_build", t0)
        p = (pts.reshape(-1, 3) - caster.origin).astype(np.float32)
        dvec = np.asarray(light.position, np.float32) - caster.origin.astype(np.float32)
        dvec = dvec - p
        dist = np.linalg.norm(dvec, axis=1)
        dvec /= dist[:, None]
        t0 = time.perf_counter()
        scene_.occluded(p, dvec, dist, watertight=False)  # Embree alone
        tick("floor_occlusion", t0)
        del scene_
        # The heightfield backend on the same mesh and rays
        hf = get_backend("heightfield")
        t0 = time.perf_counter()
        scene_ = hf.build(v32, mesh.faces, camera=cam, origin=caster.origin)
        tick("heightfield_build", t0)
        t0 = time.perf_counter()
        scene_.occluded(p, dvec, dist)
        tick("heightfield_occlusion", t0)
        del scene_, caster
    med = {k: float(np.median(v)) for k, v in times.items()}
    whole = sum(
        med[k]
        for k in (
            "reconstruct", "bvh_build", "receiver_points", "occlusion", "filter",
            "apply", "composite",
        )
    )  # fmt: skip
    reshadow = whole - med["composite"]
    floor = med["floor_build"] + med["floor_occlusion"]
    hf = med["heightfield_build"] + med["heightfield_occlusion"]
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # MiB
    return dict(
        size=size, width=w, height=h, triangles=len(mesh.faces), engine=engine,
        median_s=med, reshadow_s=reshadow, whole_s=whole, floor_s=floor,
        ratio=reshadow / floor, heightfield_s=hf, hf_ratio=hf / floor,
        backend=caster_backend, peak_rss_mib=peak,
    )  # fmt: skip


def run_heightfield(size, repeat):
    """Heightfield build + query vs Embree's (the floor), interleaved."""
    from reshadow.shadows.caster import ShadowCaster
    from reshadow.shadows.ray import get_backend
    from reshadow.shadows.ray._heightfield import build as hf_build
    from reshadow.surface import reconstruct

    w, h = SIZES[size]
    cam, zc, zr, light = scene(w, h)
    mesh = reconstruct(zc, cam)
    origin = ShadowCaster(mesh, engine="embree_direct", camera=cam).origin
    v32 = (mesh.vertices - origin).astype(np.float32)
    p = (cam.points(zr).reshape(-1, 3) - origin).astype(np.float32)
    dvec = np.asarray(light.position, np.float32) - origin.astype(np.float32) - p
    dist = np.linalg.norm(dvec, axis=1)
    dvec /= dist[:, None]
    direct = get_backend("embree_direct")
    times: dict[str, list[float]] = {}
    hits = {}
    entries = 0
    for _ in range(repeat):
        for name in ("heightfield", "embree"):
            t0 = time.perf_counter()
            if name == "heightfield":
                sc = hf_build(v32, mesh.faces, camera=cam, origin=origin)
            else:
                sc = direct.build(v32, mesh.faces)
            t1 = time.perf_counter()
            if name == "heightfield":
                res = sc.occluded(p, dvec, dist)
            else:
                res = sc.occluded(p, dvec, dist, watertight=False)
            t2 = time.perf_counter()
            times.setdefault(f"{name}_build", []).append(t1 - t0)
            times.setdefault(f"{name}_query", []).append(t2 - t1)
            hits[name] = int(np.count_nonzero(res))
            if name == "heightfield":
                entries = sc.n_entries
            del sc
    print(f"{w}x{h}, {len(mesh.faces):,} triangles, {len(p):,} rays; "
          f"{repeat} runs, seconds (median, min-max)")  # fmt: skip
    print(f"heightfield cell-list entries {entries:,} "
          f"({entries / max(len(mesh.faces), 1):.2f} a triangle)")  # fmt: skip
    for k, v in times.items():
        print(f"{k:18s} {np.median(v):.3f}  {min(v):.3f}-{max(v):.3f}")
    print("hits " + ", ".join(f"{k} {v:,}" for k, v in hits.items()))
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="skip 4K")
    ap.add_argument("--size", type=int, choices=sorted(SIZES), help="one size")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--engine", default="auto")
    ap.add_argument(
        "--heightfield", action="store_true",
        help="only the heightfield backend vs the floor (build + query), "
        "in process (one size: --size, default 1080)",
    )  # fmt: skip
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.heightfield:
        return run_heightfield(args.size or 1080, args.repeat)
    if args.size and args.json:
        print(json.dumps(run_size(args.size, args.repeat, args.engine)))
        return 0
    sizes = [args.size] if args.size else [540, 1080] + ([] if args.quick else [2160])
    rows = []
    for s in sizes:
        # Own process per size: the peak resident set belongs to that size
        cmd = [sys.executable, __file__, "--size", str(s), "--json"]
        cmd += ["--repeat", str(args.repeat), "--engine", args.engine]
        res = subprocess.run(cmd, capture_output=True, text=True, check=True)
        rows.append(json.loads(res.stdout.strip().splitlines()[-1]))
    stages = list(rows[0]["median_s"])
    print(f"engine {rows[0]['engine']}; medians of {args.repeat} runs, seconds\n")
    print("| stage | " + " | ".join(f"{r['width']}x{r['height']}" for r in rows) + " |")
    print("|---|" + "---|" * len(rows))
    for k in stages:
        print(f"| {k} | " + " | ".join(f"{r['median_s'][k]:.3f}" for r in rows) + " |")
    for label, key, fmt in (
        ("triangles", "triangles", "{:,}"),
        ("reshadow (no composite)", "reshadow_s", "{:.3f}"),
        ("floor (build + 1 query/pixel)", "floor_s", "{:.3f}"),
        ("reshadow / floor", "ratio", "{:.2f}"),
        ("heightfield (build + 1 query/pixel)", "heightfield_s", "{:.3f}"),
        ("heightfield / floor", "hf_ratio", "{:.2f}"),
        ("caster backend", "backend", "{}"),
        ("peak RSS (MiB)", "peak_rss_mib", "{:.0f}"),
    ):
        print(f"| {label} | " + " | ".join(fmt.format(r[key]) for r in rows) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
