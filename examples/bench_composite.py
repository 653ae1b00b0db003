"""Speed of the depth composite against OIIO's ``ImageBufAlgo.zover``.

Two interpenetrating tilted planes, each inside an antialiased rounded
rectangle, as float32 RGBA + Z at 1080p and 4K. Every filter of
:func:`reshadow.composite.zcomposite` (into preallocated ``out`` buffers, and
allocating; 'auto' runs the numba kernels, loaded by then), the numpy-only
'sparse' engine, the command line's ImageBuf path
(:func:`oiio_plugins.strips.zcomposite_bufs`: the point test's winner
copied and the few pixels where the core differs computed, strip by strip)
and ``zover`` run in the same process, on the same threads:
median of the repeats after a warm-up. The memory floor is the bytes one
composite must touch (read A and B, write the result) over the bandwidth of
``np.copyto`` measured in the same run.

Run:  python examples/bench_composite.py [--repeats 9] [--sizes 1080p,4k]
Writes examples/out/bench_composite.csv and prints a markdown table.
"""

from __future__ import annotations

import argparse
import csv
import os
import time
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
from OpenImageIO import ImageBufAlgo

from oiio_plugins.strips import zcomposite_bufs
from reshadow.composite import ZFILTERS, zcomposite

SIZES = {"1080p": (1080, 1920), "4k": (2160, 3840)}


def layer(h, w, *, z0, dzdx, dzdy, box, colour):
    """A tilted plane inside an antialiased rounded box: (rgba, min depth)."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    cx, cy, hx, hy, rad = box
    # signed distance to a rounded box, in pixels: alpha = covered fraction
    qx = np.abs(x + 0.5 - cx) - (hx - rad)
    qy = np.abs(y + 0.5 - cy) - (hy - rad)
    out = np.hypot(np.maximum(qx, 0), np.maximum(qy, 0))
    sd = out + np.minimum(np.maximum(qx, qy), 0) - rad
    alpha = np.clip(0.5 - sd, 0, 1).astype(np.float32)
    z = z0 + dzdx * (x + 0.5) + dzdy * (y + 0.5)
    # the contract stores the footprint's minimum depth
    z = (z - 0.5 * (abs(dzdx) + abs(dzdy))).astype(np.float32)
    z[alpha <= 0] = np.inf
    rgba = np.empty((h, w, 4), np.float32)
    rgba[..., :3] = alpha[..., None] * np.asarray(colour, np.float32)
    rgba[..., 3] = alpha
    return rgba, z


def scene(h, w):
    """The two layers: planes crossing along a slanted line."""
    s = w / 1920
    a = layer(
        h, w, z0=10.0, dzdx=0.004 / s, dzdy=0.001 / s,
        box=(0.45 * w, 0.5 * h, 0.38 * w, 0.4 * h, 40 * s), colour=(0.9, 0.1, 0.1),
    )  # fmt: skip
    b = layer(
        h, w, z0=17.0, dzdx=-0.003 / s, dzdy=0.0015 / s,
        box=(0.55 * w, 0.5 * h, 0.38 * w, 0.42 * h, 60 * s), colour=(0.1, 0.2, 0.9),
    )  # fmt: skip
    return a, b


def imagebuf(rgba, z):
    """An RGBAZ float ImageBuf, for zover (the benchmark may touch OIIO)."""
    h, w = z.shape
    spec = oiio.ImageSpec(w, h, 5, oiio.FLOAT)
    spec.channelnames = ("R", "G", "B", "A", "Z")
    spec.alpha_channel = 3
    spec.z_channel = 4
    buf = oiio.ImageBuf(spec)
    buf.set_pixels(oiio.ROI(0, w, 0, h, 0, 1, 0, 5), np.dstack([rgba, z[..., None]]))
    if buf.has_error:
        raise RuntimeError(buf.geterror())
    return buf


def median_ms(fn, repeats):
    """Median wall time of `fn` in ms, after one warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def bench_size(size, repeats):
    """Rows (size, method, output, ms, ratio vs zover, floor ms) for one size."""
    h, w = SIZES[size]
    (ar, az), (br, bz) = scene(h, w)
    ba, bb = imagebuf(ar, az), imagebuf(br, bz)
    dst = oiio.ImageBuf()
    buf = (np.empty_like(ar), np.empty_like(az))
    # anchor and floor, measured in this run
    zover_ms = median_ms(lambda: ImageBufAlgo.zover(dst, ba, bb), repeats)
    scratch = np.empty_like(ar)
    copy_ms = median_ms(lambda: np.copyto(scratch, ar), repeats)
    bandwidth = 2 * ar.nbytes / (copy_ms * 1e-3)  # read + write, bytes/s
    # read A and B (colour and depth), write the result
    touched = 3 * (ar.nbytes + az.nbytes)
    floor_ms = 1e3 * touched / bandwidth
    rows = [(size, "oiio zover", "new", zover_ms, 1.0, floor_ms)]
    # load the numba kernels first: 'auto' then runs them, as in any process
    # that has composited more than AUTO_SPARSE_PIXELS (before, it runs 'sparse')
    zcomposite(ar, az, br, bz, engine="numba")
    for filt in ZFILTERS:
        for output in ("out=", "new"):
            kw = {"out": buf} if output == "out=" else {}
            ms = median_ms(
                lambda f=filt, kw=kw: zcomposite(ar, az, br, bz, filter=f, **kw),
                repeats,
            )
            rows.append((size, filt, output, ms, ms / zover_ms, floor_ms))
    # the numpy-only engine (what 'auto' runs before numba is loaded), and the
    # ImageBuf path of the command line: the winner copied, strip by strip,
    # and the pixels where the point test is not the core's computed
    for filt in ("auto", "none"):
        ms = median_ms(
            lambda f=filt: zcomposite(ar, az, br, bz, filter=f, engine="sparse"),
            repeats,
        )
        rows.append((size, f"{filt} sparse", "new", ms, ms / zover_ms, floor_ms))
        ms = median_ms(lambda f=filt: zcomposite_bufs(ba, bb, filter=f), repeats)
        rows.append((size, f"{filt} strips", "new", ms, ms / zover_ms, floor_ms))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--sizes", default="1080p,4k")
    ap.add_argument("--out", default=str(Path(__file__).parent / "out"))
    args = ap.parse_args(argv)

    import numba

    threads = numba.get_num_threads()
    oiio.attribute("threads", threads)
    rows = []
    for size in args.sizes.split(","):
        rows += bench_size(size, args.repeats)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "bench_composite.csv", "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["size", "method", "output", "ms", "ratio_vs_zover", "floor_ms"])
        for r in rows:
            wr.writerow([r[0], r[1], r[2], f"{r[3]:.2f}", f"{r[4]:.3f}", f"{r[5]:.2f}"])
    print(f"threads: {threads} (numba and OIIO), cpus: {os.cpu_count()}")
    print("| size | method | output | ms | vs zover | memory floor ms |")
    print("|---|---|---|---:|---:|---:|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.1f} | {r[4]:.2f} | {r[5]:.1f} |")


if __name__ == "__main__":
    main()
