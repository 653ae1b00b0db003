"""Hard cases of shadow rays: far coordinates, grazing light and view, lights.

Why hard: shadow-ray origins sit on the receiver surface, so a fixed epsilon
is below one float32 ULP once |x| reaches 1e4..1e6, and grazing rays leave
the surface so slowly that any error shows as acne or stripes.
What is correct: a lone plane is never shadowed by itself, wherever it is; a
shadow that must be there is there; the boundary moves continuously.
"""

import numpy as np
import pytest
from _scenes import ground_depth, layer, point_light, square_depth

from reshadow.camera import Camera
from reshadow.shadows import reshadow_pair
from reshadow.shadows.caster import shadow_fraction
from reshadow.surface import reconstruct

pytest.importorskip("embreex")


@pytest.mark.parametrize("far", [1e4, 1e5, 1e6])
def test_translated_pair_has_no_false_shadow(far):
    """The whole scene, camera and lights moved by `far`: same result as at 0."""

    def run(shift):
        eye = np.array([0.0, 5.0, 6.0]) + shift
        cam = Camera.look_at(
            eye, np.array([0.0, 0, 0]) + shift, fov=40, width=40, height=30
        )
        light = point_light(np.array([1.5, 8.0, 1.0]) + shift)
        plane = layer(cam, ground_depth(cam, shift), lights=[light])
        sq = layer(cam, square_depth(cam, np.array([0, 1.0, 0]) + shift, 0.6))
        _, recv = reshadow_pair(sq, plane, mutual=False, filter="none", back="none")
        return recv.channels["shadow"]

    base, moved = run(0.0), run(far)
    assert np.nanmax(base) == 1.0  # the square's shadow is there
    # Float32 ray origins at 1e6 are rounded to 0.06: a pixel of the shadow's
    # outline may flip, nothing else
    flips = np.count_nonzero((base > 0.5) != (moved > 0.5))
    assert flips <= 0.05 * np.count_nonzero(base > 0.5)
    # And no pixel outside the outline's neighbourhood is shadowed
    from scipy.ndimage import binary_dilation

    near = binary_dilation(base > 0.5, iterations=2)
    assert not np.any((moved > 0.5) & ~near)


@pytest.mark.parametrize("elevation", [0.2, 0.5, 0.9])
def test_grazing_light_no_acne(elevation):
    cam = Camera.look_at((0, 2.0, 8.0), (0, 0, 0), fov=40, width=48, height=36)
    z = ground_depth(cam)
    a = np.radians(elevation)
    light = point_light((100 * np.cos(a), 100 * np.sin(a), -3.0))
    light = light.transformed(cam.world_to_camera)
    f = shadow_fraction(cam.points(z), reconstruct(z, cam), [light])
    assert np.nanmax(f) == 0.0


def test_grazing_view_no_stripes():
    """A plane seen 1 degree above edge-on, lit from above: never self-shadowed."""
    cam = Camera.look_at(
        (0, 0.1, 6.0),
        (0, 0.1 - 6 * np.tan(np.radians(1)), 0),
        fov=30,
        width=64,
        height=48,
    )
    z = ground_depth(cam)
    assert np.isfinite(z).sum() > 100
    light = point_light((0.5, 5.0, 0.0)).transformed(cam.world_to_camera)
    f = shadow_fraction(cam.points(z), reconstruct(z, cam), [light])
    assert np.nanmax(f) == 0.0


def test_shadow_boundary_moves_continuously():
    """As the light moves by small steps, the shadow area changes by small steps."""
    cam = Camera.look_at((0, 4.0, 8.0), (0, 0, 0), fov=45, width=64, height=48)
    plane = ground_depth(cam)
    sq = square_depth(cam, (0, 1.0, 0), 1.0)
    mesh = reconstruct(sq, cam)
    pts = cam.points(plane)
    areas = []
    for x in np.linspace(-1.0, 1.0, 21):
        light = point_light((x, 5.0, 1.0)).transformed(cam.world_to_camera)
        areas.append(np.nansum(shadow_fraction(pts, mesh, [light]) > 0.5))
    areas = np.array(areas, float)
    assert areas.min() > 80
    steps = np.abs(np.diff(areas))
    assert steps.max() <= 0.1 * areas.mean()  # no jump: no missing or extra band


@pytest.mark.parametrize("offset", [0.0, 1e5])
def test_rays_through_grid_vertices_and_edges_find_the_caster(offset):
    """Rays aimed exactly at the interior vertices and edges of the grid mesh."""
    from reshadow.shadows.lights import Light

    cam = Camera.look_at(
        (offset, 4.0, offset + 3.0),
        (offset, 1.0, offset),
        fov=40,
        width=32,
        height=24,
    )
    mesh = reconstruct(square_depth(cam, (offset, 1.0, offset), 1.0), cam)
    v, f = mesh.vertices, mesh.faces
    # Interior edges are shared by two faces; boundary ones may graze past
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), 1)
    uniq, n = np.unique(edges, axis=0, return_counts=True)
    inner = uniq[n == 2]
    on_boundary = np.zeros(len(v), bool)
    on_boundary[uniq[n == 1].ravel()] = True
    inner = inner[~on_boundary[inner].any(1)]
    verts = np.unique(inner.ravel())
    targets = np.concatenate([v[verts], 0.5 * (v[inner[:, 0]] + v[inner[:, 1]])])
    # Silhouette pixels have sliver triangles: keep targets a pixel inside
    from scipy.spatial import cKDTree

    edge_len = np.median(np.linalg.norm(v[inner[:, 0]] - v[inner[:, 1]], axis=1))
    gap, _ = cKDTree(v[on_boundary]).query(targets)
    targets = targets[gap > 2 * edge_len]
    light = cam.to_camera(np.array([offset + 0.3, 6.0, offset + 0.2]))
    # Receivers beyond each target on the line from the light through it
    recv = targets + 0.5 * (targets - light)
    blocked = shadow_fraction(
        recv, mesh, [Light("point", position=tuple(light))], normals=None
    )
    assert blocked.size > 200 and np.all(blocked == 1.0)
