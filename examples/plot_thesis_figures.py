"""The thesis' figures 3.4/3.6 and 3.7, reproduced with the reference renderer.

* Figs. 3.4 vs 3.6: the red cube composited with the grey sphere when the
  antialiased pixels carry the *mean* depth of their samples, the background
  counting as the largest depth ``I`` (section 3.2's ``(Dm + In)/(m + n)``:
  fig. 3.4, edge pixels fall behind what is beyond them and lose their
  colour), and the *minimum* depth (fig. 3.6, the contract's rule).
  Point-sampled composite, as the thesis; magnified crops (mean | min |
  full render).
* Fig. 3.7: the interpenetrating red and blue squares, composited with
  ``oiiotool --zover``'s point test and with the default ``filter=auto``
  (zover | auto | full render), at a width where the crossing falls inside
  pixels and at one where it falls on a pixel boundary.

Writes examples/out/thesis_fig3_4_3_6.png and thesis_fig3_7.png and prints
the RMSE against the full render on silhouette and on crossing pixels.

    python examples/plot_thesis_figures.py [--width 161]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
OUT = HERE / "out"


def _zoom(rgba, box, k=4):
    r0, r1, c0, c1 = box
    return np.kron(rgba[r0:r1, c0:c1], np.ones((k, k, 1), np.float32))


def main(argv=None) -> int:
    """Render, composite and write the two figures."""
    from reshadow.composite import zcomposite
    from reshadow.io import write_preview_png
    from reshadow.testing import load_scene
    from reshadow.testing.render import render

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--width", type=int, default=161)
    args = ap.parse_args(argv)
    OUT.mkdir(exist_ok=True)

    scene = load_scene(HERE / "scenes" / "cube_sphere.toml")
    kw = dict(width=args.width, supersample=4)
    full = render(scene, **kw)
    rows, report = [], []
    far = 2.0 * float(np.max(full.z[np.isfinite(full.z)]))  # the thesis' I
    for rule in ("mean", "min"):
        cube = render(scene, layers=["cube"], depth_rule=rule, **kw)
        sphere = render(scene, layers=["sphere"], depth_rule=rule, **kw)
        if rule == "mean":
            # The renderer's mean is over covered samples; the thesis' also
            # counts the uncovered ones at I
            for im in (cube, sphere):
                cov = im.rgba[..., 3]
                z = np.where(cov > 0, im.z, 0.0)
                im.z = np.where(cov > 0, cov * z + (1 - cov) * far, np.inf)
        comp, _ = zcomposite(cube.rgba, cube.z, sphere.rgba, sphere.z, filter="none")
        edge = (cube.rgba[..., 3] > 0) & (cube.rgba[..., 3] < 1)
        edge |= (sphere.rgba[..., 3] > 0) & (sphere.rgba[..., 3] < 1)
        err = float(np.sqrt(np.mean((comp[edge] - full.rgba[edge]) ** 2)))
        report.append(f"depth rule {rule:>4}: silhouette RMSE {err:.4f}")
        rows.append(comp)
    h, w = full.shape
    box = (h // 4, h // 4 + h // 3, w // 3, w // 3 + w // 3)
    gap = np.ones((4 * (box[1] - box[0]), 6, 4), np.float32)
    strip = np.concatenate(
        [_zoom(rows[0], box), gap, _zoom(rows[1], box), gap, _zoom(full.rgba, box)],
        axis=1,
    )
    write_preview_png(strip, OUT / "thesis_fig3_4_3_6.png", background=(1, 1, 1))

    sq = load_scene(HERE / "scenes" / "interpenetrating_squares.toml")
    kw = dict(width=args.width, supersample=4, shading="flat")
    a, b = (render(sq, layers=[n], **kw) for n in sq.layers)
    truth = render(sq, **kw).rgba
    point, _ = zcomposite(a.rgba, a.z, b.rgba, b.z, filter="none")
    auto, _ = zcomposite(a.rgba, a.z, b.rgba, b.z)
    from scipy.ndimage import maximum_filter, minimum_filter

    def crossing_rmse(width):
        kw2 = dict(kw, width=width)
        la, lb = (render(sq, layers=[n], **kw2) for n in sq.layers)
        ref = render(sq, **kw2).rgba
        both = (la.rgba[..., 3] > 0.999) & (lb.rgba[..., 3] > 0.999)
        with np.errstate(invalid="ignore"):
            s = np.sign(la.z - lb.z)
        cross = both & (maximum_filter(s, 3) != minimum_filter(s, 3))
        out = []
        for f in ("none", "auto"):
            img, _ = zcomposite(la.rgba, la.z, lb.rgba, lb.z, filter=f)
            out.append(float(np.sqrt(np.mean((img[cross] - ref[cross]) ** 2))))
        return out

    for width in (args.width, args.width - 1):
        rz, ra = crossing_rmse(width)
        report.append(
            f"fig. 3.7 at {width} px: crossing RMSE zover {rz:.4f}, auto {ra:.4f}"
        )
    gap = np.ones((truth.shape[0], 4, 4), np.float32)
    write_preview_png(
        np.concatenate([point, gap, auto, gap, truth], axis=1),
        OUT / "thesis_fig3_7.png",
        background=(1, 1, 1),
    )
    print("\n".join(report))
    print(f"wrote {OUT / 'thesis_fig3_4_3_6.png'} and {OUT / 'thesis_fig3_7.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
