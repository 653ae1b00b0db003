"""examples/accuracy_vs_time.py --quick: the presets' whole-command rows."""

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
SCRIPT = REPO / "examples" / "accuracy_vs_time.py"
sys.path.insert(0, str(REPO / "examples"))

from benchutil import oiiotool  # noqa: E402

PRESETS = ("thesis", "draft", "default", "final")
NUMBER = r"\d+\.\d+"


@pytest.mark.slow
@pytest.mark.skipif(oiiotool() is None, reason="oiiotool is not installed")
def test_quick_presets_have_whole_command_and_in_process_rows(tmp_path):
    cmd = [sys.executable, str(SCRIPT), "--quick", "--update-presets"]
    cmd += ["--scenes", "soft_light", "--width", "24", "--repeat", "1"]
    cmd += ["--command-repeat", "1", "--no-memory", "--out", str(tmp_path)]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, env=_ENV)
    assert proc.returncode == 0, proc.stderr
    text = (tmp_path / "accuracy_vs_time.md").read_text()
    head = next(line for line in text.splitlines() if "whole command (s)" in line)
    names = [c.strip() for c in head.strip("|").split("|")]
    assert names[:10] == [
        "scene", "size", "preset", "whole command (s)", "× oiiotool",
        "in process (s)", "shadow IoU: command", "shadow IoU: in process",
        "soft-shadow MAE: command", "soft-shadow MAE: in process",
    ]  # fmt: skip
    rows = [
        [c.strip() for c in line.strip("|").split("|")]
        for line in text.splitlines()
        if line.startswith("| soft_light@24 | 24x18 |")
    ]
    presets = [r for r in rows if len(r) == len(names)]
    assert [r[2] for r in presets] == list(PRESETS)
    for r in presets:
        cell = dict(zip(names, r, strict=True))
        assert float(cell["whole command (s)"]) > 0, r
        assert re.fullmatch(rf"{NUMBER} \({NUMBER}–{NUMBER}\)", cell["× oiiotool"])
        assert float(cell["in process (s)"]) > 0, r
        for kind in ("command", "in process"):
            assert 0.0 <= float(cell[f"shadow IoU: {kind}"]) <= 1.0, r
            assert 0.0 <= float(cell[f"soft-shadow MAE: {kind}"]) <= 1.0, r
    assert "oiiotool's median: soft_light@24" in text


def test_no_commands_leaves_the_command_columns_out(tmp_path):
    cmd = [sys.executable, str(SCRIPT), "--quick", "--update-presets"]
    cmd += ["--scenes", "soft_light", "--width", "16", "--repeat", "1"]
    cmd += ["--no-commands", "--no-memory", "--out", str(tmp_path)]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, env=_ENV)
    assert proc.returncode == 0, proc.stderr
    text = (tmp_path / "accuracy_vs_time.md").read_text()
    assert "whole command (s)" not in text and "| in process (s) |" in text
    rows = [line for line in text.splitlines() if line.startswith("| soft_light@16")]
    assert {line.split("|")[3].strip() for line in rows} >= {"draft", "final"}
