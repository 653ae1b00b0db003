"""8K reshadowing within a stated memory budget, against the same scene at 1080p.

Renders ball_over_plane's layers and full scene at 1080p and at 8K
(7680x4320, no supersampling), reshadows + composites both with the caster
reconstructed from every 2nd pixel at 8K (``density=2``: the BVH of a 4K
caster, 33 M triangles, the budget below), and reports time, peak resident
memory and the shadow IoU of each against its own full render.

    python examples/bench_8k.py [--density 2]
"""

from __future__ import annotations

import argparse
import resource
import time


def _peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run(width, height, density):
    """One size: render, reshadow + composite, measure."""
    from reshadow.composite import zcomposite
    from reshadow.shadows import reshadow_pair
    from reshadow.testing import default_scene
    from reshadow.testing.metrics import new_shadow_masks, shadow_iou
    from reshadow.testing.render import render

    scene = default_scene()
    kw = dict(width=width, height=height, supersample=1)
    ball = render(scene, layers=["ball"], **kw)
    plane = render(scene, layers=["plane"], **kw)
    full = render(scene, **kw)
    t0 = time.perf_counter()
    b2, p2 = reshadow_pair(ball, plane, density=density, filter="box")
    rgba, _ = zcomposite(b2.rgba, b2.z, p2.rgba, p2.z)
    seconds = time.perf_counter() - t0
    plain, _ = zcomposite(ball.rgba, ball.z, plane.rgba, plane.z)
    ours, truth = new_shadow_masks(full, (ball, plane), rgba, plain)
    return seconds, shadow_iou(ours, truth), _peak_mib()


def main(argv=None) -> int:
    """Print one line per size."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--density", type=int, default=2)
    args = ap.parse_args(argv)
    for (w, h), d in (((1920, 1080), 1), ((7680, 4320), args.density)):
        s, iou, peak = run(w, h, d)
        print(
            f"{w}x{h} density={d}: reshadow+composite {s:.1f} s, shadow IoU "
            f"{iou:.3f}, peak resident {peak:.0f} MiB"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
