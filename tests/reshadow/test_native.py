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


def _fresh_python(code: str) -> str:
    """What `code` prints, run in a fresh interpreter on this test's path."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.strip()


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
        native.points_at(z, (o, d), True, np.array([2]), np.array([0]),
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
    _camera_kernels.points_at(z.reshape(50, 100), (o, d), planar, rows, cols, at)
    np.testing.assert_array_equal(at, want[rows * 100 + cols])


@pytest.mark.parametrize("planar", [True, False])
def test_extent_along_is_the_points_extent_from_terms_and_arrays(planar):
    # A pass over every pixel makes each ray by row and column, from the
    # camera's terms or from its ray arrays: the same extent as numpy's
    # over the points, bit for bit
    h = -(-COMPILED_RAYS_MIN // 97) + 1  # the size the compiled passes make rays
    cam = Camera.look_at((0, 0, 0), (0.2, 0.1, 1), fov=50, width=97, height=h)
    z = np.random.default_rng(3).uniform(2, 9, cam.shape)
    z[::5, ::7] = np.inf
    axis = np.array([0.3, -0.5, 0.8])
    terms = cam.ray_source()
    assert len(terms) == 11
    got = _camera_kernels.extent_along(z, terms, planar, axis, 20.0)
    o, d = (a.reshape(-1, 3) for a in cam.rays())
    assert _camera_kernels.extent_along(z, (o, d), planar, axis, 20.0) == got
    with np.errstate(invalid="ignore"):
        zf = z.ravel()
        t = (zf - o[:, 2]) / d[:, 2] if planar else zf
        p = o + t[:, None] * d
        deep = o + ((20.0 - o[:, 2]) / d[:, 2])[:, None] * d
    ok = np.isfinite(zf)
    both = np.concatenate([p[ok], deep[ok]])
    v = both[:, 0] * axis[0] + both[:, 1] * axis[1] + both[:, 2] * axis[2]
    assert got == (v.min(), v.max(), np.abs(both).max())


def test_extent_along_several_axes_is_each_axis_extent():
    # Up to four axes in one pass: each one's extent as a pass of its own
    cam = Camera.look_at((0, 0, 0), (0.2, 0.1, 1), fov=50, width=97, height=40)
    z = np.random.default_rng(5).uniform(2, 9, cam.shape)
    z[::3, ::4] = np.nan
    axes = np.array([[0.3, -0.5, 0.8], [1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    rays = cam.ray_source()
    for k in (1, 2, 4):
        lo, hi, big = _camera_kernels.extent_along(z, rays, True, axes[:k])
        for j in range(k):
            one = _camera_kernels.extent_along(z, rays, True, axes[j])
            assert (lo[j], hi[j], big) == one
    with pytest.raises(ValueError, match="1 to 4 axes"):
        _camera_kernels.extent_along(z, rays, True, np.ones((5, 3)))


def test_masked_mean_is_numpys_mean_of_the_rows():
    # Row-by-row sums, as numpy reduces the first axis: bit for bit at any
    # length, with magnitudes that make the summation order show
    rng = np.random.default_rng(1)
    for n in (1, 7, 8, 9, 17, 1023, 4097, 123457):
        x = rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-8, 8, (n, 1))
        m = rng.random(n) < 0.7
        m[-1] = True
        np.testing.assert_array_equal(_kernels.masked_mean(x, m), x[m].mean(0))
    assert np.isnan(_kernels.masked_mean(np.ones((4, 3)), np.zeros(4, bool))).all()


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


def _components_by_label(valid, labels, connectivity):
    """Each label's connected components (OpenCV's), numbered in order of
    first appearance in row-major order."""
    import cv2

    comp = np.zeros(valid.shape, np.int64)
    top = 0
    for lab in np.unique(labels[valid]):
        n, c = cv2.connectedComponents(
            (valid & (labels == lab)).astype(np.uint8), connectivity=connectivity
        )
        comp[c > 0] = c[c > 0] + top
        top += n
    flat = comp.ravel()
    _, first = np.unique(flat, return_index=True)
    order = {int(flat[i]): k for k, i in enumerate(sorted(first[flat[first] > 0]))}
    return np.vectorize(lambda x: 0 if x == 0 else order[int(x)] + 1)(comp)


@pytest.mark.parametrize("connectivity", [4, 8])
@pytest.mark.parametrize("fill", [0.3, 0.6, 0.95])
def test_label_segments_are_each_labels_components_in_scan_order(connectivity, fill):
    # Runs of one label in each row, joined where they touch: the same
    # components and numbers as every label's pixel components (stripes,
    # blocks and single pixels of labels; runs that meet at a corner only)
    rng = np.random.default_rng(int(10 * fill) + connectivity)
    for h, w in [(1, 1), (1, 17), (23, 1), (31, 40)]:
        valid = rng.random((h, w)) < fill
        labels = rng.integers(0, 3, (h, w)) // 2 + 5 * (np.arange(w) // 7)
        out = np.empty(valid.shape, np.int32)
        _kernels.label_segments(valid, labels, out, connectivity=connectivity)
        np.testing.assert_array_equal(
            out, _components_by_label(valid, labels, connectivity)
        )
        _kernels.label_segments(valid, None, out, connectivity=connectivity)
        np.testing.assert_array_equal(
            out, _components_by_label(valid, np.zeros_like(labels), connectivity)
        )


@pytest.mark.parametrize("connectivity", [4, 8])
def test_several_components_is_label_segments_finding_two(connectivity):
    rng = np.random.default_rng(5)
    seen = set()
    for fill in np.linspace(0.05, 0.95, 40):
        h, w = rng.integers(1, 30, 2)
        valid = rng.random((h, w)) < fill
        out = np.empty(valid.shape, np.int32)
        _kernels.label_segments(
            valid, np.zeros(valid.shape, np.int64), out, connectivity=connectivity
        )
        want = bool(out.max(initial=0) > 1)
        assert _kernels.several_components(valid, connectivity) == want
        seen.add(want)
    assert seen == {True, False}
    # runs that meet only at a corner: one component when 8-connected
    diag = np.eye(4, dtype=bool)
    assert _kernels.several_components(diag, 4)
    assert not _kernels.several_components(diag, 8)
    assert not _kernels.several_components(np.zeros((3, 3), bool), 4)
    with pytest.raises(ValueError, match="`connectivity` must be 4 or 8, got 6"):
        _kernels.several_components(diag, 6)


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
    assert _fresh_python(code) == "False"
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


# --------------------------------------------------------------------------
# The draft preset's kernels (subsampled receivers, depth downsampling)


def test_upsample_fraction_checks_its_arguments():
    from reshadow.shadows.sparse import lattice as _samples

    depth = np.full((5, 7), 4.0)
    ys, xs = _samples(5, 2), _samples(7, 2)
    coarse = np.zeros((2, ys.size, xs.size))
    out = np.empty((2, 5, 7), np.float32)
    need = np.empty((5, 7), bool)
    args = [depth, ys, xs, 2, coarse, 0.02, 0.25, out, need, np.zeros((0, 0), bool)]

    def call(**kw):
        names = "depth ys xs step coarse rel spread out need todo".split()
        pairs = zip(names, args, strict=True)
        native.upsample_fraction(*[kw.get(n, a) for n, a in pairs])

    call()
    assert not need.any() and (out == 0).all()
    with pytest.raises(TypeError, match=r"`depth` must be float32 or float64"):
        call(depth=depth.astype(np.int64))
    with pytest.raises(TypeError, match=r"`ys` must be int64"):
        call(ys=ys.astype(np.int32))
    with pytest.raises(TypeError, match=r"`coarse` must be float64"):
        call(coarse=coarse.astype(np.float32))
    with pytest.raises(TypeError, match=r"`out` must be float32"):
        call(out=out.astype(np.float64))
    with pytest.raises(TypeError, match=r"`need` must be bool"):
        call(need=need.view(np.uint8))
    with pytest.raises(ValueError, match=r"`depth` must have 2 dimension"):
        call(depth=depth[None])
    with pytest.raises(ValueError, match=r"`coarse` has length 3 along axis 2"):
        call(coarse=coarse[:, :, :3])
    with pytest.raises(ValueError, match=r"`out` has length 1 along axis 0"):
        call(out=out[:1])
    with pytest.raises(ValueError, match=r"`need` has length 4 along axis 1"):
        call(need=np.empty((5, 4), bool))
    with pytest.raises(ValueError, match=r"`todo` must have shape \(5, 7\)"):
        call(todo=np.ones((5, 4), bool))
    with pytest.raises(TypeError, match=r"`todo` must be bool"):
        call(todo=np.ones((5, 7), np.uint8))
    with pytest.raises(ValueError, match=r"`step` must be >= 1"):
        call(step=0)
    with pytest.raises(IndexError, match=r"`xs` holds an index out of range"):
        call(xs=xs + 1)


def test_block_depth_checks_its_arguments():
    z = np.full((5, 7), 2.0, np.float32)
    labels = np.zeros((0, 0), np.int64)
    out = np.empty((3, 4), np.float32)
    lab = np.empty((3, 4), np.int64)
    native.block_depth(z, 2, labels, out, lab)
    # blocks past the image's edge: half covered keeps depth, a quarter not
    assert (out[:2] == 2.0).all() and (out[:, :3] == 2.0).all()
    assert out[2, 3] == np.inf and (lab == 0).all()
    with pytest.raises(TypeError, match=r"block_depth: `z` must be float32"):
        native.block_depth(z.astype(np.float64), 2, labels, out, lab)
    with pytest.raises(TypeError, match=r"`labels` must be int64"):
        native.block_depth(z, 2, labels.astype(np.int32), out, lab)
    with pytest.raises(TypeError, match=r"`lab` must be int64"):
        native.block_depth(z, 2, labels, out, lab.astype(np.float64))
    with pytest.raises(ValueError, match=r"`labels` has length 6 along axis 1"):
        native.block_depth(z, 2, np.zeros((5, 6), np.int64), out, lab)
    with pytest.raises(ValueError, match=r"`lab` has length 2 along axis 0"):
        native.block_depth(z, 2, labels, out, lab[:2])
    with pytest.raises(ValueError, match=r"`z` must have 2 dimension"):
        native.block_depth(z[0], 2, labels, out, lab)
    with pytest.raises(ValueError, match=r"`f` must be >= 1"):
        native.block_depth(z, 0, labels, out, lab)


def test_block_depth_is_the_harmonic_mean_of_the_label_of_the_nearest():
    from reshadow.shadows.backends._native_kernels import block_depth

    z = np.array([[2, 4, np.inf], [1, 8, 3]], np.float32)
    labels = np.array([[1, 2, 0], [2, 2, 1]])
    out = np.empty((1, 2), np.float32)
    lab = np.empty((1, 2), np.int64)
    block_depth(z, 2, labels, out, lab)
    # block 0: nearest 1 (label 2) -> pixels 4, 1, 8; block 1: a quarter
    # covered (pixels beyond the image have no depth)
    h = np.float32(1) / np.float32([4, 1, 8])
    assert out[0, 0] == np.float32(3 / h.astype(np.float64).sum())
    assert out[0, 1] == np.inf
    assert lab.tolist() == [[2, 1]]


def test_upsample_fraction_mixes_on_a_plane_and_marks_edges():
    from reshadow.shadows.backends._native_kernels import upsample_fraction
    from reshadow.shadows.sparse import lattice as _samples

    h, w, step = 9, 9, 4
    depth = np.full((h, w), 5.0, np.float32)
    depth[0, 8] = np.inf
    ys, xs = _samples(h, step), _samples(w, step)
    coarse = np.array([[[0.0, 0.1, 0.2], [0.1, 0.2, 0.3], [0.2, 0.3, 0.4]]])
    out = np.empty((1, h, w), np.float32)
    need = np.empty((h, w), bool)
    upsample_fraction(depth, ys, xs, step, coarse, 0.02, 0.25, out, need)
    assert np.isnan(out[0, 0, 8]) and not need[0, 8]
    # the cell beside the missing sample is marked, the others are bilinear
    assert need[1:4, 5:8].all() and not need[4:, :].any()
    rr, cc = np.mgrid[4:9, 0:9]
    np.testing.assert_allclose(out[0, 4:], (rr + cc) / 40, rtol=0, atol=1e-7)
    # With `todo` (here `need` itself) only its pixels are computed: they
    # leave it where they take the mix; the others keep `out` and `need`
    todo = np.zeros((h, w), bool)
    todo[5:7, 1:3] = todo[1, 5] = True
    keep = out.copy()
    out[0, 5:7, 1:3] = -1.0
    upsample_fraction(depth, ys, xs, step, coarse, 0.02, 0.25, out, todo, todo)
    assert todo[1, 5] and todo.sum() == 1
    np.testing.assert_array_equal(out, keep)


def test_draft_reshadow_loads_no_numba():
    # the draft preset's kernels (receiver subsampling, depth downsampling)
    # are C: a draft reshadow pays no JIT start-up
    code = (
        "import sys\n"
        "import reshadow.shadows\n"
        "from reshadow.testing import load_scene\n"
        "from reshadow.testing.render import render\n"
        "from reshadow.testing.scene import EXAMPLE_SCENES\n"
        "scene = load_scene(EXAMPLE_SCENES / 'ball_over_plane.toml')\n"
        "a, b = (render(scene, layers=[n], width=64, height=48, supersample=1)\n"
        "        for n in ('ball', 'plane'))\n"
        "for x in (a, b):\n"
        "    x.lights = [l for l in x.lights if l.type != 'dome']\n"
        "reshadow.shadows.reshadow_pair(a, b, quality='draft')\n"
        "print('numba' in sys.modules)\n"
    )
    assert _fresh_python(code) == "False"


def test_grid_normals_of_the_valid_pixels_are_those_of_the_masked_grid():
    # A curved grid with holes and pixels left out by the mask though their
    # points are finite: the normals of the NaN-masked copy, bit for bit
    rng = np.random.default_rng(11)
    h, w = 37, 45
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    p = np.stack([xx, yy, 10 + np.sin(0.3 * xx) * np.cos(0.2 * yy)], -1)
    p[rng.random((h, w)) < 0.05] = np.inf
    valid = np.isfinite(p).all(-1) & (rng.random((h, w)) < 0.8)
    want = np.empty((h * w, 3))
    _kernels.grid_normals(np.where(valid[..., None], p, np.nan), want)
    got = np.empty((int(valid.sum()), 3))
    _kernels.grid_normals_valid(p, valid, got)
    np.testing.assert_array_equal(got, want[valid.ravel()])
    assert np.isfinite(got).all(-1).mean() > 0.5
    with pytest.raises(ValueError, match="expected"):
        _kernels.grid_normals_valid(p, valid, np.empty((3, 3)))
