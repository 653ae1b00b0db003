"""Hard cases of the reconstruction: sentinels, tiny inputs, quantized terraces.

Why hard: every no-depth form must drop exactly the triangles that touch it;
inputs with one pixel or one row give only degenerate triangles; quantized
depth turns a tilted plane into terraces whose risers could shadow the plane.
What is correct: triangle counts independent of the sentinel; empty meshes
(no crash) passed through; terraces within half a step and no self-shadow.
"""

import logging

import numpy as np
import pytest
from _scenes import ground_depth, layer, point_light, square_depth

from reshadow.camera import Camera
from reshadow.image import DepthImage
from reshadow.io import read_depth_image, write_depth_image
from reshadow.shadows import reshadow_pair
from reshadow.shadows.caster import shadow_fraction
from reshadow.surface import reconstruct

pytest.importorskip("embreex")


@pytest.fixture
def cam():
    return Camera.look_at((0, 4.0, 5.0), (0, 0, 0), fov=45, width=20, height=16)


def _holes(z):
    z = z.copy()
    z[3, 4] = z[7, 11] = z[10, 2:6] = np.inf
    return z


@pytest.mark.parametrize("form", ["inf", "nan", "zero", "quantized"])
def test_every_sentinel_drops_the_same_triangles(cam, tmp_path, form):
    z = _holes(ground_depth(cam))
    expected = len(reconstruct(z, cam).faces)
    path = tmp_path / ("s.tif" if form == "quantized" else "s.exr")
    zz = z.copy()
    if form == "nan":
        zz[~np.isfinite(z)] = np.nan
    elif form == "zero":
        zz[~np.isfinite(z)] = 0.0
    img = DepthImage(None, zz, cam)
    write_depth_image(img, path, **({"zbytes": 4} if form == "quantized" else {}))
    back = read_depth_image(path, zeroisinf=form == "zero")
    assert np.array_equal(np.isfinite(back.z), np.isfinite(z))
    mesh = reconstruct(back.z, back.camera)
    assert len(mesh.faces) == expected
    assert np.isfinite(mesh.vertices).all()


@pytest.mark.parametrize("sampling", ["center", "corner"])
def test_sentinel_count_is_exact(sampling):
    cam = Camera.look_at((0, 0, 5), (0, 0, 0), width=6, height=5, sampling=sampling)
    z = np.linspace(4, 6, 30).reshape(5, 6) + np.linspace(0, 1, 6)
    full = len(reconstruct(z, cam).faces)
    z2 = z.copy()
    z2[2, 3] = np.nan
    hole = len(reconstruct(z2, cam).faces)
    if sampling == "center":
        # Centre sampling: the null pixel's four triangles go, no others
        # (its neighbours' corners average the remaining valid centres)
        # (the image's four corner pixels lose the two triangles at their
        # outer corner, which averages only the pixel itself: degenerate)
        assert full == 4 * 30 - 8 and hole == full - 4
    else:
        # Corner sampling: the four cells sharing the null corner lose the
        # triangles that use it (two each)
        assert full == 4 * 4 * 5 and hole == full - 8


@pytest.mark.parametrize(
    "valid",
    ["pixel", "row", "column", "empty"],
)
def test_tiny_casters_give_empty_meshes_and_pass_through(cam, valid, caplog):
    z = np.full(cam.shape, np.inf, np.float32)
    if valid == "pixel":
        z[5, 5] = 3.0
    elif valid == "row":
        z[5, 3:15] = 3.0
    elif valid == "column":
        z[2:12, 7] = 3.0
    mesh = reconstruct(z, cam)
    assert mesh.is_empty and np.isfinite(mesh.vertices).all()
    plane = layer(cam, ground_depth(cam), lights=[point_light((0, 5, 0))])
    with caplog.at_level(logging.INFO):
        _, recv = reshadow_pair(layer(cam, z), plane, mutual=False)
    np.testing.assert_array_equal(recv.rgba, plane.rgba)
    assert "no surface" in caplog.text


