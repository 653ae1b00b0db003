"""What shadow accuracy costs in time: backends, knobs and the Pareto front.

For each scene (two layers each; ball_over_plane, occluding, box_on_plane,
two_lights, soft_light, offscreen_caster, thin_pole at --width, and
yard_1080p at 1920x1080; with --large also yard at 3840x2160): render the
layers alone and the whole scene with the reference renderer, then reshadow
the layers by each other with every setting
(:func:`reshadow.shadows.reshadow_pair`), depth-composite, and
compare with the full render:

* time: median of --repeat runs (--large-repeat for the large scenes, but
  at least 5 of their presets, which carry the bars), of the shadow stage
  (reconstruction, caster build and the blocked fractions, both
  directions) and of the whole path (reshadow + filter + apply + depth
  composite), measured in-process after two untimed warm-up runs per
  scene, with the allocator settings of the ``reshadow`` command
  (:func:`oiio_plugins._malloc.tune_allocator`);
* memory: peak of tracemalloc (numpy and Python allocations; Embree's BVH
  and numba-internal buffers are not counted) over one extra, untimed run
  of the presets and of each method's base setting;
* accuracy: shadow IoU of the new shadows (as examples/reshadow_accuracy.py
  scores it), PSNR of the composite vs. the full render, and the mean
  absolute error of the composite's ``shadow`` channel vs. the full
  render's, over the pixels either calls shadowed (the soft-shadow score).

In the same run the full scene's render at the same size and supersampling
is timed: the anchor of the "reshadow instead of re-render" ratio.

Whole commands, as users run them (unless --no-commands): each scene's two
layers are written once as EXR files (:func:`reshadow.io.write_depth_image`),
then ``reshadow A.exr B.exr --reshadow:quality=Q --zcomposite -o out.exr``
for each preset Q (thesis, draft, default, final) runs as its own process
(start-up, reading, shadowing, compositing and writing included),
interleaved round by round (--command-repeat rounds, after one warm-up run
of each) with ``oiiotool A.exr B.exr --zover -o o.exr`` as the anchor: the
"x oiiotool" column is the median of the per-round ratios. Each command's
output, read back (:func:`reshadow.io.read_depth_image`), is scored as the
in-process rows are (:meth:`Scene.score_composite`). The thesis preset,
which the sweep leaves out, is timed in process beside them.

Writes examples/out/accuracy_vs_time.csv, accuracy_vs_time.png (one panel
per scene: error vs. whole-path time, the front highlighted) and
accuracy_vs_time.md (presets, bars, failures, every row).

    python examples/accuracy_vs_time.py                 # all scenes
    python examples/accuracy_vs_time.py --quick         # small scenes only
    python examples/accuracy_vs_time.py --large         # + 4K
    python examples/accuracy_vs_time.py --raster        # VTK vs compiled z-buffer
    python examples/accuracy_vs_time.py --no-commands   # in-process rows only
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
from accuracy_report import plot, report
from benchutil import bench_env, oiiotool, quartiles, reshadow_cmd, timed

HERE = Path(__file__).resolve().parent
OUT = HERE / "out"
SMALL = [
    "ball_over_plane",
    "occluding",
    "box_on_plane",
    "two_lights",
    "soft_light",
    "offscreen_caster",
    "thin_pole",
]
LARGE = "yard_1080p"


def settings(soft: bool, large: bool, render_ss: int = 2):
    """(name, knobs) of every setting: presets, then one knob at a time.

    ``raycast ss=<render_ss>`` antialiases the receivers as the renderer
    does: the like-for-like row of the re-render comparison.
    """
    out = [(f"preset:{q}", {"quality": q}) for q in ("draft", "default", "final")]
    base = dict(
        method="raycast", samples=16 if soft else 1, filter="none", segment=True
    )
    out.append(("raycast", base))
    for ss in sorted(({2} if large else {2, 4}) | {render_ss} - {1}):
        out.append((f"raycast ss={ss}", {**base, "supersample": ss}))
    for d in (2, 4):
        out.append((f"raycast density={d}", {**base, "density": d}))
    for r in (2, 4):
        out.append((f"raycast receivers={r}", {**base, "receiver_density": r}))
        out.append(
            (
                f"raycast density=4 receivers={r}",
                {**base, "density": 4, "receiver_density": r},
            )
        )
    out.append(("raycast decimate=0.75", {**base, "decimate": 0.75}))
    out.append(("raycast back=none", {**base, "back": "none"}))
    out.append(("raycast no segment", {**base, "segment": False}))
    out.append(("raycast weighted w=1", {**base, "filter": "weighted", "width": 1}))
    out.append(("raycast gaussian w=2", {**base, "filter": "gaussian", "width": 2}))
    if soft:
        for s in (1, 4, 32, 64):
            out.append((f"raycast samples={s}", {**base, "samples": s}))
    sm = dict(base, method="shadowmap")
    for r in (256, 512, 1024, 2048) + ((4096,) if large else ()):
        out.append((f"shadowmap res={r}", {**sm, "resolution": r}))
    for p in (1, 2):
        out.append(
            (f"shadowmap res=1024 pcf={p}", {**sm, "resolution": 1024, "pcf": p})
        )
    out.append(
        ("shadowmap res=1024 density=2", {**sm, "resolution": 1024, "density": 2})
    )
    ssp = dict(base, method="screenspace")
    for n in (16, 64, 256):
        out.append((f"screenspace steps={n}", {**ssp, "steps": n}))
    out.append(("screenspace thickness=0.1", {**ssp, "thickness": 0.1}))
    out.append(("screenspace density=2", {**ssp, "density": 2}))
    return out


def psnr(a, b):
    mse = float(np.mean((a[..., :3] - b[..., :3]) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(1.0 / mse)


class Scene:
    """One scene's renders and the truth the settings are scored against."""

    def __init__(self, name, width, height, supersample):
        from reshadow.composite import zcomposite
        from reshadow.testing import load_scene
        from reshadow.testing.metrics import shadow_threshold
        from reshadow.testing.render import render
        from reshadow.testing.scene import EXAMPLE_SCENES

        scene = load_scene(EXAMPLE_SCENES / f"{name}.toml")
        self.name = name if width is None else f"{name}@{width}"
        kw = dict(width=width, height=height, supersample=supersample)
        t0 = time.perf_counter()
        self.full = render(scene, **kw)
        self.render_s = time.perf_counter() - t0
        self.a, self.b = (render(scene, layers=[n], **kw) for n in scene.layers)
        self.shape = self.full.shape
        self.size = f"{self.shape[1]}x{self.shape[0]}"
        self.base, _ = zcomposite(self.a.rgba, self.a.z, self.b.rgba, self.b.z)
        lights = self.full.lights
        self.soft = any(lt.is_area for lt in lights)
        self.tau = shadow_threshold(lights)
        self.opaque = self.full.rgba[..., 3] > 0.99
        sh = self.full.channels["shadow"]
        self.truth_frac = sh
        self.truth = (sh > self.tau) & self.opaque
        lit = np.ones(self.shape, bool)
        for im in (self.a, self.b):
            lit &= ~(im.channels["shadow"] > self.tau)
        self.lit = lit

    def score(self, a2, b2, out):
        """Scores of reshadowed layers `a2`, `b2` and their composite `out`."""
        # The composite's shadow channel: the nearer layer's, per pixel
        front = a2.z <= b2.z
        frac = np.where(front, a2.channels["shadow"], b2.channels["shadow"])
        return self.score_composite(out, frac)

    def score_composite(self, out, frac):
        """Scores of a composite's RGBA `out` and its shadow channel `frac`.

        `frac` None (a composite without one): the MAEs are NaN.
        """
        with np.errstate(invalid="ignore", divide="ignore"):
            dark = 1 - out[..., :3].sum(-1) / self.base[..., :3].sum(-1)
        ours = (np.nan_to_num(dark) > 0.5 * self.tau) & self.opaque
        t, o = self.truth & self.lit, ours & self.lit
        union = (t | o).sum()
        iou = float((t & o).sum() / union) if union else float("nan")
        if frac is None:
            nan = float("nan")
            return dict(iou=iou, psnr=psnr(out, self.full.rgba), mae=nan, mae_all=nan)
        region = self.opaque & ((frac > 0.01) | (self.truth_frac > 0.01))
        err = np.abs(frac - self.truth_frac)
        mae = float(err[region].mean()) if region.any() else 0.0
        return dict(
            iou=iou,
            psnr=psnr(out, self.full.rgba),
            mae=mae,
            mae_all=float(err[self.opaque].mean()),
        )


