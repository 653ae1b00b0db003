"""Whole-command timings as users run them, on renders of the example scenes.

    PYTHONPATH=. python examples/bench_interactive.py
        [--scenes yard_1080p,ball_over_plane] [--sizes 1920x1080,3840x2160]
        [--repeat 5] [--lights scene|point] [--work DIR]
        [--commands oiiotool,draft,plain] [--runstats draft|all|none]
        [--tree DIR ...]
    PYTHONPATH=. python examples/bench_interactive.py --quick   # 320x180, 1 round
    PYTHONPATH=. python examples/bench_interactive.py --scenes ball_over_plane \
        --lights point --repeat 3 --work ~/.cache/bench_interactive

The reference renderer writes, for each scene and size (``supersample=1``),
its two layers each alone (``A.exr``, ``B.exr``: ``yard_1080p``'s first two
layers, ``ball_over_plane``'s ball and plane) and the full render; they are
kept in ``--work DIR`` (default a temporary directory) and reused by the
next run with the same DIR: a 1920x1080 render takes about a minute, a
3840x2160 one four times that. ``--lights point`` renders the scene with
its non-dome lights only (the "one point light" command set: layers and
full render alike, so the shadow IoU scores against the scene the files
describe); by default the scene's own lights.

Then, as separate processes (start-up, reading, shadowing, compositing and
writing included), interleaved round by round (``--repeat N`` rounds, after
one warm-up run of each):

* ``oiiotool A B --zover -o C`` (the anchor)
* ``reshadow A B --zcomposite -o C``
* ``reshadow A B --reshadow:quality=draft --zcomposite -o C``
* ``reshadow A B --reshadow --zcomposite -o C`` (the plain command)
* ``reshadow A B --reshadow:quality=final --zcomposite -o C``
* ``reshadow A' B' --reshadow --zcomposite -o C`` on copies of A and B whose
  headers hold no light

and, asked for by ``--commands``, three of one input:

* ``reshadow A -o C`` (copy) and ``reshadow A --segment -o C`` (segment):
  the depth-edge segmentation's cost over the copy is the median of the
  rounds' differences. The copy hands the file's compressed chunks to the
  writer untouched; ``--segment`` must decompress every pixel and compress
  two more channels, so a third command does that reading and writing alone:
* ``oiiotool A --ch <A's channels>,segment.edge=0,segment.id=0 -o C``
  (addch): the same pixels read and the same channels written, with
  constant segment channels; ``--segment`` over it is the segmentation's
  own cost in a whole command

``--modifiers :knob=value...`` is appended to every ``--reshadow`` (a
knob against the default). ``--commands KEY,...`` times only those (keys:
oiiotool, zcomposite, draft, plain, final, nolights, copy, segment, addch;
by default all but the last three; oiiotool, the anchor, always runs).

Reported per command: the median wall time; the median (and quartiles) of
its time over oiiotool's *in the same round*, a paired ratio, steadier on a
shared machine than a ratio of medians; the peak resident memory of the
process (its ``ru_maxrss``, median over the rounds); and, for the
reshadowing commands, the shadow IoU of the composite's new shadows against
the full render's (scored as ``examples/plain_command_accuracy.py`` scores
the plain command) and the composite's PSNR against the full render
(``reshadow.testing.metrics``). One more
run of each reshadow command with ``--runstats`` gives where its time goes
(``--runstats KEY,...``: of those only; ``none``: of none).

``--tree DIR`` (repeatable) times every reshadow command of another
checkout too, in the same rounds, right after this checkout's: the same
hour's figures for two versions, a paired comparison that the machine's
drift from one hour to the next does not blur (``git worktree add DIR
REV``). Its Python packages come first on its commands' path; its compiled
module is its own where it has one built in place, else this checkout's,
taken only where the two checkouts' C sources are the same.

The table goes to ``examples/out/bench_interactive_<scene>_<size>.md``
(``--out DIR`` elsewhere) and is printed.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
from pathlib import Path

from benchutil import REPO, bench_env, oiiotool, quartiles, reshadow_cmd, run_child

HERE = Path(__file__).resolve().parent

#: Scene name -> the two layers composited (A first)
LAYERS = {"ball_over_plane": ("ball", "plane")}

#: The channels --segment adds, as oiiotool's --ch appends them (zeros)
_ADDCH = ("segment.edge", "segment.id")

#: Command key -> (label, reshadow arguments between the inputs and -o; None:
#: oiiotool's --zover), and whether it reads the copies without lights
COMMANDS = {
    "oiiotool": ("`oiiotool A B --zover -o C`", None, False),
    "zcomposite": ("`reshadow A B --zcomposite -o C`", ["--zcomposite"], False),
    "draft": (
        "`reshadow A B --reshadow:quality=draft --zcomposite -o C`",
        ["--reshadow:quality=draft", "--zcomposite"],
        False,
    ),
    "plain": (
        "`reshadow A B --reshadow --zcomposite -o C`",
        ["--reshadow", "--zcomposite"],
        False,
    ),
    "final": (
        "`reshadow A B --reshadow:quality=final --zcomposite -o C`",
        ["--reshadow:quality=final", "--zcomposite"],
        False,
    ),
    "nolights": (
        "`reshadow A' B' --reshadow --zcomposite -o C` (no lights in the headers)",
        ["--reshadow", "--zcomposite"],
        True,
    ),
    # One input: a plain copy, and the depth-edge segmentation on top of it
    "copy": ("`reshadow A -o C`", [], None),
    "segment": ("`reshadow A --segment -o C`", ["--segment"], None),
    # oiiotool reading A and writing it with --segment's two channels added
    "addch": (
        "`oiiotool A --ch ...,segment.edge=0,segment.id=0 -o C`",
        _ADDCH,
        None,
    ),
}

#: The commands run unless --commands says (copy, segment, addch: on request).
DEFAULT_COMMANDS = ("oiiotool", "zcomposite", "draft", "plain", "final", "nolights")


def render_inputs(name: str, width: int, height: int, cache: Path,
                  lights: str = "scene") -> Path:  # fmt: skip
    """The renders of scene `name` at width x height, in `cache` (kept).

    ``<cache>/<name>_<W>x<H>/`` (``..._nodome/`` for `lights` 'point': the
    scene without its dome lights): ``A.exr`` and ``B.exr`` (each layer
    alone) and ``full.exr``; a file already there is reused.
    """
    import dataclasses

    from reshadow.io import write_depth_image
    from reshadow.testing import load_scene
    from reshadow.testing.render import render
    from reshadow.testing.scene import EXAMPLE_SCENES

    scene = load_scene(EXAMPLE_SCENES / f"{name}.toml")
    suffix = ""
    if lights == "point":
        keep = [i for i, lt in enumerate(scene.lights) if lt.type != "dome"]
        scene = dataclasses.replace(
            scene,
            lights=[scene.lights[i] for i in keep],
            light_samples=tuple(scene.light_samples[i] for i in keep),
        )
        suffix = "_nodome"
    la, lb = LAYERS.get(name, tuple(scene.layers[:2]))
    d = cache / f"{name}_{width}x{height}{suffix}"
    d.mkdir(parents=True, exist_ok=True)
    kw = dict(width=width, height=height, supersample=1)
    for file, layers in (("A.exr", [la]), ("B.exr", [lb]), ("full.exr", None)):
        path = d / file
        if path.exists():
            continue
        print(f"  rendering {name} {width}x{height}{suffix} {file}", flush=True)
        img = (
            render(scene, **kw)
            if layers is None
            else render(scene, layers=layers, **kw)
        )
        write_depth_image(img, path)
    return d


def bench_inputs(renders: Path, work: Path) -> dict[str, Path]:
    """The files the commands read: A, B (the renders'), A0, B0 (no light)."""
    from reshadow.io import read_depth_image, write_depth_image

    work.mkdir(parents=True, exist_ok=True)
    paths = {}
    for key in ("A", "B"):
        img = read_depth_image(renders / f"{key}.exr")
        paths[key] = work / f"{key}.exr"
        write_depth_image(img, paths[key])
        img.lights = []
        paths[key + "0"] = work / f"{key}0.exr"
        write_depth_image(img, paths[key + "0"])
    return paths


def commands(
    paths: dict[str, Path],
    work: Path,
    tool: str,
    keys=tuple(COMMANDS),
    modifiers: str = "",
    *,
    rs: list[str] | None = None,
    suffix: str = "",
) -> dict[str, list[str]]:
    """Command key -> argv of `keys`; each writes ``<work>/C_<key><suffix>.exr``;
    `modifiers` (``:knob=value...``) appended to every ``--reshadow``; `rs`
    starts the reshadow commands (default :func:`benchutil.reshadow_cmd`)."""
    rs = reshadow_cmd() if rs is None else rs
    out = {}
    for key in keys:
        _, args, bare = COMMANDS[key]
        if args is not None and args is not _ADDCH and modifiers:
            args = [x + modifiers if x.startswith("--reshadow") else x for x in args]
        a, b = (
            (str(paths["A0"]), str(paths["B0"]))
            if bare
            else (str(paths["A"]), str(paths["B"]))
        )
        c = str(work / f"C_{key}{suffix}.exr")
        if args is _ADDCH:
            chans = [*_channel_names(a), *(f"{n}=0" for n in _ADDCH)]
            out[key] = [tool, a, "--ch", ",".join(chans), "-o", c]
        elif args is None:
            out[key] = [tool, a, b, "--zover", "-o", c]
        elif bare is None:  # one input
            out[key] = [*rs, a, *args, "-o", c]
        else:
            out[key] = [*rs, a, b, *args, "-o", c]
    return out


def _channel_names(path: str) -> list[str]:
    """The channel names of the file at `path`, in its order."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise SystemExit(f"{path}: {oiio.geterror()}")
    try:
        return list(inp.spec().channelnames)
    finally:
        inp.close()


def _reshadows(key: str) -> bool:
    """Whether command `key` runs reshadow (those a --tree runs too)."""
    return COMMANDS[key][1] is not None and COMMANDS[key][1] is not _ADDCH


def _native_sources(tree: Path) -> dict[str, bytes]:
    root = tree / "reshadow" / "_native"
    return {p.name: p.read_bytes() for p in sorted(root.glob("*")) if p.is_file()}


def tree_env(tree: Path) -> dict:
    """The environment of a --tree checkout's commands: its packages first,
    its compiled module or, of the same C sources, this checkout's."""
    tree = tree.resolve()
    if not (tree / "reshadow").is_dir() or not (tree / "oiio_plugins").is_dir():
        raise SystemExit(f"--tree {tree}: not a checkout of this project")
    first = [str(tree)]
    if not any(tree.glob("_reshadow_native*")):
        if _native_sources(tree) != _native_sources(REPO):
            raise SystemExit(
                f"--tree {tree}: no compiled module built there, and its C sources "
                "differ from this checkout's: build it in place first"
            )
        first.append(str(REPO))
    env = bench_env()
    env["PYTHONPATH"] = os.pathsep.join([*first, os.environ.get("PYTHONPATH", "")])
    # `python -m` (where no entry point is installed) would put the working
    # directory before PYTHONPATH: a run from this checkout's root would
    # import this checkout's packages, not the tree's
    env["PYTHONSAFEPATH"] = "1"
    return env


def scores_of(output: Path, renders: Path) -> tuple[float, float]:
    """(shadow IoU, PSNR) of a command's composite against the full render.

    The IoU as ``examples/plain_command_accuracy.py`` scores the plain command: the
    new shadows of the composite and of the full render against the plain
    composite of the layers (:func:`reshadow.testing.metrics.new_shadow_masks`);
    and the composite's PSNR against the full render
    (:func:`reshadow.testing.metrics.psnr`), how dark the shadows are.
    """
    from reshadow.composite import zcomposite
    from reshadow.io import read_depth_image
    from reshadow.testing.metrics import new_shadow_masks, psnr, shadow_iou

    a = read_depth_image(renders / "A.exr")
    b = read_depth_image(renders / "B.exr")
    full = read_depth_image(renders / "full.exr")
    base, _ = zcomposite(a.rgba, a.z, b.rgba, b.z)
    rgba = read_depth_image(output).rgba
    ours, truth = new_shadow_masks(full, (a, b), rgba, base)
    return shadow_iou(ours, truth), psnr(rgba, full.rgba)


def runstats(cmd: list[str], env: dict) -> str:
    """What ``--runstats`` prints for one run of `cmd` (launched as the others)."""
    return run_child([*cmd, "--runstats"], env, stdout=True)[2].strip()


def bench(name, width, height, args, tool, env) -> str:
    """Run one scene at one size; the Markdown it reports."""
    renders = render_inputs(name, width, height, args.work, args.lights)
    work = args.work / f"{name}_{width}x{height}_{args.lights}"
    paths = bench_inputs(renders, work)
    # (key, tree) -> (argv, env): tree None is this checkout; each --tree's
    # run of a command right after this checkout's, started the same way
    # (its environment puts the tree's packages first)
    mine = commands(paths, work, tool, args.commands, args.modifiers)
    reshadowing = [k for k in args.commands if _reshadows(k)]
    theirs = [
        commands(paths, work, tool, reshadowing, args.modifiers, suffix=f"_tree{i + 1}")
        for i in range(len(args.tree))
    ]
    cases = {}
    for key, cmd in mine.items():
        cases[(key, None)] = (cmd, env)
        for i, more in enumerate(theirs):
            if key in more:
                cases[(key, i)] = (more[key], args.tree_envs[i])
    for cmd, e in cases.values():  # warm caches (files, bytecode)
        run_child(cmd, e)
    times: dict[tuple, list[float]] = {k: [] for k in cases}
    rss: dict[tuple, list[int]] = {k: [] for k in cases}
    for r in range(args.repeat):
        for case, (cmd, e) in cases.items():
            dt, peak, _ = run_child(cmd, e)
            times[case].append(dt)
            if peak is not None:
                rss[case].append(peak)
        print(f"  {name} {width}x{height}: round {r + 1}/{args.repeat}", flush=True)
    stats = {k: runstats(cmd, env) for k, cmd in mine.items() if k in args.runstats}
    anchor = times[("oiiotool", None)]
    lights = "without its dome" if args.lights == "point" else "its own lights"
    lines = [
        f"`python examples/bench_interactive.py`: {name}, {width}x{height} "
        f"(reference renderer, supersample=1; the scene {lights}), "
        f"{args.repeat} interleaved rounds"
        + (f", --reshadow{args.modifiers}" if args.modifiers else ""),
        "",
        "| command | whole (median s) | × oiiotool (median, quartiles) "
        "| peak memory | shadow IoU | PSNR |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for (key, tree), values in times.items():
        label, cmd_args, bare = COMMANDS[key]
        if args.tree and _reshadows(key):
            label += " (this checkout)" if tree is None else f" ({args.tree[tree]})"
        q1, q2, q3 = quartiles([v / a for v, a in zip(values, anchor, strict=True)])
        mem = (f"{statistics.median(rss[(key, tree)]) / 2**20:.0f} MB"
               if rss[(key, tree)] else "—")  # fmt: skip
        lit = cmd_args is not None and bare is False
        if lit and any(x.startswith("--reshadow") for x in cmd_args):
            suffix = "" if tree is None else f"_tree{tree + 1}"
            iou, db = scores_of(work / f"C_{key}{suffix}.exr", renders)
            iou_text = f"{iou:.3f} | {db:.2f} dB"
        else:
            iou_text = "— | —"
        lines.append(
            f"| {label} | {statistics.median(values):.3f} | {q2:.2f} "
            f"({q1:.2f}–{q3:.2f}) | {mem} | {iou_text} |"
        )
    for tree in [None, *range(len(args.tree))]:
        who = str(args.tree[tree]) if tree is not None else ""
        lines += _segment_gaps(times, tree, who or ("this checkout" * bool(args.tree)))
    lines += [
        "",
        f"oiiotool's median: {statistics.median(anchor):.3f} s; machine: "
        f"{os.cpu_count()} CPUs ({platform.system()} {platform.machine()}).",
        "",
    ]
    if stats:
        lines += ["`--runstats` of one run of each command below:", ""]
    for key, text in stats.items():
        lines += [COMMANDS[key][0], "", "```", text, "```", ""]
    return "\n".join(lines).rstrip() + "\n"


def _segment_gaps(times: dict, tree, name: str) -> list[str]:
    """The lines giving --segment's time over the copy and over addch."""
    seg = times.get(("segment", tree))
    if seg is None:
        return []
    who = f" ({name})" if name else ""
    out = []
    addch = "oiiotool's same reading and writing (addch)"
    for key, what in (("copy", "the copy"), ("addch", addch)):
        other = times.get((key, tree)) or times.get((key, None))
        if other is None:
            continue
        _, gap, _ = quartiles([s - c for s, c in zip(seg, other, strict=True)])
        out += ["", f"`--segment`{who} over {what}: {gap:.3f} s (median of the "
                    "rounds' differences)."]  # fmt: skip
    return out


def _size(text: str) -> tuple[int, int]:
    w, h = (int(v) for v in text.lower().split("x"))
    return w, h


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="yard_1080p,ball_over_plane")
    ap.add_argument("--sizes", "--size", default=None, help="default 1920x1080")
    ap.add_argument("--repeat", type=int, default=None, help="default 5")
    ap.add_argument("--lights", choices=("scene", "point"), default="scene")
    ap.add_argument(
        "--modifiers", default="", help="appended to every --reshadow (:knob=value)"
    )
    ap.add_argument("--work", type=Path, default=None, help="cache of the renders")
    ap.add_argument("--out", type=Path, default=HERE / "out")
    ap.add_argument(
        "--quick", action="store_true", help="320x180 and 1 round unless given"
    )
    ap.add_argument(
        "--commands",
        default=",".join(DEFAULT_COMMANDS),
        help="command keys to time, comma-separated (oiiotool always runs)",
    )
    ap.add_argument(
        "--tree",
        action="append",
        default=[],
        type=Path,
        help="another checkout whose reshadow commands run too, in the same "
        "rounds (repeatable)",
    )
    ap.add_argument(
        "--runstats",
        default="all",
        help="reshadow command keys to run once more with --runstats "
        "(all, none, or keys)",
    )
    args = ap.parse_args(argv)
    keys = [k for k in args.commands.split(",") if k]
    unknown = sorted(set(keys) - set(COMMANDS))
    if unknown:
        ap.error(f"unknown --commands {unknown}; known: {', '.join(COMMANDS)}")
    args.commands = [
        "oiiotool",
        *(k for k in COMMANDS if k in keys and k != "oiiotool"),
    ]
    if args.runstats == "all":
        args.runstats = set(args.commands) - {"oiiotool", "addch"}
    elif args.runstats == "none":
        args.runstats = set()
    else:
        args.runstats = set(args.runstats.split(","))
        unknown = sorted(args.runstats - set(args.commands) - {""})
        if unknown:
            ap.error(f"--runstats {unknown} not among the commands timed")
        args.runstats -= {"oiiotool", "addch", ""}
    args.sizes = args.sizes or ("320x180" if args.quick else "1920x1080")
    args.repeat = args.repeat or (1 if args.quick else 5)
    tool = oiiotool()
    if tool is None:
        raise SystemExit("oiiotool is not on PATH")
    args.tree_envs = [tree_env(t) for t in args.tree]
    env = bench_env()
    with tempfile.TemporaryDirectory() as tmp:
        if args.work is None:
            args.work = Path(tmp)
        args.work = args.work.resolve()
        args.out.mkdir(parents=True, exist_ok=True)
        for size in args.sizes.split(","):
            width, height = _size(size)
            for name in args.scenes.split(","):
                text = bench(name, width, height, args, tool, env)
                path = args.out / f"bench_interactive_{name}_{width}x{height}.md"
                path.write_text(text)
                print(text, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