@pytest.mark.parametrize("nbytes", [1, 2])
@pytest.mark.parametrize("light", [(6.0, 2.0, -1.0), (6.0, 0.5, -1.0), (0, 1, -8)])
def test_quantized_tilted_plane_terraces(tmp_path, nbytes, light):
    from reshadow.surface import deterrace, quantization_offset

    cam = Camera.look_at((0, 3.0, 6.0), (0, 0, 0), fov=50, width=64, height=48)
    z = ground_depth(cam)
    write_depth_image(DepthImage(None, z, cam), tmp_path / "q.tif", zbytes=nbytes)
    q = read_depth_image(tmp_path / "q.tif")
    step = q.zstep
    assert step == pytest.approx(np.ptp(z[np.isfinite(z)]) / (2 ** (8 * nbytes) - 2))
    ok = np.isfinite(z)
    assert np.abs(q.z[ok] - z[ok]).max() <= 0.5 * step * (1 + 1e-4)
    lt = point_light(light).transformed(cam.world_to_camera)
    # The terraces as stored shadow the plane itself at grazing light ...
    raw = shadow_fraction(cam.points(q.z), reconstruct(q.z, cam), [lt])
    # ... their smoothed geometry, with rays one step off, does not
    smooth = deterrace(q.z, step)
    assert np.abs(smooth[ok] - q.z[ok]).max() <= 0.5 * step * (1 + 1e-9)
    assert np.sqrt(np.mean((smooth[ok] - z[ok]) ** 2)) < np.sqrt(
        np.mean((q.z[ok] - z[ok]) ** 2)
    )
    f = shadow_fraction(
        cam.points(smooth),
        reconstruct(smooth, cam),
        [lt],
        offset=quantization_offset(step),
    )
    assert np.nanmax(f) == 0.0
    if nbytes == 1:
        assert np.nanmax(raw) > 0  # the case is real


def test_depth_jump_builds_no_stretched_triangles_with_labels(cam):
    """1 m in front of 10 m: with labels no triangle spans the jump."""
    from segmentation import segment_depth

    z = np.full(cam.shape, 10.0, np.float32)
    z[4:12, 6:14] = 1.0
    labels = segment_depth(z, camera=cam)
    assert len(np.unique(labels[labels > 0])) == 2
    mesh = reconstruct(z, cam, labels=labels)
    zs = mesh.vertices[mesh.faces][..., 2]
    assert (zs.max(1) / zs.min(1)).max() < 1.5  # nothing joins 1 and 10
    plain = reconstruct(z, cam)
    zp = plain.vertices[plain.faces][..., 2]
    assert (zp.max(1) / zp.min(1)).max() > 3  # the curtain the labels remove


def test_square_over_plane_shadow_only_from_real_geometry():
    cam = Camera.look_at((0, 4.0, 5.0), (0, 0, 0), fov=45, width=80, height=64)
    sq = square_depth(cam, (0, 1.0, 0), 0.8)
    plane = ground_depth(cam)
    a = layer(cam, sq)
    b = layer(cam, plane, lights=[point_light((0, 6.0, 0))])
    _, recv = reshadow_pair(a, b, mutual=False, filter="none", back="none")
    shadow = recv.channels["shadow"] > 0.5
    # Analytic: from a light straight above, the square's shadow is the
    # square scaled by 6 / 5 on the plane
    pts = cam.to_world(cam.points(plane))
    inside = (np.abs(pts[..., 0]) <= 0.96) & (np.abs(pts[..., 2]) <= 0.96)
    seen = np.isfinite(sq)
    truth, got = inside & ~seen, shadow & ~seen
    # Centre-sampled reconstruction ends half a pixel inside the silhouette:
    # the outline may differ by a pixel, nothing more
    from scipy.ndimage import binary_dilation, binary_erosion

    assert truth.sum() > 300
    assert not np.any(got & ~binary_dilation(truth, iterations=1))
    assert not np.any(binary_erosion(truth, iterations=2) & ~got)
