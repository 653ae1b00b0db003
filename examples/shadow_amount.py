"""How dark the shadows are: PSNR against the full render, per way of darkening.

For each scene the reference renderer writes the two layers (with and
without their light-group layers) and the full render; then each command
runs as its own process, as a user types it:

* plain composite: ``reshadow A.exr B.exr --zcomposite -o out.exr``
* the thesis' strength: ``reshadow A.exr B.exr --reshadow:strength=0.5
  --zcomposite -o out.exr`` (layers without light groups)
* the plain command, ``strength=auto`` from the lights' radiometry:
  ``reshadow A.exr B.exr --reshadow --zcomposite -o out.exr`` (layers
  without light groups)
* the plain command on layers with their light groups (auto: each blocked
  light's own colour removed)

and, in process (labelled), the best constant strength of a sweep 0, 0.05,
..., 1 on the layers without light groups: what no constant can beat.
Writes ``examples/out/shadow_amount.md`` and, with ``--figure``, a picture
of the dome scene (plain | thesis 0.5 | auto | full render)::

    python examples/shadow_amount.py
    python examples/shadow_amount.py --scenes dome_ball \
        --figure examples/figures/dome.png
    python examples/shadow_amount.py --scenes dome_ball --modifiers :sky_density=8

``--modifiers`` is appended to the auto and light-group commands'
``--reshadow`` (knobs to compare against the default).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SCENES = ("direct_two_lights", "dome_ball", "ball_over_plane", "two_lights",
          "soft_light", "occluding")  # fmt: skip


def _reshadow(*args) -> None:
    cmd = [sys.executable, "-m", "oiio_plugins", *map(str, args)]
    subprocess.run(cmd, check=True, capture_output=True)


def run_scene(name: str, width: int, supersample: int, work: Path,
              modifiers: str = "") -> dict:  # fmt: skip
    """PSNR of each way of darkening against the full render of `name`
    (`modifiers` appended to the reshadow commands' ``--reshadow``)."""
    from reshadow.composite import zcomposite
    from reshadow.io import read_depth_image, without_light_groups, write_depth_image
    from reshadow.shadows import reshadow_pair
    from reshadow.testing import load_scene
    from reshadow.testing.metrics import psnr
    from reshadow.testing.render import render
    from reshadow.testing.scene import EXAMPLE_SCENES

    scene = load_scene(EXAMPLE_SCENES / f"{name}.toml")
    la, lb = scene.layers[:2]
    h = round(width * scene.camera.height / scene.camera.width)
    kw = dict(width=width, height=h, supersample=supersample)
    full = render(scene, **kw)
    a = render(scene, layers=[la], light_groups=True, **kw)
    b = render(scene, layers=[lb], light_groups=True, **kw)
    files = {}
    for key, img in (("a", a), ("b", b), ("a0", without_light_groups(a)),
                     ("b0", without_light_groups(b))):  # fmt: skip
        files[key] = work / f"{name}.{key}.exr"
        write_depth_image(img, files[key])
    out = {}
    runs = {
        "plain": (files["a0"], files["b0"], "--zcomposite"),
        "thesis": (files["a0"], files["b0"], "--reshadow:strength=0.5", "--zcomposite"),
        "auto": (files["a0"], files["b0"], "--reshadow" + modifiers, "--zcomposite"),
        "groups": (files["a"], files["b"], "--reshadow" + modifiers, "--zcomposite"),
    }
    images = {}
    for key, args in runs.items():
        dst = work / f"{name}.{key}.out.exr"
        _reshadow(*args, "-o", dst)
        images[key] = read_depth_image(dst).rgba
        out[key] = psnr(images[key], full.rgba)
    # In process: the best any constant strength does on these layers
    a0, b0 = read_depth_image(files["a0"]), read_depth_image(files["b0"])
    best = (-np.inf, None)
    for s in np.linspace(0.0, 1.0, 21):
        a2, b2 = reshadow_pair(a0, b0, strength=float(s))
        rgba, _ = zcomposite(a2.rgba, a2.z, b2.rgba, b2.z)
        best = max(best, (psnr(rgba, full.rgba), float(s)))
    out["best"], out["best_strength"] = best
    out["pictures"] = (images["plain"], images["thesis"], images["auto"], full.rgba)
    return out


def _picture(row, path: Path) -> None:
    import OpenImageIO as oiio

    strip = np.concatenate(row, axis=1)
    buf = oiio.ImageBuf(np.ascontiguousarray(strip[..., :3], np.float32))
    buf = oiio.ImageBufAlgo.colorconvert(buf, "linear", "sRGB")
    if not buf.write(str(path), "uint8"):
        raise RuntimeError(f"{path}: {buf.geterror()}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--supersample", type=int, default=2)
    ap.add_argument("--scenes", default=",".join(SCENES))
    ap.add_argument("--figure", type=Path, help="picture of the first scene")
    ap.add_argument("--modifiers", default="", help="e.g. :sky_density=8")
    args = ap.parse_args(argv)
    lines = [
        f"`python examples/shadow_amount.py` ({args.width} px wide, "
        f"{args.supersample}x{args.supersample} supersampling"
        f"{', --reshadow' + args.modifiers if args.modifiers else ''}): PSNR in dB "
        "against the full render; each command a process of its own, the "
        "best constant strength in process",
        "",
        "| scene | plain composite | strength=0.5 | best constant (strength) "
        "| auto | auto, light groups |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    rows = {}
    with tempfile.TemporaryDirectory() as d:
        for name in args.scenes.split(","):
            r = rows[name] = run_scene(name, args.width, args.supersample, Path(d),
                                       args.modifiers)  # fmt: skip
            lines.append(
                f"| {name} | {r['plain']:.1f} | {r['thesis']:.1f} | "
                f"{r['best']:.1f} ({r['best_strength']:.2f}) | {r['auto']:.1f} "
                f"| {r['groups']:.1f} |"
            )
            print(lines[-1], flush=True)
    text = "\n".join(lines)
    print(text)
    out = HERE / "out" / "shadow_amount.md"
    out.parent.mkdir(exist_ok=True)
    out.write_text(text + "\n")
    if args.figure is not None:
        _picture(rows[args.scenes.split(",")[0]]["pictures"], args.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
