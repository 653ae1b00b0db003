"""Reconstructed surfaces seen from the side (thesis figs. 4.6 and 4.7).

A sphere sloping away from a corner-sampled camera is reconstructed the
standard way (jagged far edge: triangles with a null corner are dropped) and
with extrapolation (the "flanged" look: null corners take the cell's depth),
then rendered off-screen from a view rotated 70 degrees about the vertical.
Writes examples/out/reconstruction_standard.png, _extrapolate.png and
_mirror.png (the mirrored back surface); then a box seen from above a
corner, closed by the mirror (too deep: its top face mirrors far behind it)
and by facet slabs (the box itself): _box_mirror.png, _box_slab.png.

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


def box_depth(camera, centre=(0.0, 0.0, 6.0), half=(1.0, 0.7, 0.8), angles=(30, 35)):
    """Planar depth of an oriented box (rotated about x, then y)."""
    ax, ay = np.radians(angles)
    rx = np.array(
        [[1, 0, 0], [0, np.cos(ax), -np.sin(ax)], [0, np.sin(ax), np.cos(ax)]]
    )
    ry = np.array(
        [[np.cos(ay), 0, np.sin(ay)], [0, 1, 0], [-np.sin(ay), 0, np.cos(ay)]]
    )
    axes = (ry @ rx).T
    o, d = camera.rays()
    oc = (o - np.asarray(centre)) @ axes.T
    dd = d @ axes.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-np.asarray(half) - oc) / dd
        t2 = (np.asarray(half) - oc) / dd
    tn = np.minimum(t1, t2).max(-1)
    tf = np.maximum(t1, t2).min(-1)
    return np.where(tf > np.maximum(tn, 0), tn * d[..., 2], np.inf)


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
    box_cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=48, height=36)
    zb = box_depth(box_cam)
    for name, kw in (
        ("standard", {}),
        ("extrapolate", {"extrapolate": True}),
        ("mirror", {"back": "mirror"}),
        ("box_mirror", {"back": "mirror"}),
        ("box_slab", {"back": "slab"}),
    ):
        if name.startswith("box"):
            mesh = reconstruct(zb, box_cam, **kw)
        else:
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
