"""Stereo import accuracy on Middlebury 2014 Motorcycle, and the shadow it gives.

Disparity accuracy, Middlebury style, over all ground-truth pixels (a pixel
without an estimate counts as bad): bad-1.0 and bad-2.0 (error above 1 or 2
px), the mean absolute error over the pixels that have an estimate, the
density, and the time (median of 3 runs, and its ratio to plain SGBM's,
measured in the same run). Side by side:

* plain ``cv2.StereoSGBM`` (64 disparities, 5x5 blocks, P1/P2 = 8/32 * 3 *
  25, 3-way mode), the first columns left empty as it leaves them;
* the same with the ximgproc WLS filter (lambda 8000, sigma 1.5, its
  sample's values);
* :func:`reshadow.stereo.match_stereo` with each preset.

Then the shadow that survives real depth: a CG sphere's shadow on the
photograph (``examples/real_plus_cg.py``'s scene) computed on the imported
depth and on the ground-truth depth (from the ground-truth disparity and the
calibration); IoU of the two shadow masks (shadow > 0.5) over the pixels
that have ground truth.

Prints a markdown table; writes ``examples/out/bench_stereo.csv``.
Run: ``python examples/bench_stereo.py`` (needs scikit-image).
"""

from __future__ import annotations

import csv
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

import real_plus_cg as demo  # noqa: E402

OUT = Path(__file__).parent / "out"


def scores(disp, gt):
    """bad-1.0, bad-2.0 (fractions), MAE (px), density, over ground truth."""
    has_gt = np.isfinite(gt)
    est = np.isfinite(disp)
    err = np.where(est, np.abs(np.where(est, disp, 0) - gt), np.inf)[has_gt]
    return {
        "bad1": float(np.mean(~(err <= 1.0))),
        "bad2": float(np.mean(~(err <= 2.0))),
        "mae": float(np.mean(err[np.isfinite(err)])),
        "density": float(np.mean(est[has_gt])),
    }


def timed(fn, repeat=3):
    """(result, median seconds) of `repeat` runs."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return out, statistics.median(times)


def plain_sgbm(left, right, nd=64, bs=5):
    import cv2

    m = cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=nd,
        blockSize=bs,
        P1=8 * 3 * bs * bs,
        P2=32 * 3 * bs * bs,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )
    return m


def run_plain(left, right):
    raw = plain_sgbm(left, right).compute(left, right)
    return np.where(raw >= 0, raw / 16.0, np.nan).astype(np.float32)


def run_wls(left, right):
    import cv2

    m = plain_sgbm(left, right)
    rm = cv2.ximgproc.createRightMatcher(m)
    f = cv2.ximgproc.createDisparityWLSFilter(m)
    f.setLambda(8000.0)
    f.setSigmaColor(1.5)
    out = f.filter(
        m.compute(left, right), left, disparity_map_right=rm.compute(right, left)
    )
    # Negative values are the filter's "no disparity"; the first columns too
    return np.where(out >= 0, out / 16.0, np.nan).astype(np.float32)


def shadow_iou(left, right, gt, calib, preset="default"):
    """IoU of the sphere's shadow on imported vs ground-truth depth."""
    from reshadow.stereo import import_stereo
    from reshadow.testing.render import render

    photo = import_stereo(left, right, calib, preset=preset, alpha="opaque")
    truth = demo.photo_depth_from_ground_truth(left, gt, calib)
    cg = render(demo.sphere_scene(photo.camera), supersample=2)
    s_ours = demo.reshadow_photo(photo, cg).channels["shadow"] > 0.5
    s_true = demo.reshadow_photo(truth, cg).channels["shadow"] > 0.5
    has_gt = np.isfinite(gt)
    inter = np.count_nonzero(s_ours & s_true & has_gt)
    union = np.count_nonzero((s_ours | s_true) & has_gt)
    return inter / max(union, 1), int(np.count_nonzero(s_true & has_gt))


def main():
    from reshadow.stereo import match_stereo

    OUT.mkdir(exist_ok=True)
    left, right, gt, calib = demo.motorcycle()
    finite = gt[np.isfinite(gt)]
    print(
        f"Motorcycle {left.shape[1]}x{left.shape[0]}: ground truth on "
        f"{finite.size / gt.size:.1%} of the pixels, disparities "
        f"{finite.min():.1f} to {finite.max():.1f} px (64 searched)\n"
    )
    methods = {
        "plain StereoSGBM (3-way, 5x5)": lambda: run_plain(left, right),
        "SGBM + WLS (ximgproc sample)": lambda: run_wls(left, right),
    }
    for preset in ("draft", "default", "final"):
        methods[f"reshadow.stereo preset={preset}"] = lambda p=preset: (
            match_stereo(left, right, preset=p, calib=calib).disparity
        )
    rows = []
    anchor = None
    for name, fn in methods.items():
        disp, seconds = timed(fn)
        anchor = seconds if anchor is None else anchor
        rows.append(
            {
                "method": name,
                **scores(disp, gt),
                "seconds": seconds,
                "time_ratio": seconds / anchor,
            }
        )
    print("| method | bad-1.0 | bad-2.0 | MAE px | density | time s | x plain |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['method']} | {100 * r['bad1']:.1f} % | {100 * r['bad2']:.1f} % | "
            f"{r['mae']:.2f} | {100 * r['density']:.1f} % | {r['seconds']:.3f} | "
            f"{r['time_ratio']:.1f} |"
        )
    with open(OUT / "bench_stereo.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)

    iou, n = shadow_iou(left, right, gt, calib)
    print(
        f"\nShadow of the CG sphere, imported (default preset) vs ground-truth "
        f"depth: IoU {iou:.3f} ({n} shadowed ground-truth pixels)"
    )
    with open(OUT / "bench_stereo.csv", "a", newline="") as fh:
        fh.write(f"# shadow IoU imported vs ground truth,{iou:.4f},{n}\n")
    print(f"wrote {OUT / 'bench_stereo.csv'}")


if __name__ == "__main__":
    main()
