"""The compiled kernels (the ``_reshadow_native`` extension module).

Their arguments are checked at the boundary; their values agree with plain
numpy evaluations of the same rules; the default path loads no numba.
"""

import os
import subprocess
import sys

import _reshadow_native as native
import numpy as np
import pytest

from reshadow import _camera_kernels
from reshadow.camera import COMPILED_RAYS_MIN, Camera
from reshadow.surface import _kernels


def _rays(n, seed=0):
    rng = np.random.default_rng(seed)
    o = rng.normal(size=(n, 3))
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d[:, 2] = np.abs(d[:, 2]) + 0.1  # every ray into the scene
    return o, d


# --------------------------------------------------------------------------
# Boundary checks


def test_wrong_dtype_is_a_type_error_naming_the_argument():
    z = np.ones(4, np.float32)
    o, d = _rays(4)
    with pytest.raises(TypeError, match=r"points: `depth` must be float64"):
        native.points(z, o, d, True, np.empty((4, 3)))


def test_wrong_output_dtype_is_a_type_error():
    p = np.zeros((3, 3))
    with pytest.raises(TypeError, match=r"finite_rows: `out` must be bool"):
        native.finite_rows(p, np.empty(3, np.int8))


def test_int32_indices_are_refused_int64_taken():
    p = np.zeros((2, 2, 3))
    rows = np.zeros(1, np.int32)
    with pytest.raises(TypeError, match=r"`rows` must be int64"):
        native.grid_normals_at(p, rows, rows, np.empty((1, 3)))
    # the Python entry point converts
    out = np.empty((1, 3))
    _kernels.grid_normals_at(p, rows, rows, out)
    assert np.isnan(out).all()  # a flat grid has no normal


def test_non_contiguous_is_a_value_error_naming_the_argument():
    o, d = _rays(8)
    z = np.ones(16)[::2]
    with pytest.raises(ValueError, match=r"points: `depth` must be C-contiguous"):
        native.points(z, o, d, True, np.empty((8, 3)))
    out = np.empty((8, 6))[:, :3]
    with pytest.raises(ValueError, match=r"`out` must be C-contiguous"):
        native.points(np.ones(8), o, d, True, out)


def test_wrong_shape_is_a_value_error_naming_the_argument():
    o, _ = _rays(5)
    _, d = _rays(4)
    with pytest.raises(ValueError, match=r"`direction` has length 4 along axis 0"):
        native.points(np.ones(5), o, d, True, np.empty((5, 3)))
    with pytest.raises(ValueError, match=r"`p` must have 3 dimension"):
        native.grid_normals(np.zeros((4, 3)), np.empty((4, 3)))
    with pytest.raises(ValueError, match=r"`out` has length 2 along axis 1"):
        native.grid_normals(np.zeros((2, 2, 3)), np.empty((4, 2)))


def test_read_only_output_and_non_buffer_are_refused():
    out = np.empty(3, bool)
    out.flags.writeable = False
    with pytest.raises(ValueError, match=r"`out` \(an output\) is read-only"):
        native.finite_rows(np.zeros((3, 3)), out)
    with pytest.raises(TypeError, match=r"`p` must be a float64 array"):
        native.finite_rows([[0.0, 0.0, 0.0]], np.empty(1, bool))


def test_out_of_range_indices_are_an_index_error():
    z = np.ones((2, 2))
    o, d = _rays(4)
    with pytest.raises(IndexError, match=r"points_at"):
        native.points_at(z, o, d, True, np.array([2]), np.array([0]),
                         np.empty((1, 3)))  # fmt: skip
    with pytest.raises(IndexError, match=r"compact"):
        native.compact(3, np.array([[0, 1, 3]]), np.empty(3, bool),
                       np.empty((1, 3), np.int32))  # fmt: skip


def test_gather_faces_checks_the_number_of_rows():
    cid = np.zeros((1, 1, 4), np.int64)
    keep = np.ones((1, 1, 4), bool)
    with pytest.raises(ValueError, match=r"`out` has 3 rows, `keep` holds 4"):
        native.gather_faces(cid, np.zeros((1, 1), np.int64), keep,
                            np.empty((3, 3), np.int64))  # fmt: skip


# --------------------------------------------------------------------------
# Values against plain numpy


