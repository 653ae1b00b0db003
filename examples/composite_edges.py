"""Depth-composite filters against the scene rendered at once, at the edges.

Each scene is rendered three times with flat unlit colours and 16 x 16
supersampling (minimum depth per pixel, the contract's rule): each layer on
its own, and everything together (the ground truth). The layers are then
depth-composited with every filter of :func:`reshadow.composite.zcomposite`
and with OIIO's ``ImageBufAlgo.zover``, and the RMSE (RGBA) against the
ground truth is reported on two pixel sets:

* interpenetration pixels: both layers opaque (alpha = 1), within one pixel
  of a sign change of zA - zB (where the surfaces cross);
* silhouette pixels: partly covered (0 < alpha < 1) in either layer.

Scenes: the thesis' interpenetrating squares (fig. 3.7), its red cube and
grey sphere (figs. 3.4, 3.6), and a tilted square through the sphere.

Run:  python examples/composite_edges.py [--size 96] [--supersample 16]
Writes examples/out/composite_edges.csv, a markdown table
(examples/out/composite_edges.md) and PNGs under examples/out/composite_edges/.
"""

from __future__ import annotations

import argparse
import csv
import re
import tomllib
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
from scipy.ndimage import binary_dilation

from reshadow.composite import ZFILTERS, zcomposite
from reshadow.io import write_preview_png
from reshadow.testing import load_scene
from reshadow.testing.render import render

HERE = Path(__file__).parent


def _unlit(source, **changes):
    """A scene file as a dict, lit by ambient light only: flat colours, no
    shadows (the layers are rendered apart, so the truth must not have any)."""
    data = source if isinstance(source, dict) else tomllib.loads(source.read_text())
    data = {**data, "ambient": 1.0, "shading": "flat"}
    data.pop("lights", None)
    data.update(changes)
    return data


def _squares(rotation):
    """The thesis' fig. 3.7 squares, the blue one turned by `rotation`."""
    data = _unlit(HERE / "scenes" / "interpenetrating_squares.toml")
    data["objects"] = [dict(o) for o in data["objects"]]
    data["objects"][1]["rotation"] = rotation
    return data


def _cube_into_sphere():
    """Figs. 3.4/3.6's cube pushed into the sphere: creases cross it."""
    data = _unlit(HERE / "scenes" / "cube_sphere.toml")
    data["objects"] = [dict(o) for o in data["objects"]]
    data["objects"][0]["center"] = [-0.1, 0.0, 0.2]
    return data


SCENES = {
    # as in the scene file, the squares cross on a vertical line through the
    # image centre; an odd width keeps it off a pixel boundary (where the
    # point test would be exact)
    "squares (fig. 3.7)": _unlit(HERE / "scenes" / "interpenetrating_squares.toml"),
    "squares, tilted crossing": _squares([25.0, 45.0, 0.0]),
    "cube+sphere (figs. 3.4/3.6)": _unlit(HERE / "scenes" / "cube_sphere.toml"),
    "cube into sphere": _cube_into_sphere(),
    "square through sphere": {
        "shading": "flat",
        "ambient": 1.0,
        "camera": {
            "eye": [0.3, 0.8, 5.0],
            "target": [0, 0, 0],
            "fov": 40,
            "width": 320,
            "height": 240,
        },
        "objects": [
            {
                "name": "ball",
                "type": "sphere",
                "center": [0.0, 0.0, 0.0],
                "radius": 1.0,
                "color": [0.6, 0.6, 0.6],
            },
            {
                "name": "card",
                "type": "quad",
                "corner": [-1.3, -1.0, 0.0],
                "u": [2.6, 0.0, 0.0],
                "v": [0.0, 2.0, 0.0],
                "rotation": [25.0, -30.0, 10.0],
                "color": [0.1, 0.7, 0.2],
            },
        ],
    },
}


def zover(a, b):
    """OIIO's zover on RGBA + Z buffers (the anchor)."""

    def buf(img):
        h, w = img.z.shape
        spec = oiio.ImageSpec(w, h, 5, oiio.FLOAT)
        spec.channelnames = ("R", "G", "B", "A", "Z")
        spec.alpha_channel = 3
        spec.z_channel = 4
        ib = oiio.ImageBuf(spec)
        ib.set_pixels(oiio.ROI(0, w, 0, h, 0, 1, 0, 5), np.dstack([img.rgba, img.z]))
        return ib

    res = oiio.ImageBufAlgo.zover(buf(a), buf(b))
    if res.has_error:
        raise RuntimeError(res.geterror())
    return res.get_pixels(oiio.FLOAT)[..., :4]


