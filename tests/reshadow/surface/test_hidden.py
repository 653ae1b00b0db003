"""reshadow.surface.hidden: surfaces continued behind occluders."""

from __future__ import annotations

import numpy as np
import pytest

from reshadow.surface import complete_hidden
from reshadow.surface.hidden import HIDDEN_MARGIN

H, W = 40, 30


def _pillar_scene(hide_rows):
    """A slanted pillar (inverse depth affine in the row) and a disc before it."""
    r, c = np.mgrid[:H, :W]
    w_true = 0.2 + 0.002 * r  # a plane seen with planar depth
    z_true = 1.0 / w_true
    pillar = (c >= 10) & (c < 18)
    z = np.where(pillar, z_true, np.inf).astype(np.float32)
    lab = np.where(pillar, 1, 0)
    disc = (r - hide_rows[0]) ** 2 + (c - 14) ** 2 < hide_rows[1] ** 2
    z[disc] = 1.0
    lab[disc] = 2
    return z, lab, z_true, pillar & disc


def test_pillar_hidden_by_disc_is_bridged():
    z, lab, z_true, hid = _pillar_scene((20, 8))
    hz, hl = complete_hidden(z, lab)
    assert (hl[hid] == 1).all()
    np.testing.assert_allclose(hz[hid], z_true[hid], rtol=1e-3)
    # nothing outside the disc's footprint
    assert not np.isfinite(hz[~(lab == 2)]).any()


def test_pillar_seen_on_one_side_is_extended_a_bounded_distance():
    # Disc covers the pillar's lower part: only the part above is seen
    z, lab, z_true, _ = _pillar_scene((36, 12))
    seen = int((lab[:, 14] == 1).sum())
    hz, hl = complete_hidden(z, lab)
    col = hl[:, 14] == 1
    assert 0 < col.sum() <= seen
    np.testing.assert_allclose(hz[:, 14][col], z_true[:, 14][col], rtol=1e-3)
    hz0, hl0 = complete_hidden(z, lab, reach=0)
    assert not (hl0 > 0).any()


def test_lone_sphere_gets_no_completion():
    r, c = np.mgrid[:H, :W]
    d2 = (r - 20.0) ** 2 + (c - 15.0) ** 2
    z = np.where(d2 < 100, 5.0 - np.sqrt(np.clip(100 - d2, 0, None)) / 10, np.inf)
    hz, hl = complete_hidden(z.astype(np.float32), np.isfinite(z).astype(int))
    assert not np.isfinite(hz).any() and not hl.any()


def test_extension_never_in_front_of_occluder(rng):
    z, lab, _, _ = _pillar_scene((20, 8))
    # A far wall seen around the pillar, and noise
    z = np.where(np.isfinite(z), z, 12.0).astype(np.float32)
    z *= 1 + 0.002 * rng.standard_normal(z.shape).astype(np.float32)
    lab = np.where(lab == 0, 3, lab)
    hz, hl = complete_hidden(z, lab)
    found = hl > 0
    assert found.any()
    assert (hz[found] > z[found] * (1 + HIDDEN_MARGIN) * (1 - 1e-6)).all()


def test_nan_and_no_depth_are_safe():
    z, lab, z_true, hid = _pillar_scene((20, 8))
    z[5, 12] = np.nan
    z[0, :] = 0.0
    z[25:27, 10:12] = np.inf
    hz, hl = complete_hidden(z, lab)
    assert np.isfinite(hz[hl > 0]).all()
    assert not (hl[~np.isfinite(z) | (z == 0)] > 0).any()
    assert np.isfinite(hz[hid]).sum() > 0


def test_bad_arguments():
    z = np.ones((4, 4), np.float32)
    with pytest.raises(ValueError, match="labels"):
        complete_hidden(z, np.ones((3, 4), int))
    with pytest.raises(ValueError, match="reach"):
        complete_hidden(z, np.ones((4, 4), int), reach=-1)


def test_reconstruct_hidden_adds_geometry_behind():
    from reshadow.camera import Camera
    from reshadow.surface import reconstruct

    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=W, height=H)
    z, lab, _, hid = _pillar_scene((20, 8))
    plain = reconstruct(z, cam, labels=lab)
    ext = reconstruct(z, cam, labels=lab, hidden="extend")
    assert len(ext.faces) > len(plain.faces)
    # the extra vertices all lie behind the disc (depth 1)
    extra = ext.vertices[len(plain.vertices) :]
    assert (cam.depth_of(extra) > 1.0).all()


def test_reconstruct_hidden_needs_the_regions():
    # without labels the image is one surface: nothing of it is hidden
    from reshadow.camera import Camera
    from reshadow.surface import reconstruct

    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=W, height=H)
    z, lab, _, _ = _pillar_scene((20, 8))
    plain = reconstruct(z, cam)
    ext = reconstruct(z, cam, hidden="extend")
    np.testing.assert_array_equal(ext.faces, plain.faces)
    np.testing.assert_array_equal(ext.vertices, plain.vertices)


@pytest.mark.parametrize("sampling", ["center", "corner"])
def test_crop_camera_keeps_the_rays(sampling):
    from reshadow.camera import Camera
    from reshadow.surface.reconstruction import _crop_camera

    cam = Camera.look_at(
        (0, 1, -3), (0.2, 0, 1), fov=50, width=W, height=H, sampling=sampling
    )
    z = np.linspace(2.0, 5.0, H * W).reshape(H, W)
    sub = _crop_camera(cam, 5, 23, 7, 19)
    np.testing.assert_allclose(
        sub.points(z[5:23, 7:19]), cam.points(z)[5:23, 7:19], rtol=1e-9, atol=1e-12
    )


@pytest.mark.slow
def test_scanner_is_loaded_from_numba_cache_in_a_new_process(tmp_path):
    # Regression: the scanner used to be built inside a function, so every
    # process compiled it again (about 4 s of each reshadow command)
    import os
    import subprocess
    import sys

    code = (
        "import numpy as np\n"
        "from reshadow.surface.hidden import complete_hidden\n"
        "from reshadow.surface import _hidden_kernels as k\n"
        "z = np.full((1, 9), 4.0, np.float32); z[0, 3:6] = 1.0\n"
        "complete_hidden(z, np.array([[1, 1, 1, 2, 2, 2, 1, 1, 1]]))\n"
        "print(sum(k.scan_all.stats.cache_hits.values()))\n"
    )
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    runs = [
        subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True
        )
        for _ in range(2)
    ]
    for run in runs:
        assert run.returncode == 0, run.stderr
    assert int(runs[1].stdout.split()[-1]) >= 1