@pytest.mark.parametrize("planar", [True, False])
def test_points_are_origin_plus_t_direction(planar):
    n = 5000  # above the size the loop goes parallel
    o, d = _rays(n)
    z = np.random.default_rng(1).uniform(1, 10, n)
    z[::7] = np.inf
    z[::11] = np.nan
    out = np.empty((n, 3))
    _camera_kernels.points(z, o, d, planar, out)
    with np.errstate(invalid="ignore"):
        t = (z - o[:, 2]) / d[:, 2] if planar else z
        want = o + t[:, None] * d
    want[~np.isfinite(z)] = np.nan
    np.testing.assert_array_equal(out, want)
    rows, cols = np.array([0, 3, 49]), np.array([99, 7, 0])
    at = np.empty((3, 3))
    _camera_kernels.points_at(z.reshape(50, 100), o, d, planar, rows, cols, at)
    np.testing.assert_array_equal(at, want[rows * 100 + cols])


def test_grid_normals_of_a_tilted_plane():
    h, w = 60, 80
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    # z = 10 + 0.5 x - 0.25 y: normal +-(0.5, -0.25, -1) / |.|, camera-facing
    p = np.stack([xx, yy, 10 + 0.5 * xx - 0.25 * yy], -1)
    p[10, 10] = np.nan  # a hole: its neighbours use one-sided differences
    out = np.empty((h * w, 3))
    _kernels.grid_normals(p, out)
    want = np.array([0.5, -0.25, -1.0]) / np.linalg.norm([0.5, -0.25, -1.0])
    got = out.reshape(h, w, 3)
    assert np.isnan(got[10, 10]).all()
    ok = np.ones((h, w), bool)
    ok[10, 10] = False
    np.testing.assert_allclose(got[ok], np.broadcast_to(want, (ok.sum(), 3)),
                               rtol=0, atol=1e-14)  # fmt: skip


def test_finite_rows_is_isfinite_all():
    rng = np.random.default_rng(2)
    p = rng.normal(size=(10000, 3))
    p[rng.random(p.shape) < 0.05] = np.inf
    p[rng.random(p.shape) < 0.05] = np.nan
    out = np.empty(len(p), bool)
    _kernels.finite_rows(p, out)
    np.testing.assert_array_equal(out, np.isfinite(p).all(1))


def test_label_segments_match_connected_components_on_one_label():
    import cv2

    rng = np.random.default_rng(3)
    valid = rng.random((40, 50)) < 0.55
    out = np.empty(valid.shape, np.int32)
    _kernels.label_segments(valid, np.zeros(valid.shape, np.int64), out)
    _, want = cv2.connectedComponents(valid.astype(np.uint8), connectivity=8)
    np.testing.assert_array_equal(out, want)  # both number in scan order


def test_compact_renumbers_over_used_vertices():
    faces = np.array([[5, 2, 7], [7, 2, 9]])
    used, out = _kernels.compact(10, faces)
    np.testing.assert_array_equal(np.flatnonzero(used), [2, 5, 7, 9])
    remap = np.cumsum(used) - 1
    np.testing.assert_array_equal(out, remap[faces])
    assert out.dtype == np.int32


# --------------------------------------------------------------------------
# Start-up


def test_default_path_loads_no_numba():
    # the kernels of reconstruction and of the camera's points are C: a
    # reshadow run whose layers need no segmentation pays no JIT start-up
    code = (
        "import sys\n"
        "import numpy as np\n"
        "from reshadow.camera import Camera\n"
        "from reshadow.surface import reconstruct\n"
        "cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=8, height=6)\n"
        "z = np.full((6, 8), 5.0)\n"
        "z[2, 3] = np.inf\n"
        "mesh = reconstruct(z, cam)\n"
        "assert len(mesh.faces) > 0\n"
        "big = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=320, height=240)\n"
        "p = big.points(np.full((240, 320), 5.0))\n"
        "assert np.isfinite(p).all()\n"
        "print('numba' in sys.modules)\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "False"
    assert 320 * 240 >= COMPILED_RAYS_MIN  # so the points came from the C loop


def test_camera_points_use_the_compiled_loop_at_size():
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=40, width=320, height=240)
    z = np.random.default_rng(4).uniform(2, 9, (240, 320))
    o, d = cam.rays()
    with np.errstate(invalid="ignore"):
        t = (z - o[..., 2]) / d[..., 2]
    np.testing.assert_array_equal(cam.points(z), o + t[..., None] * d)


def test_jump_fields_take_an_axis_and_refuse_others():
    d = np.zeros((4, 5), np.float32)
    out = np.empty((4, 5), np.float32)
    with pytest.raises(ValueError, match="pair_excess: `axis` must be 0 or 1"):
        native.pair_excess(d, 2, out)
    with pytest.raises(ValueError, match="out"):
        native.pixel_field(d, d, 0, out)  # axis 0 needs (5, 5)
    with pytest.raises(TypeError, match="d"):
        native.pair_excess(d.astype(np.float64), 1, out)
