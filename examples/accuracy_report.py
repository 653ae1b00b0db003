"""The report of examples/accuracy_vs_time.py: the Pareto front, the plot
(one panel per scene) and the Markdown tables."""

from __future__ import annotations

import numpy as np


def error_of(r):
    """The plotted error: 1 - IoU (hard shadows) or the MAE (soft)."""
    return r["mae"] if r["soft"] else 1.0 - r["iou"]


def pareto(rows):
    """Rows on the front: no other row is both faster and more accurate."""
    pts = sorted(rows, key=lambda r: (r["total_s"], error_of(r)))
    front, best = [], np.inf
    for r in pts:
        e = error_of(r)
        if np.isfinite(e) and e < best:
            front.append(r)
            best = e
    return front


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

    scenes = list(dict.fromkeys(r["scene"] for r in rows))
    n = len(scenes)
    cols = min(4, n)
    nrow = -(-n // cols)
    fig, axes = plt.subplots(
        nrow, cols, figsize=(4.2 * cols, 3.6 * nrow), squeeze=False
    )
    colour = {
        "raycast": "tab:blue",
        "shadowmap": "tab:orange",
        "screenspace": "tab:green",
    }
    for ax, sc in zip(axes.ravel(), scenes, strict=False):
        rs = [r for r in rows if r["scene"] == sc and np.isfinite(error_of(r))]
        floor = 1e-4
        for m, c in colour.items():
            sel = [r for r in rs if r["method"] == m]
            ax.scatter(
                [r["total_s"] for r in sel],
                [max(error_of(r), floor) for r in sel],
                s=18, c=c, label=m, alpha=0.7,
            )  # fmt: skip
        fr = pareto(rs)
        ax.plot(
            [r["total_s"] for r in fr], [max(error_of(r), floor) for r in fr],
            "k-", lw=1.2, label="front",
        )  # fmt: skip
        for r in rs:
            if r["setting"].startswith("preset:"):
                ax.annotate(
                    r["setting"][7:], (r["total_s"], max(error_of(r), floor)),
                    textcoords="offset points", xytext=(4, 4), fontsize=7,
                )  # fmt: skip
                ax.scatter([r["total_s"]], [max(error_of(r), floor)], s=60,
                           facecolors="none", edgecolors="k")  # fmt: skip
        ax.set_xscale("log")
        ax.set_yscale("log")
        # Plain numbers on the major ticks, none on the minor ones (they
        # overlap on axes that span less than a decade)
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            axis.set_major_formatter(FormatStrFormatter("%g"))
            axis.set_minor_formatter(NullFormatter())
        soft = rs and rs[0]["soft"]
        ax.set_title(f"{sc} ({rs[0]['size'] if rs else ''})", fontsize=9)
        ax.set_xlabel("reshadow + composite time (s)", fontsize=8)
        ax.set_ylabel("shadow-fraction MAE" if soft else "1 - shadow IoU", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, which="both", alpha=0.2)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=7)
    fig.suptitle(
        "Shadow error vs. time per setting (front: black line; presets circled)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fmt(x, nd=3):
    if isinstance(x, float):
        if np.isnan(x):
            return "n/a"
        return f"{x:.{nd}f}"
    return str(x)


def report(rows, scenes, args, raster, commands=None, failed=None):
    """The Markdown report.

    `commands`: (scene, preset) -> :func:`run_commands`' row, and
    (scene, "preset:thesis") -> the thesis preset's in-process row.
    `failed`: "scene setting" -> why the library refused it.
    """
    from reshadow.shadows.knobs import PRESETS

    commands = commands or {}
    by = {(r["scene"], r["setting"]): r for r in rows}
    inproc = {**by, **{k: v for k, v in commands.items() if k[1].startswith("preset:")}}
    lines = [
        "# Shadow accuracy vs. time",
        "",
        f"`python examples/accuracy_vs_time.py{' --large' if args.large else ''}`"
        f" (small scenes at {args.width} px wide; render supersampling "
        f"{args.supersample}x{args.supersample}; times: median of {args.repeat}"
        f" runs ({args.large_repeat} for the large scenes, the presets there"
        f" {max(args.repeat, 5)}), in-process after two untimed runs per"
        " scene, with the reshadow command's allocator settings, on this"
        " machine's shared CPUs). Error: 1 - shadow IoU of the new"
        " shadows; soft scenes: mean |shadow fraction - full render's|"
        " over the pixels either shadows. Memory: tracemalloc peak (numpy"
        " and Python allocations; Embree's BVH and numba buffers not counted).",
        "",
        "## Presets",
        "",
        "| preset | knobs |",
        "|---|---|",
    ]
    for q, p in PRESETS.items():
        lines.append(f"| {q} | {', '.join(f'{k}={v}' for k, v in p.items())} |")
    if commands:
        lines += [
            "",
            "*Whole command*: `reshadow A.exr B.exr --reshadow:quality=Q"
            " --zcomposite -o out.exr` as its own process (start-up, reading,"
            " shadowing, compositing, writing), median of"
            f" {args.command_repeat} rounds interleaved with `oiiotool A.exr"
            " B.exr --zover -o o.exr`; *× oiiotool*: median (quartiles) of the"
            " per-round ratios; its IoU and MAE: of the output EXR read back."
            " *In process*: the whole path (reshadow + filter + apply + depth"
            " composite) timed inside this process, as in every other table;"
            " its IoU, MAE, shadow stage, PSNR and peak memory are of that path.",
        ]
    lines += [""]
    head = "| scene | size | preset |"
    rule = "|---|---|---|"
    if commands:
        head += (
            " whole command (s) | × oiiotool | in process (s) |"
            " shadow IoU: command | shadow IoU: in process |"
            " soft-shadow MAE: command | soft-shadow MAE: in process |"
        )
        rule += "---:|---:|---:|---:|---:|---:|---:|"
    else:
        head += " in process (s) | shadow IoU | soft-shadow MAE |"
        rule += "---:|---:|---:|"
    head += (
        " shadow s (in process) | PSNR dB (in process) | peak MB (in process) |"
        " full render s | render / in process |"
    )
    rule += "---:|---:|---:|---:|---:|"
    lines += [head, rule]
    for sc in scenes:
        for q in PRESETS:
            r = inproc.get((sc.name, f"preset:{q}"))
            c = commands.get((sc.name, q))
            if r is None and c is None:
                continue
            r = r or dict.fromkeys(
                ("shadow_s", "total_s", "iou", "mae", "psnr", "peak_mb"), float("nan")
            )
            cells = [sc.name, sc.size, q]
            if commands:
                if c is None:
                    cells += ["n/a", "n/a"]
                else:
                    cells += [
                        fmt(c["command_s"]),
                        f"{c['ratio']:.2f} ({c['ratio_q1']:.2f}–{c['ratio_q3']:.2f})",
                    ]
                nan = float("nan")
                cells += [
                    fmt(r["total_s"]),
                    fmt(c["iou"] if c else nan),
                    fmt(r["iou"]),
                    fmt(c["mae"] if c else nan, 4),
                    fmt(r["mae"], 4),
                ]
            else:
                cells += [fmt(r["total_s"]), fmt(r["iou"]), fmt(r["mae"], 4)]
            cells += [
                fmt(r["shadow_s"]),
                fmt(r["psnr"], 2),
                fmt(r["peak_mb"], 0),
                fmt(sc.render_s, 2),
                fmt(sc.render_s / r["total_s"], 1),
            ]
            lines.append("| " + " | ".join(cells) + " |")
    if commands:
        anchors = {
            k[0]: v["oiiotool_s"] for k, v in commands.items() if "oiiotool_s" in v
        }
        lines += [
            "",
            "oiiotool's median: "
            + ", ".join(f"{n} {t:.3f} s" for n, t in anchors.items())
            + ".",
        ]
    lines += ["", "## Bars", ""]
    for sc in scenes:
        d, f = by.get((sc.name, "preset:draft")), by.get((sc.name, "preset:final"))
        if d is None or f is None:
            continue
        lines.append(
            f"* {sc.name}: final / draft time = {f['total_s'] / d['total_s']:.1f}x "
            f"(shadow stage {f['shadow_s'] / d['shadow_s']:.1f}x); final IoU "
            f"{fmt(f['iou'])}, MAE {fmt(f['mae'])}; full render "
            f"{sc.render_s:.2f} s = {sc.render_s / f['total_s']:.1f}x final, "
            f"{sc.render_s / d['total_s']:.1f}x draft"
        )
        same = by.get((sc.name, f"raycast ss={args.supersample}"))
        if same is not None:
            lines.append(
                f"  * like for like (exact rays, {args.supersample}x"
                f"{args.supersample} receivers as the render's supersampling): "
                f"{same['total_s']:.2f} s, re-rendering is "
                f"{sc.render_s / same['total_s']:.1f}x slower"
            )
    lines += [
        "",
        "## Screen-space failures (measured)",
        "",
        "| scene | raycast IoU | screenspace steps=64 IoU | thickness=0.1 IoU |",
        "|---|---|---|---|",
    ]
    for sc in scenes:
        r0 = by.get((sc.name, "raycast"))
        r1 = by.get((sc.name, "screenspace steps=64"))
        r2 = by.get((sc.name, "screenspace thickness=0.1"))
        if r0 and r1 and r2:
            ious = " | ".join(fmt(r["iou"]) for r in (r0, r1, r2))
            lines.append(f"| {sc.name} | {ious} |")
    if failed:
        lines += ["", "## Settings that raised (no row)", ""]
        lines += [f"* {k}: {v}" for k, v in failed.items()]
    if raster:
        lines += ["", "## Rasterizer", "", "```", repr(raster), "```"]
    lines += [
        "",
        "## Every setting",
        "",
        "| scene | setting | front | shadow s | total s | IoU | MAE | PSNR | peak MB |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    fronts = {
        name: {id(r) for r in pareto([x for x in rows if x["scene"] == name])}
        for name in {r["scene"] for r in rows}
    }
    for r in rows:
        star = "*" if id(r) in fronts[r["scene"]] else ""
        lines.append(
            f"| {r['scene']} | {r['setting']} | {star} | {fmt(r['shadow_s'])} | "
            f"{fmt(r['total_s'])} | {fmt(r['iou'])} | {fmt(r['mae'])} | "
            f"{fmt(r['psnr'], 2)} | {fmt(r['peak_mb'], 0)} |"
        )
    return "\n".join(lines) + "\n"