def run_setting(sc: Scene, knobs: dict, repeat: int, memory: bool):
    from reshadow.composite import zcomposite
    from reshadow.shadows import reshadow_pair

    shadow_t, total_t = [], []
    for _ in range(repeat):
        stats: dict = {}
        t0 = time.perf_counter()
        a2, b2 = reshadow_pair(sc.a, sc.b, stats=stats, **knobs)
        out, _ = zcomposite(a2.rgba, a2.z, b2.rgba, b2.z)
        total_t.append(time.perf_counter() - t0)
        shadow_t.append(stats["shadow_s"])
    row = dict(
        shadow_s=statistics.median(shadow_t),
        total_s=statistics.median(total_t),
        **sc.score(a2, b2, out),
    )
    row["options"] = " ".join(
        f"{k}={v}" for k, v in stats["settings"].to_dict().items() if v is not None
    )
    if memory:
        tracemalloc.start()
        a2, b2 = reshadow_pair(sc.a, sc.b, **knobs)
        zcomposite(a2.rgba, a2.z, b2.rgba, b2.z)
        row["peak_mb"] = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
    else:
        row["peak_mb"] = float("nan")
    return row


#: The presets run as whole commands (the reshadow command's --reshadow:quality)
COMMAND_PRESETS = ("thesis", "draft", "default", "final")


