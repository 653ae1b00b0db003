"""examples/bench_interactive.py --quick: every command timed and scored."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "examples" / "bench_interactive.py"

#: Each command's row starts with its label (the script's COMMANDS)
COMMANDS = (
    "`oiiotool A B --zover -o C`",
    "`reshadow A B --zcomposite -o C`",
    "`reshadow A B --reshadow:quality=draft --zcomposite -o C`",
    "`reshadow A B --reshadow --zcomposite -o C`",
    "`reshadow A B --reshadow:quality=final --zcomposite -o C`",
    "`reshadow A' B' --reshadow --zcomposite -o C`",
)
RESHADOWING = COMMANDS[2:]


def _oiiotool() -> str | None:
    return shutil.which("oiiotool") or shutil.which(
        "oiiotool", path=str(Path(sys.executable).parent)
    )


@pytest.mark.slow
@pytest.mark.skipif(_oiiotool() is None, reason="oiiotool is not installed")
def test_quick_run_writes_every_row_with_ious_in_0_1(tmp_path):
    out = tmp_path / "out"
    cmd = [sys.executable, str(SCRIPT), "--quick", "--sizes", "96x54"]
    cmd += ["--scenes", "ball_over_plane", "--lights", "point"]
    cmd += ["--work", str(tmp_path / "work"), "--out", str(out)]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    table = (out / "bench_interactive_ball_over_plane_96x54.md").read_text()
    assert table in proc.stdout  # printed as written
    rows = [line for line in table.splitlines() if line.startswith("| `")]
    assert len(rows) == len(COMMANDS)
    for label, row in zip(COMMANDS, rows, strict=True):
        assert row.startswith(f"| {label}"), (label, row)
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert len(cells) == 5
        assert float(cells[1]) > 0
        assert re.fullmatch(r"\d+\.\d\d \(\d+\.\d\d–\d+\.\d\d\)", cells[2])
        iou = cells[4]
        if label in RESHADOWING:
            assert 0.0 <= float(iou) <= 1.0, row
        else:
            assert iou == "—"
    assert "oiiotool's median:" in table
    assert table.count("reshadow runtime statistics:") == len(COMMANDS) - 1
