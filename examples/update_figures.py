"""Copy the README's pictures from examples/out/ into examples/figures/.

Run the commands the README names first (``reshadow --demo reshadow_demo``,
``python examples/accuracy_vs_time.py``, ``python examples/plot_effects.py``,
``python examples/real_plus_cg.py``, ``python examples/plot_thesis_figures.py``),
then:

    python examples/update_figures.py [--demo reshadow_demo]
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

HERE = Path(__file__).resolve().parent
OUT, FIGURES = HERE / "out", HERE / "figures"
#: README picture -> the file a command writes.
SOURCES = {
    "accuracy_vs_time.png": OUT / "accuracy_vs_time.png",
    "effects_fog.png": OUT / "effects_fog.png",
    "effects_dof_ball.png": OUT / "effects_dof_ball.png",
    "effects_glow.png": OUT / "effects_glow.png",
    "thesis_fig3_4_3_6.png": OUT / "thesis_fig3_4_3_6.png",
    "thesis_fig3_7.png": OUT / "thesis_fig3_7.png",
}


def main(argv=None) -> int:
    """Copy (and, for the wide photograph, halve) the pictures."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--demo", default="reshadow_demo", help="--demo's OUTDIR")
    args = ap.parse_args(argv)
    FIGURES.mkdir(exist_ok=True)
    sources = dict(SOURCES, **{"demo.png": Path(args.demo) / "demo.png"})
    for name, src in sources.items():
        if not src.exists():
            raise SystemExit(f"{src}: missing; run the command that writes it")
        shutil.copyfile(src, FIGURES / name)
    import OpenImageIO as oiio

    photo = OUT / "real_plus_cg.png"
    if not photo.exists():
        raise SystemExit(f"{photo}: missing; run python examples/real_plus_cg.py")
    buf = oiio.ImageBuf(str(photo))
    spec = buf.spec()
    half = oiio.ImageBufAlgo.resize(
        buf, roi=oiio.ROI(0, spec.width // 2, 0, spec.height // 2, 0, 1, 0, 3)
    )
    if half.has_error or not half.write(str(FIGURES / "real_plus_cg.png")):
        raise SystemExit(f"{photo}: {half.geterror()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
