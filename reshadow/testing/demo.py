"""The main job on the embedded default example: ball over plane (thesis fig. 5.4).

Renders the ball layer, the plane layer and the full scene with the reference
renderer, writes their depth images, reshadows the layers (each shadows the
other), depth-composites them, and writes a PNG that shows the composite
beside the full render and beside a plain composite without new shadows,
with the shadow IoU and PSNR against the full render.

Run it with ``reshadow --demo OUTDIR`` or ``python -m reshadow.testing.demo OUTDIR``.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["run_demo", "DemoResult", "format_result"]

log = logging.getLogger(__name__)


@dataclass
class DemoResult:
    """What the demo wrote and measured."""

    files: list[Path]
    shadow_iou: float
    psnr_reshadowed: float
    psnr_plain: float
    seconds_reshadow: float
    seconds_render_full: float
    #: The same work's first call in the process: it also loads (or, on a
    #: fresh install, compiles) the compiled kernels.
    seconds_first_call: float = 0.0


def run_demo(outdir, *, width: int = 320, height: int = 240, supersample: int = 4):
    """Render, reshadow and composite the ball-over-plane example.

    Parameters
    ----------
    outdir : str or Path
        Created if missing; existing files of the same names are replaced
        atomically.
    width, height, supersample : int
        Render size and N x N supersampling.

    Returns
    -------
    DemoResult
    """
    from ..composite import zcomposite
    from ..image import DepthImage
    from ..io import write_depth_image, write_preview_png
    from ..shadows import reshadow_pair
    from .metrics import new_shadow_masks, psnr, shadow_iou
    from .render import render
    from .scene_file import default_scene

    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    scene = default_scene()
    kw = dict(width=width, height=height, supersample=supersample)
    ball = render(scene, layers=["ball"], **kw)
    plane = render(scene, layers=["plane"], **kw)
    t0 = time.perf_counter()
    full = render(scene, **kw)
    t_full = time.perf_counter() - t0

    # Reshadow both layers by each other, then the depth composite. Twice:
    # the first call loads the compiled kernels (compiles them on a fresh
    # install, ~10 s), which the layers' renders above did for the renderer,
    # so that the two times reported compare the work alone
    def reshadow_and_composite():
        ball2, plane2 = reshadow_pair(ball, plane, mutual=True)
        return zcomposite(ball2.rgba, ball2.z, plane2.rgba, plane2.z)

    t0 = time.perf_counter()
    reshadow_and_composite()
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    rgba, z = reshadow_and_composite()
    t_reshadow = time.perf_counter() - t0
    plain_rgba, _ = zcomposite(ball.rgba, ball.z, plane.rgba, plane.z)
    comp = DepthImage(rgba, z, ball.camera, ball.lights, source="composite")

    # Accuracy against the full render (reshadow.testing.metrics: one definition)
    ours, truth = new_shadow_masks(full, (ball, plane), rgba, plain_rgba)
    iou = shadow_iou(ours, truth)
    p_re, p_plain = psnr(rgba, full.rgba), psnr(plain_rgba, full.rgba)

    files = []
    for name, img in (("ball", ball), ("plane", plane), ("full", full)):
        files.append(out / f"{name}.exr")
        write_depth_image(img, files[-1])
    files.append(out / "composite.exr")
    write_depth_image(comp, files[-1])
    # Side by side: plain composite | reshadowed composite | full render
    gap = np.ones((height, 4, 4), np.float32)
    strip = np.concatenate([plain_rgba, gap, rgba, gap, full.rgba], axis=1)
    files.append(out / "demo.png")
    write_preview_png(strip, files[-1], background=(1, 1, 1))
    return DemoResult(files, iou, p_re, p_plain, t_reshadow, t_full, t_first)


def main(argv=None) -> int:
    """Command-line entry: ``python -m reshadow.testing.demo [OUTDIR]``."""
    ap = argparse.ArgumentParser(
        prog="python -m reshadow.testing.demo", description=__doc__
    )
    ap.add_argument("outdir", nargs="?", default="reshadow_demo")
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--supersample", type=int, default=4)
    args = ap.parse_args(argv)
    res = run_demo(
        args.outdir, width=args.width, height=args.height, supersample=args.supersample
    )
    sys.stdout.write(format_result(res))
    return 0


def format_result(res: DemoResult) -> str:
    """The demo's report, one line per figure."""
    lines = [
        "reshadow demo: ball over plane (thesis fig. 5.4)",
        *(f"  wrote {f}" for f in res.files),
        f"  shadow IoU vs full render: {res.shadow_iou:.3f}",
        f"  PSNR vs full render: reshadowed {res.psnr_reshadowed:.2f} dB, "
        f"plain composite {res.psnr_plain:.2f} dB",
        f"  reshadow + composite {res.seconds_reshadow:.2f} s; "
        f"full re-render {res.seconds_render_full:.2f} s",
        f"  (first reshadow in this run {res.seconds_first_call:.2f} s: it loads "
        "the compiled kernels, or compiles them on a fresh install)",
    ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