def run_commands(sc: Scene, rounds: int, tool: str, env: dict) -> dict:
    """Preset -> its whole command's times and scores, on scene `sc`'s layers.

    The layers are written once; each command and oiiotool's ``--zover`` run
    once untimed, then `rounds` interleaved rounds. ``ratio`` (with its
    quartiles) is the median over the rounds of the command's time over
    oiiotool's in the same round; the scores are those of the last run's
    output, read back.
    """
    from reshadow.io import read_depth_image, write_depth_image

    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        a, b = str(d / "A.exr"), str(d / "B.exr")
        write_depth_image(sc.a, a)
        write_depth_image(sc.b, b)
        rs = reshadow_cmd()
        cases = {"oiiotool": [tool, a, b, "--zover", "-o", str(d / "o.exr")]}
        for q in COMMAND_PRESETS:
            out = str(d / f"out_{q}.exr")
            cases[q] = [*rs, a, b, f"--reshadow:quality={q}", "--zcomposite", "-o", out]
        for cmd in cases.values():  # warm caches (files, compiled kernels)
            timed(cmd, env)
        times: dict[str, list[float]] = {k: [] for k in cases}
        for _ in range(rounds):
            for key, cmd in cases.items():
                times[key].append(timed(cmd, env))
        anchor = times["oiiotool"]
        rows = {}
        for q in COMMAND_PRESETS:
            q1, q2, q3 = quartiles(
                [t / o for t, o in zip(times[q], anchor, strict=True)]
            )
            img = read_depth_image(d / f"out_{q}.exr")
            scores = sc.score_composite(img.rgba, img.channels.get("shadow"))
            rows[q] = dict(
                command_s=statistics.median(times[q]),
                ratio=q2,
                ratio_q1=q1,
                ratio_q3=q3,
                oiiotool_s=statistics.median(anchor),
                **scores,
            )
    return rows