def edge_masks(a, b):
    """Interpenetration and silhouette pixel sets (see the module docstring)."""
    opaque = (a.rgba[..., 3] >= 1) & (b.rgba[..., 3] >= 1)
    with np.errstate(invalid="ignore"):
        sign = np.where(opaque, np.sign(a.z - b.z), 0)
    pos = binary_dilation(sign > 0, np.ones((3, 3), bool))
    neg = binary_dilation(sign < 0, np.ones((3, 3), bool))
    inter = opaque & pos & neg
    alpha_a, alpha_b = a.rgba[..., 3], b.rgba[..., 3]
    sil = ((alpha_a > 0) & (alpha_a < 1)) | ((alpha_b > 0) & (alpha_b < 1))
    return inter, sil


def rmse(x, truth, mask):
    if not mask.any():
        return np.nan
    return float(np.sqrt(np.mean((x[mask] - truth[mask]) ** 2)))


def ratio(x, ref):
    return x / ref if ref > 0 else np.nan


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=97, help="image width")
    ap.add_argument("--supersample", type=int, default=16)
    ap.add_argument("--out", default=str(HERE / "out"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    (out / "composite_edges").mkdir(parents=True, exist_ok=True)

    rows = []
    for title, source in SCENES.items():
        scene = load_scene(source)
        kw = dict(width=args.size, supersample=args.supersample, shading="flat")
        names = scene.layers
        a = render(scene, layers=[names[0]], **kw)
        b = render(scene, layers=[names[1]], **kw)
        truth = render(scene, **kw).rgba
        inter, sil = edge_masks(a, b)
        results = {"oiio zover": zover(a, b)}
        for filt in ZFILTERS:
            results[filt], _ = zcomposite(a.rgba, a.z, b.rgba, b.z, filter=filt)
        # told the sub-sample grid, 'auto' places the minimum exactly
        results[f"auto, supersample={args.supersample}"], _ = zcomposite(
            a.rgba, a.z, b.rgba, b.z, supersample=args.supersample
        )
        base_i = rmse(results["oiio zover"], truth, inter)
        base_s = rmse(results["oiio zover"], truth, sil)
        stem = re.sub(r"[^a-z0-9]+", "_", title.lower()).strip("_")
        write_preview_png(truth, out / "composite_edges" / f"{stem}-truth.png")
        for method, rgba in results.items():
            ri, rs = rmse(rgba, truth, inter), rmse(rgba, truth, sil)
            rows.append((title, method, int(inter.sum()), ri, ratio(ri, base_i),
                         int(sil.sum()), rs, ratio(rs, base_s)))  # fmt: skip
            slug = re.sub(r"[^a-z0-9]+", "_", method)
            png = out / "composite_edges" / f"{stem}-{slug}.png"
            write_preview_png(rgba, png)
            err = np.abs(rgba - truth).max(-1)
            write_preview_png(np.clip(4 * err, 0, 1), png.with_suffix(".err.png"))

    header = ["scene", "method", "n_inter", "rmse_inter", "inter_vs_zover",
              "n_sil", "rmse_sil", "sil_vs_zover"]  # fmt: skip
    with open(out / "composite_edges.csv", "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(header)
        for r in rows:
            wr.writerow([r[0], r[1], r[2], f"{r[3]:.5f}", f"{r[4]:.3f}",
                         r[5], f"{r[6]:.5f}", f"{r[7]:.3f}"])  # fmt: skip
    lines = [
        f"RMSE (RGBA) vs the scene rendered at once; {args.size} px wide, "
        f"{args.supersample}x{args.supersample} supersampling, flat colours.",
        "",
        "| scene | method | interpenetration RMSE (n) | vs zover "
        "| silhouette RMSE (n) | vs zover |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r[0]} | {r[1]} | {r[3]:.4f} ({r[2]}) | {r[4]:.2f} "
            f"| {r[6]:.4f} ({r[5]}) | {r[7]:.2f} |"
        )
    text = "\n".join(lines)
    (out / "composite_edges.md").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
