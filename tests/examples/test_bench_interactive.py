"""examples/bench_interactive.py --quick: the commands asked for timed and scored."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

#: The checkout first on the path: the script then runs this tree's package,
#: not an installed copy (which has no examples/scenes beside it)
_ENV = dict(os.environ, PYTHONPATH=os.pathsep.join(
    [str(REPO), os.environ.get("PYTHONPATH", "")]))  # fmt: skip
SCRIPT = REPO / "examples" / "bench_interactive.py"
sys.path.insert(0, str(REPO / "examples"))

from benchutil import oiiotool  # noqa: E402

#: The commands timed (keys of the script's COMMANDS) and their rows' labels:
#: the anchor, one reshadowing command reading the lights, the one that
#: reads files without lights (no shadow to score), and the one-input copy,
#: segmentation and oiiotool's reading and writing of segmentation's channels
COMMANDS = {
    "oiiotool": "`oiiotool A B --zover -o C`",
    "draft": "`reshadow A B --reshadow:quality=draft --zcomposite -o C`",
    "nolights": "`reshadow A' B' --reshadow --zcomposite -o C`",
    "copy": "`reshadow A -o C`",
    "segment": "`reshadow A --segment -o C`",
    "addch": "`oiiotool A --ch ...,segment.edge=0,segment.id=0 -o C`",
}
RESHADOWING = ("draft",)


@pytest.mark.slow
@pytest.mark.skipif(oiiotool() is None, reason="oiiotool is not installed")
def test_quick_run_writes_each_row_asked_for_with_ious_in_0_1(tmp_path):
    # --modifiers reach the reshadow commands (named in the table's title)
    out = tmp_path / "out"
    cmd = [sys.executable, str(SCRIPT), "--quick", "--sizes", "64x36"]
    cmd += ["--scenes", "ball_over_plane", "--lights", "point"]
    cmd += ["--commands", ",".join(COMMANDS), "--runstats", "draft"]
    cmd += ["--work", str(tmp_path / "work"), "--out", str(out)]
    cmd += ["--modifiers", ":samples=2"]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, env=_ENV)
    assert proc.returncode == 0, proc.stderr
    table = (out / "bench_interactive_ball_over_plane_64x36.md").read_text()
    assert table in proc.stdout  # printed as written
    rows = [line for line in table.splitlines() if line.startswith("| `")]
    assert len(rows) == len(COMMANDS)
    for (key, label), row in zip(COMMANDS.items(), rows, strict=True):
        assert row.startswith(f"| {label}"), (label, row)
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert len(cells) == 6
        assert float(cells[1]) > 0
        assert re.fullmatch(r"\d+\.\d\d \(\d+\.\d\d–\d+\.\d\d\)", cells[2])
        assert re.fullmatch(r"\d+ MB", cells[3]), row
        iou, db = cells[4], cells[5]
        if key in RESHADOWING:
            assert 0.0 <= float(iou) <= 1.0, row
            assert re.fullmatch(r"\d+\.\d\d dB", db) and float(db[:-3]) > 10, row
        else:
            assert iou == db == "—"
    assert "oiiotool's median:" in table
    assert "interleaved rounds, --reshadow:samples=2" in table.splitlines()[0]
    assert re.search(r"`--segment` over the copy: -?\d+\.\d{3} s", table)
    assert re.search(r"reading and writing \(addch\): -?\d+\.\d{3} s", table)
    # addch wrote the segment's channels, after A's own
    import OpenImageIO as oiio

    work = tmp_path / "work" / "ball_over_plane_64x36_point"
    names = oiio.ImageBuf(str(work / "C_addch.exr")).spec().channelnames
    seg = oiio.ImageBuf(str(work / "C_segment.exr")).spec().channelnames
    assert sorted(names) == sorted(seg)
    # One --runstats block, of the command asked for
    assert table.count("reshadow runtime statistics:") == 1
    block = table.split("`--runstats` of one run")[1]
    assert COMMANDS["draft"] in block and COMMANDS["nolights"] not in block


def test_unknown_command_key_is_refused():
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--commands", "oiiotool,nope"],
        cwd=REPO, capture_output=True, text=True, env=_ENV,
    )  # fmt: skip
    assert proc.returncode == 2
    assert "nope" in proc.stderr


@pytest.mark.slow
@pytest.mark.skipif(oiiotool() is None, reason="oiiotool is not installed")
def test_a_tree_runs_each_reshadow_command_in_the_same_rounds(tmp_path):
    # This checkout given again as --tree: each reshadow command has a row
    # of each, oiiotool's commands one; --segment's gaps for each
    out = tmp_path / "out"
    cmd = [sys.executable, str(SCRIPT), "--quick", "--sizes", "64x36"]
    cmd += ["--scenes", "ball_over_plane", "--lights", "point", "--runstats", "none"]
    cmd += ["--commands", "oiiotool,draft,copy,segment,addch", "--tree", str(REPO)]
    cmd += ["--work", str(tmp_path / "work"), "--out", str(out)]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, env=_ENV)
    assert proc.returncode == 0, proc.stderr
    table = (out / "bench_interactive_ball_over_plane_64x36.md").read_text()
    rows = [line for line in table.splitlines() if line.startswith("| `")]
    labels = [row.split(" | ")[0] for row in rows]
    assert len(rows) == 8, labels  # oiiotool, addch once; draft, copy, segment twice
    for key in ("draft", "copy", "segment"):
        mine = [lb for lb in labels if lb.startswith(f"| {COMMANDS[key]}")]
        assert len(mine) == 2 and mine[0].endswith("(this checkout)"), mine
        assert mine[1].endswith(f"({REPO})"), mine
    draft = [r for r in rows if r.startswith(f"| {COMMANDS['draft']}")]
    assert all(0.0 <= float(r.split("|")[5]) <= 1.0 for r in draft)
    assert table.count("over the copy:") == 2
    assert table.count("(addch):") == 2


def test_a_tree_that_is_not_a_checkout_or_lacks_its_module_is_refused(tmp_path):
    run = [sys.executable, str(SCRIPT), "--quick", "--tree"]
    proc = subprocess.run([*run, str(tmp_path)], cwd=REPO, capture_output=True,
                          text=True, env=_ENV)  # fmt: skip
    assert proc.returncode != 0 and "not a checkout" in proc.stderr
    for d in ("reshadow/_native", "oiio_plugins"):
        (tmp_path / d).mkdir(parents=True)
    (tmp_path / "reshadow/_native/module.c").write_text("/* another version */\n")
    proc = subprocess.run([*run, str(tmp_path)], cwd=REPO, capture_output=True,
                          text=True, env=_ENV)  # fmt: skip
    assert proc.returncode != 0 and "C sources differ" in proc.stderr


@pytest.mark.skipif(oiiotool() is None, reason="oiiotool is not installed")
def test_a_trees_commands_run_its_own_packages_from_this_checkouts_root(tmp_path):
    # A tree whose command line only leaves a mark beside its output: run
    # from this checkout's root, where `python -m` would put the working
    # directory (this checkout) before the tree's packages
    import shutil

    tree = tmp_path / "tree"
    shutil.copytree(REPO / "reshadow" / "_native", tree / "reshadow" / "_native")
    (tree / "oiio_plugins").mkdir()
    (tree / "oiio_plugins" / "__init__.py").write_text("")
    body = "import sys\nopen(sys.argv[-1] + '.tree', 'w').close()\nsys.exit(0)\n"
    (tree / "oiio_plugins" / "__main__.py").write_text(body)
    (tree / "oiio_plugins" / "cli.py").write_text(
        "def console_main():\n    import runpy\n"
        "    runpy.run_module('oiio_plugins.__main__', run_name='__main__')\n"
    )
    work = tmp_path / "work"
    cmd = [sys.executable, str(SCRIPT), "--quick", "--sizes", "48x27"]
    cmd += ["--scenes", "ball_over_plane", "--lights", "point", "--runstats", "none"]
    cmd += ["--commands", "oiiotool,copy", "--tree", str(tree)]
    cmd += ["--work", str(work), "--out", str(tmp_path / "out")]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, env=_ENV)
    assert proc.returncode == 0, proc.stderr
    marks = list(work.rglob("C_copy_tree1.exr.tree"))
    assert len(marks) == 1, sorted(p.name for p in work.rglob("*"))
    assert not list(work.rglob("C_copy.exr.tree"))  # this checkout's own copy
