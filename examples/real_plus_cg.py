"""A CG sphere in a real photograph: stereo depth, reshadowing, depth composite.

The thesis' chapter 6 proposal, end to end, on the Middlebury 2014 Motorcycle
pair that scikit-image ships:

1. import the pair's depth (:func:`reshadow.stereo.import_stereo`): a depth
   image in the left camera, metres;
2. render a CG sphere with the reference renderer from that same camera
   (:meth:`reshadow.camera.Camera.from_intrinsics`), behind the motorcycle's
   seat so that the bike hides part of it, lit by a point light whose
   shadow of the sphere falls across the bike and the floor;
3. reshadow the photograph by the sphere (only the photograph receives:
   ``mutual=False``; the photograph's own lights are unknown);
4. depth-composite the two (:func:`reshadow.composite.zcomposite`).

Writes ``examples/out/real_plus_cg.exr`` (the composite, a contract depth
image) and ``examples/out/real_plus_cg.png`` (photograph | composite).

Run: ``python examples/real_plus_cg.py`` (needs scikit-image).
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

OUT = Path(__file__).parent / "out"

#: The calibration of the quarter-size Motorcycle images (scikit-image's
#: docstring of ``skimage.data.stereo_motorcycle``). The ground truth
#: disparities lie in [7.2, 59.9] px: 64 disparities cover them.
FOCAL, CX, CY, DOFFS, BASELINE = 994.978, 311.193, 254.877, 31.086, 193.001
WIDTH, HEIGHT, NDISP = 741, 500, 64

#: The CG sphere (camera space = world space here: +y up, +z forward,
#: metres). The seat's top is at about y = 0.16 m, z = 2.43 m; the sphere
#: sits behind it, so the seat and tank hide its lower half.
SPHERE = {"center": [0.05, 0.16, 2.85], "radius": 0.2, "color": [0.15, 0.35, 0.85]}
#: A point light above and to the left of the sphere, a little behind it:
#: the sphere's shadow falls down and to the right, across the tank, the
#: engine and the floor in front of the bike.
LIGHT = {"type": "point", "position": [-1.0, 2.2, 3.1], "intensity": 0.9}


def motorcycle():
    """The pair, its ground-truth disparity (NaN = none) and calibration."""
    from skimage.data import stereo_motorcycle

    from reshadow.stereo import StereoCalib

    left, right, disp = stereo_motorcycle()
    k0 = np.array([[FOCAL, 0, CX], [0, FOCAL, CY], [0, 0, 1]])
    k1 = k0.copy()
    k1[0, 2] += DOFFS
    calib = StereoCalib(k0, k1, DOFFS, BASELINE, WIDTH, HEIGHT, ndisp=NDISP)
    gt = np.where(np.isfinite(disp), disp, np.nan).astype(np.float32)
    return left, right, gt, calib


def sphere_scene(camera, *, sphere=None, light=None):
    """The renderer's scene: the sphere, the light, the photograph's camera."""
    from reshadow.testing import load_scene

    sphere = SPHERE if sphere is None else sphere
    light = LIGHT if light is None else light
    # The scene format describes look-at cameras; the photograph's camera is
    # given as intrinsics, so the parsed scene gets it afterwards
    scene = load_scene(
        {
            "camera": {
                "eye": [0, 0, 0],
                "target": [0, 0, 1],
                "fov": 40,
                "width": camera.width,
                "height": camera.height,
            },
            "ambient": 0.15,
            "lights": [light],
            "objects": [{"name": "sphere", "type": "sphere", **sphere}],
        }
    )
    return replace(scene, camera=camera, camera_spec=None)


def photo_depth_from_ground_truth(left, gt, calib):
    """The photograph with its ground-truth depth (for comparisons)."""
    from reshadow.image import DepthImage
    from reshadow.stereo import depth_from_disparity, srgb_to_linear

    z = depth_from_disparity(gt, calib)
    rgba = np.ones((*z.shape, 4), np.float32)
    rgba[..., :3] = srgb_to_linear(left / 255.0)
    rgba[~np.isfinite(z)] = 0
    return DepthImage(rgba, z, camera=calib.camera(), source="ground truth")


def reshadow_photo(photo, cg, **kw):
    """The photograph shadowed by the CG layer (only the photograph receives)."""
    from reshadow.shadows import reshadow_pair

    _, shadowed = reshadow_pair(cg, photo, mutual=False, **kw)
    return shadowed


def composite(front, back):
    """Depth composite of two images of one view, as a DepthImage."""
    from reshadow.composite import zcomposite

    rgba, z = zcomposite(front.rgba, front.z, back.rgba, back.z)
    out = back.copy()
    out.rgba, out.z = rgba.astype(np.float32), z.astype(np.float32)
    out.lights = list(front.lights)
    return out


def main():
    from reshadow.io import write_depth_image, write_preview_png
    from reshadow.stereo import import_stereo
    from reshadow.testing.render import render

    OUT.mkdir(exist_ok=True)
    left, right, _, calib = motorcycle()

    t0 = time.perf_counter()
    # 'opaque': the photograph is a background plate, covered everywhere
    photo = import_stereo(left, right, calib, alpha="opaque")
    t1 = time.perf_counter()
    cg = render(sphere_scene(photo.camera), supersample=3)
    t2 = time.perf_counter()
    shadowed = reshadow_photo(photo, cg)
    t3 = time.perf_counter()
    result = composite(cg, shadowed)
    t4 = time.perf_counter()

    write_depth_image(result, OUT / "real_plus_cg.exr")
    side = np.concatenate([photo.rgba, result.rgba], axis=1)
    write_preview_png(side, OUT / "real_plus_cg.png")

    hidden = (cg.rgba[..., 3] > 0) & (photo.z < cg.z)
    shadow = shadowed.channels.get("shadow", np.zeros(photo.shape))
    print(f"stereo import   {t1 - t0:6.2f} s")
    print(f"render sphere   {t2 - t1:6.2f} s")
    print(f"reshadow photo  {t3 - t2:6.2f} s")
    print(f"composite       {t4 - t3:6.2f} s")
    print(f"sphere pixels {int((cg.rgba[..., 3] > 0).sum())}, hidden by the bike")
    print(f"  {int(hidden.sum())}; photo pixels in the sphere's shadow (> 0.5)")
    print(f"  {int((shadow > 0.5).sum())}")
    print(f"wrote {OUT / 'real_plus_cg.exr'} and {OUT / 'real_plus_cg.png'}")


if __name__ == "__main__":
    main()
