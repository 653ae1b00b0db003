"""Fog, depth of field and glow on an example scene, and DOF's edge error.

Renders the layers of examples/scenes/ball_over_plane.toml, composites them
with the ball's shadow through examples/jobs/effects.toml (glow, fog, depth
of field) and writes figures to examples/out/:

* ``effects_fog.png``: exponential fog (Duff), the sky filled with fog;
* ``effects_dof_ball.png``, ``effects_dof_far.png``: depth of field focused
  on the ball (the plane behind it blurs; the ball's edge stays sharp) and
  on the far plane (the ball blurs over it);
* ``effects_glow.png``: a glow around the ball, hidden where the ball
  itself is nearer;
* ``effects_job.png``: the whole job (shadow, glow, fog, depth of field);
* ``effects_dof_error.png`` and ``effects_dof_error.md``: at test size, the
  layered gather of :func:`reshadow.effects.depth_of_field` against the
  per-pixel scatter reference, and against a naive gather (each pixel
  blurred with its own circle over the whole image, no depth order), on the
  pixels near depth edges and on all pixels.

Run (from the repository root, the package importable):
    PYTHONPATH=. python examples/plot_effects.py
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from reshadow.effects import (
    circle_of_confusion,
    depth_of_field,
    depth_of_field_scatter,
    disc_kernel,
    fog,
    glow,
)
from reshadow.io import write_depth_image, write_preview_png
from reshadow.jobs import LayerInput, build_plan, execute, run_job
from reshadow.testing import load_scene
from reshadow.testing.render import render

HERE = Path(__file__).resolve().parent
OUT = HERE / "out"
SCENE = HERE / "scenes" / "ball_over_plane.toml"
JOB = HERE / "jobs" / "effects.toml"

#: A wide aperture in scene units: at 320 pixels a real lens would blur
#: less than a pixel.
LENS = dict(focal_length=1.0, fstop=1.4)


def composite(scene, **size):
    """The reshadowed composite of the ball and plane layers, and the ball."""
    ball = render(scene, layers="ball", **size)
    plane = render(scene, layers="plane", **size)
    plan = build_plan(
        [LayerInput("ball", ball), LayerInput("plane", plane, cast=False)]
    )
    return execute(plan).image, ball, plane


def naive_gather(rgba, coc, step=1.0):
    """Each pixel blurred with its own circle over the whole image (baseline)."""
    import cv2

    r = np.abs(coc) / 2.0 / step
    k0 = np.floor(r)
    w1 = r - k0
    out = np.zeros(rgba.shape)
    norm = np.zeros(rgba.shape[:2])
    ones = np.ones(rgba.shape[:2], np.float32)
    for k in range(int(k0.min()), int(k0.max()) + 2):
        wk = np.where(k0 == k, 1 - w1, 0) + np.where(k0 + 1 == k, w1, 0)
        if not wk.any():
            continue
        ker = disc_kernel(k * step)
        b = cv2.filter2D(
            rgba.astype(np.float32), -1, ker, borderType=cv2.BORDER_CONSTANT
        )
        n = cv2.filter2D(ones, -1, ker, borderType=cv2.BORDER_CONSTANT)
        out += wk[..., None] * b
        norm += wk * n
    return out / norm[..., None]


def edge_pixels(z, radius):
    """Pixels within `radius` of a depth jump (> 5 %) or a depth/no-depth border."""
    import cv2

    lz = np.log(np.where(np.isfinite(z), z, 1e30))
    jump = np.zeros(z.shape, bool)
    jx = np.abs(np.diff(lz, axis=1)) > math.log(1.05)
    jy = np.abs(np.diff(lz, axis=0)) > math.log(1.05)
    jump[:, 1:] |= jx
    jump[:, :-1] |= jx
    jump[1:] |= jy
    jump[:-1] |= jy
    k = int(math.ceil(radius))
    disc = (disc_kernel(k) > 0).astype(np.uint8)
    return cv2.dilate(jump.astype(np.uint8), disc) > 0


def dof_error(path_md, path_png):
    """Gather and naive gather against the scatter reference at test size."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scene = load_scene(SCENE).with_camera(width=96, height=72)
    img, ball, _ = composite(scene, supersample=4)
    f_px = 96 / (2 * math.tan(math.radians(45 / 2)))
    # A wider lens than LENS at this size: circles of 5-15 pixels
    lens = dict(focal_length=1.5, fstop=LENS["fstop"])
    near = float(np.median(ball.z[np.isfinite(ball.z)]))
    lines = [
        "# Depth of field: layered gather vs scatter reference",
        "",
        f"ball_over_plane at 96x72 (supersample 4), lens {lens}, f_px {f_px:.1f}.",
        "Error = mean |difference| of premultiplied RGBA over the pixels within",
        "the largest circle's radius of a depth edge, and over all pixels.",
        "",
        "| focus | max CoC px | edge pixels | gather: edge mean | gather: edge max "
        "| gather: all mean | naive: edge mean | naive: edge max |",
        "|---|---|---|---|---|---|---|---|",
    ]
    fig, axes = plt.subplots(2, 4, figsize=(13, 5.2))
    for row, (label, focus) in enumerate((("ball", near), ("far", 14.0))):
        kw = dict(focus=focus, camera=img.camera, **lens)
        coc = circle_of_confusion(img.z, focus=focus, camera=img.camera, **lens)
        g = depth_of_field(img.rgba, img.z, **kw)
        s = depth_of_field_scatter(img.rgba, img.z, **kw)
        n = naive_gather(img.rgba, coc)
        edges = edge_pixels(img.z, float(np.abs(coc).max()) / 2)
        eg = np.abs(g - s).mean(-1)
        en = np.abs(n - s).mean(-1)
        lines.append(
            f"| {label} ({focus:.2f}) | {np.abs(coc).max():.1f} | {int(edges.sum())} "
            f"| {eg[edges].mean():.4f} | {eg[edges].max():.4f} | {eg.mean():.4f} "
            f"| {en[edges].mean():.4f} | {en[edges].max():.4f} |"
        )
        for col, (title, a) in enumerate(
            (("layered gather", g), ("scatter reference", s), ("naive gather", n))
        ):
            axes[row, col].imshow(np.clip(a[..., :3], 0, 1) ** (1 / 2.2))
            axes[row, col].set_title(f"{title}, focus {label}", fontsize=9)
        im = axes[row, 3].imshow(eg, vmin=0, vmax=0.1, cmap="magma")
        axes[row, 3].contour(edges, levels=[0.5], colors="c", linewidths=0.5)
        axes[row, 3].set_title("|gather - scatter| (edge band in cyan)", fontsize=9)
        fig.colorbar(im, ax=axes[row, 3], fraction=0.046)
    for ax in axes.ravel():
        ax.set_axis_off()
    fig.tight_layout()
    fig.savefig(path_png, dpi=110)
    path_md.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main() -> None:
    OUT.mkdir(exist_ok=True)
    (OUT / "effects").mkdir(exist_ok=True)
    scene = load_scene(SCENE)
    img, ball, plane = composite(scene)
    write_depth_image(ball, OUT / "effects" / "ball.exr")
    write_depth_image(plane, OUT / "effects" / "plane.exr")
    cam = img.camera
    near = float(np.median(ball.z[np.isfinite(ball.z)]))
    fogged = fog(img.rgba, img.z, color=(0.55, 0.6, 0.7), density=0.04,
                 background="fog", camera=cam)  # fmt: skip
    write_preview_png(fogged, OUT / "effects_fog.png")
    for name, focus in (("ball", near), ("far", 14.0)):
        out = depth_of_field(img.rgba, img.z, focus=focus, camera=cam, **LENS)
        write_preview_png(out, OUT / f"effects_dof_{name}.png")
    mask = np.where(ball.z <= img.z, ball.rgba[..., 3], 0.0)
    glowed = glow(img.rgba, img.z, radius=0.25, intensity=0.8, mask=mask, camera=cam)
    write_preview_png(glowed, OUT / "effects_glow.png")
    res = run_job(JOB)
    print("job:", ", ".join(res.outputs))
    print(res.plans[0])
    dof_error(OUT / "effects_dof_error.md", OUT / "effects_dof_error.png")


if __name__ == "__main__":
    main()