def raster_comparison(sc: Scene, resolution=1024):
    """Seconds of one light-view depth map of the caster: VTK vs. compiled."""
    from reshadow.shadows.backends.shadowmap import light_views, render_map
    from reshadow.surface import reconstruct

    mesh = reconstruct(sc.a.z, sc.a.camera, back="auto")
    light = sc.full.camera_lights()[0]
    (view,) = light_views(light.position, mesh.bounds, resolution)
    render_map(view, mesh)  # compile
    t0 = time.perf_counter()
    render_map(view, mesh)
    t_numba = time.perf_counter() - t0
    res = dict(triangles=len(mesh.faces), texels=view.zbuf.size, numba_s=t_numba)
    try:
        import pyvista as pv

        pv.OFF_SCREEN = True
        faces = np.hstack([np.full((len(mesh.faces), 1), 3), mesh.faces]).ravel()
        q = view.to_view(mesh.vertices)
        poly = pv.PolyData(q, faces)
        p = pv.Plotter(off_screen=True, window_size=(view.shape[1], view.shape[0]))
        p.add_mesh(poly, lighting=False)
        p.camera.position = (0.0, 0.0, 0.0)
        p.camera.focal_point = (0.0, 0.0, 1.0)
        p.camera.up = (0.0, -1.0, 0.0)
        p.camera.view_angle = float(
            np.degrees(2 * np.arctan(0.5 * view.shape[0] / view.fy))
        )
        t0 = time.perf_counter()
        p.show(auto_close=False)
        p.get_image_depth()
        res["vtk_first_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        p.render()
        p.get_image_depth()
        res["vtk_s"] = time.perf_counter() - t0
        res["vtk"] = p.ren_win.ReportCapabilities().split("\n")[0:3]
        p.close()
    except Exception as exc:  # noqa: BLE001 - report why VTK is unusable
        res["vtk_error"] = repr(exc)
    return res


def _read_rows(out=OUT):
    """The rows of the existing CSV, numbers as numbers (none without one)."""
    rows = []
    if not (out / "accuracy_vs_time.csv").exists():
        return rows
    with open(out / "accuracy_vs_time.csv", newline="") as f:
        for r in csv.DictReader(f):
            for k in ("shadow_s", "total_s", "iou", "psnr", "mae", "mae_all",
                      "peak_mb", "render_s"):  # fmt: skip
                r[k] = float(r[k])
            r["soft"] = r["soft"] == "True"
            rows.append(r)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--supersample", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--large-repeat", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="small scenes only")
    ap.add_argument("--large", action="store_true", help="add the 4K scene")
    ap.add_argument("--raster", action="store_true", help="VTK vs compiled raster")
    ap.add_argument("--no-memory", action="store_true")
    ap.add_argument("--scenes", nargs="*", help="scene names (default: all)")
    ap.add_argument(
        "--no-commands",
        action="store_true",
        help="skip the whole-command rows (reshadow and oiiotool as processes)",
    )
    ap.add_argument(
        "--command-repeat",
        type=int,
        default=None,
        help="interleaved rounds of the whole commands (default 5; --quick 3)",
    )
    ap.add_argument("--out", type=Path, default=OUT, help="where the outputs go")
    ap.add_argument("--replot", action="store_true", help="redraw the PNG from the CSV")
    ap.add_argument(
        "--update-presets",
        action="store_true",
        help="re-run only the presets (and the renders) and replace their rows "
        "in the existing CSV",
    )
    args = ap.parse_args(argv)
    args.command_repeat = args.command_repeat or (3 if args.quick else 5)
    out_dir = args.out
    from oiio_plugins._malloc import tune_allocator
    from oiio_plugins.cli import tune_process
    from reshadow.shadows.knobs import SettingsError
    from reshadow.shadows.settings import resolve

    # The reshadow command's process settings: one BLAS thread, and its
    # allocator (freed image-sized blocks reused, not faulted in afresh)
    tune_process()
    tune_allocator()

    jobs = [(n, args.width, None) for n in SMALL]
    if not args.quick:
        jobs.append((LARGE, None, None))
        if args.large:
            jobs.append((LARGE, 3840, 2160))
    if args.scenes:
        jobs = [j for j in jobs if j[0] in args.scenes]
    if args.replot:
        plot(_read_rows(out_dir), out_dir / "accuracy_vs_time.png")
        return 0
    tool = None if args.no_commands else oiiotool()
    if not args.no_commands and tool is None:
        raise SystemExit("oiiotool is not on PATH (--no-commands skips its rows)")
    env = bench_env()
    # Warm-up: compile every kernel once, outside the timings (--update-presets:
    # the presets' kernels)
    warm = Scene("ball_over_plane", 32, None, 1)
    failed: dict[str, str] = {}
    for setting, kn in settings(True, False):
        if args.update_presets and not setting.startswith("preset:"):
            continue
        try:
            run_setting(warm, kn, 1, False)
        except SettingsError as exc:
            failed[f"{warm.name} {setting}"] = str(exc)
    if not args.no_commands:
        run_setting(warm, {"quality": "thesis"}, 1, False)
    rows, scenes, raster, commands = [], [], None, {}
    out_dir.mkdir(parents=True, exist_ok=True)
    old = _read_rows(out_dir) if args.update_presets else []
    for name, w, h in jobs:
        t0 = time.perf_counter()
        sc = Scene(name, w, h, args.supersample)
        sc.name = name if w is None else f"{name}@{w}"
        if name == LARGE and w is None:
            sc.name = name
        scenes.append(sc)
        large = name == LARGE
        rep = args.large_repeat if large else args.repeat
        # Warm-up on this scene's sizes (the allocator's heap grows to them
        # over the first runs), untimed: the first setting timed is not the
        # one that pays for it
        run_setting(sc, {"quality": "draft"}, 2, False)
        for setting, kn in settings(sc.soft, large, args.supersample):
            if args.update_presets and not setting.startswith("preset:"):
                continue
            # Presets on the large scenes carry the bars: at least 5 repeats
            r_here = rep
            if setting.startswith("preset:"):
                r_here = max(args.repeat, 5) if large else args.repeat
            # Memory: presets and the methods' base rows (an untimed run each)
            mem = setting.startswith("preset:") or setting in (
                "raycast",
                "shadowmap res=1024",
                "screenspace steps=64",
            )
            try:
                row = run_setting(sc, kn, r_here, mem and not args.no_memory)
            except SettingsError as exc:
                # Refused by the library: listed in the report, not a row
                failed[f"{sc.name} {setting}"] = str(exc)
                print(f"{sc.name:18s} {setting:30s} failed: {exc}", flush=True)
                continue
            method = kn.get("method") or resolve(kn.get("quality")).method
            rows.append(dict(scene=sc.name, size=sc.size, setting=setting,
                             method=method, soft=sc.soft, render_s=sc.render_s,
                             **row))  # fmt: skip
            print(
                f"{sc.name:18s} {setting:30s} total {row['total_s']:7.3f}s "
                f"shadow {row['shadow_s']:7.3f}s IoU {row['iou']:.3f} "
                f"MAE {row['mae']:.4f}",
                flush=True,
            )
        if not args.no_commands:
            # The preset the sweep leaves out, in process, for the command's
            # row; then the whole commands
            r_here = max(args.repeat, 5) if large else args.repeat
            commands[(sc.name, "preset:thesis")] = run_setting(
                sc, {"quality": "thesis"}, r_here, not args.no_memory
            )
            for q, c in run_commands(sc, args.command_repeat, tool, env).items():
                commands[(sc.name, q)] = c
                print(
                    f"{sc.name:18s} command quality={q:23s} whole "
                    f"{c['command_s']:7.3f}s x oiiotool {c['ratio']:6.2f} "
                    f"IoU {c['iou']:.3f} MAE {c['mae']:.4f}",
                    flush=True,
                )
        if args.raster and large and raster is None:
            raster = raster_comparison(sc)
            print("raster", raster, flush=True)
        print(f"{sc.name}: {time.perf_counter() - t0:.0f} s", flush=True)
        # Partial outputs after each scene (--update-presets: the old rows,
        # with the presets measured now in place of theirs)
        out = rows
        if args.update_presets:
            new = {(r["scene"], r["setting"]): r for r in rows}
            out = [new.pop((r["scene"], r["setting"]), r) for r in old]
            out += list(new.values())
        with open(out_dir / "accuracy_vs_time.csv", "w", newline="") as f:
            wr = csv.DictWriter(f, fieldnames=list(out[0]))
            wr.writeheader()
            wr.writerows(out)
        plot(out, out_dir / "accuracy_vs_time.png")
        text = report(out, scenes, args, raster, commands, failed)
        (out_dir / "accuracy_vs_time.md").write_text(text)
    print((out_dir / "accuracy_vs_time.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
