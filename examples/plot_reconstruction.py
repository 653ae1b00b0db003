"""Reconstructed surfaces seen from the side (thesis figs. 4.6 and 4.7).

A sphere sloping away from a corner-sampled camera is reconstructed the
standard way (jagged far edge: triangles with a null corner are dropped) and
with extrapolation (the "flanged" look: null corners take the cell's depth),
then rendered off-screen from a view rotated 70 degrees about the vertical.
Writes examples/out/reconstruction_standard.png, _extrapolate.png and
_mirror.png (the mirrored back surface).

    python examples/plot_reconstruction.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "out"


def sphere_depth(camera, centre=(0.0, 0.0, 6.0), radius=1.5):
    o, d = camera.rays()
    oc = o - np.asarray(centre)
    b = (oc * d).sum(-1)
    disc = b * b - ((oc * oc).sum(-1) - radius**2)
    with np.errstate(invalid="ignore"):
        t = -b - np.sqrt(disc)
    return np.where(disc > 0, t * d[..., 2], np.inf)


def main():
    import pyvista as pv

    from reshadow.camera import Camera
    from reshadow.surface import reconstruct

    pv.OFF_SCREEN = True
    cam = Camera.look_at(
        (0, 0, 0), (0, 0, 1), fov=30, width=48, height=48, sampling="corner"
    )
    z = sphere_depth(cam)
    OUT.mkdir(exist_ok=True)
    for name, kw in (
        ("standard", {}),
        ("extrapolate", {"extrapolate": True}),
        ("mirror", {"back": "mirror"}),
    ):
        mesh = reconstruct(z, cam, **kw)
        faces = np.hstack([np.full((len(mesh.faces), 1), 3), mesh.faces]).ravel()
        # Camera space is left-handed (+y up, +z forward): flip z for VTK
        v = mesh.vertices * [1, 1, -1]
        poly = pv.PolyData(v, faces)
        pl = pv.Plotter(off_screen=True, window_size=(640, 480))
        pl.add_mesh(poly, color="lightsteelblue", show_edges=True, edge_color="k")
        pl.camera_position = "xy"
        pl.camera.azimuth = 70
        pl.camera.elevation = 10
        pl.reset_camera()
        path = OUT / f"reconstruction_{name}.png"
        pl.screenshot(str(path))
        pl.close()
        print(f"{path}: {len(mesh.faces)} triangles")
    return 0


if __name__ == "__main__":
    sys.exit(main())
