"""examples/plane_agreement.py: the plane caster against its whole mesh's
heightfield on a reshadow's own rays."""

from __future__ import annotations

import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "examples"))

import plane_agreement  # noqa: E402


def test_the_yards_ground_answers_as_its_mesh(tmp_path, capsys):
    # 400 x 300: the ground's depth pixels are over DEFER_MIN_PIXELS, so it
    # is deferred and cast as its plane
    assert (
        plane_agreement.main(
            ["--scenes", "yard_1080p", "--size", "400x300", "--work", str(tmp_path)]
        )
        == 0
    )
    row = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("| yard")]
    casters, rays, differ = re.findall(r"\|\s*([\d,]+)\s*", row[0])[-3:]
    assert int(casters) == 1
    assert int(rays.replace(",", "")) > 10_000
    assert int(differ.replace(",", "")) == 0
