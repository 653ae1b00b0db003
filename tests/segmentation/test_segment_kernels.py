"""The compiled crease and merge passes (segmentation._segment_kernels).

Each agrees with a plain numpy / SciPy evaluation of the same rule, bit for
bit, on small synthetic inputs and at their edges (empty, no usable pixel,
one pixel, node numbers out of range).
"""

import numpy as np
import pytest

from segmentation._segment_kernels import crease_pixels, label_components, turn_excess
from segmentation.canny_depth import _excess, _shifted


def _turn_excess_numpy(points, usable, axis):
    """The numpy form of the turn excess (creases._turn_excess's rule)."""
    p = points if axis == 1 else points.transpose(1, 0, 2)
    ok = usable if axis == 1 else usable.T
    h, w = ok.shape
    turn = np.full((h, max(w - 1, 0)), np.nan, np.float32)
    if w >= 4:
        t = p[:, 1:] - p[:, :-1]
        a, b = t[:, : w - 3], t[:, 2:]
        with np.errstate(invalid="ignore", divide="ignore"):
            cos = np.einsum("ijk,ijk->ij", a, b) / (
                np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1)
            )
        ang = np.degrees(np.arccos(np.clip(cos, -1, 1)))
        good = ok[:, : w - 3] & ok[:, 1 : w - 2] & ok[:, 2 : w - 1] & ok[:, 3:]
        turn[:, 1 : w - 2] = np.where(good, ang, np.nan)
    ex = _excess(turn, *_shifted(turn, 1, 2))
    out = np.zeros((h, w), np.float32)
    out[:, : w - 1] = ex
    return out if axis == 1 else out.T


def _crease_pixels_numpy(points, usable, angle):
    """The numpy form of creases._crease_pixels: NMS of each axis's excess."""
    usable = usable & np.isfinite(points).all(-1)
    out = np.zeros(usable.shape, bool)
    for axis in (0, 1):
        s = _turn_excess_numpy(points, usable, axis)
        before = np.zeros_like(s)
        after = np.zeros_like(s)
        if axis == 1:
            before[:, 1:], after[:, :-1] = s[:, :-1], s[:, 1:]
        else:
            before[1:], after[:-1] = s[:-1], s[1:]
        out |= (s > angle) & (s > before) & (s >= after)
    return out & usable


def _surface(h, w, seed=0):
    """Points of a bumpy surface with creases, holes and repeated points."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    z = 5 + 0.3 * np.abs(x - w / 3) + 0.1 * np.sin(y) + rng.normal(0, 0.01, (h, w))
    pts = np.stack([x * z / 50, y * z / 50, z], axis=-1)
    pts[rng.random((h, w)) < 0.03] = np.nan
    if h > 2 and w > 2:
        pts[1, 1] = pts[1, 2]  # a zero tangent: 0 / 0
    usable = np.isfinite(pts).all(-1) & (rng.random((h, w)) > 0.05)
    return pts, usable


@pytest.mark.parametrize("axis", [0, 1])
@pytest.mark.parametrize("shape", [(40, 53), (7, 4), (4, 7), (3, 9), (1, 1), (5, 1)])
def test_turn_excess_matches_numpy(axis, shape):
    pts, usable = _surface(*shape)
    fast = turn_excess(pts, usable, axis)
    assert fast.dtype == np.float32 and fast.shape == shape
    np.testing.assert_array_equal(fast, _turn_excess_numpy(pts, usable, axis))


@pytest.mark.parametrize("angle", [0.5, 20.0, 20.1])
@pytest.mark.parametrize("shape", [(40, 53), (7, 4), (3, 9), (1, 1), (0, 4)])
def test_crease_pixels_match_numpy(shape, angle):
    pts, usable = _surface(*shape, seed=3)
    fast = crease_pixels(pts, usable, angle)
    assert fast.dtype == bool and fast.shape == shape
    np.testing.assert_array_equal(fast, _crease_pixels_numpy(pts, usable, angle))


def test_crease_pixels_finds_the_ridge_not_the_nan():
    h, w = 6, 12
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    pts = np.stack([x, y, 10 + np.abs(x - 5)], axis=-1)
    everywhere = np.ones((h, w), bool)
    out = crease_pixels(pts, everywhere, 20.0)
    assert out.any(axis=1).all() and not out[:, :3].any() and not out[:, 8:].any()
    pts[:] = np.nan  # no finite point: nothing usable
    assert not crease_pixels(pts, everywhere, 20.0).any()


def test_turn_excess_sees_a_crease():
    # A roof: the surface turns by 90 degrees along the rows at column 5
    h, w = 6, 12
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    pts = np.stack([x, y, 10 + np.abs(x - 5)], axis=-1)
    ex = turn_excess(pts, np.ones((h, w), bool), 1)
    assert np.all(ex[:, 4:6].max(axis=1) > 80)
    # flat on either side: no turn, nothing in excess
    assert ex[:, :2].max() <= 0 and ex[:, 9:].max() <= 0


@pytest.mark.parametrize("axis", [0, 1])
def test_turn_excess_edges(axis):
    # empty, every point NaN, nothing usable: all 0, as the numpy form
    for shape in [(0, 0), (0, 5), (5, 0)]:
        pts = np.zeros((*shape, 3))
        assert turn_excess(pts, np.ones(shape, bool), axis).shape == shape
    pts = np.full((6, 7, 3), np.nan)
    np.testing.assert_array_equal(
        turn_excess(pts, np.ones((6, 7), bool), axis), np.zeros((6, 7), np.float32)
    )
    pts, _ = _surface(6, 7)
    none = np.zeros((6, 7), bool)
    np.testing.assert_array_equal(
        turn_excess(pts, none, axis), _turn_excess_numpy(pts, none, axis)
    )


def test_turn_kernels_check_their_arguments():
    import _reshadow_native as native

    with pytest.raises(TypeError, match="`out` must be bool"):
        native.crease_pixels(
            np.zeros((4, 5, 3)), np.ones((4, 5), bool), 20.0, np.empty((4, 5))
        )
    with pytest.raises(TypeError, match="`usable` must be bool"):
        native.crease_pixels(
            np.zeros((4, 5, 3)), np.ones((4, 5)), 20.0, np.empty((4, 5), bool)
        )

    pts = np.zeros((4, 5, 3))
    with pytest.raises(ValueError, match="`axis` must be 0 or 1"):
        native.turn_excess(pts, np.ones((4, 5), bool), 2, np.empty((4, 5), np.float32))
    with pytest.raises(ValueError, match="`points` has length"):
        native.turn_excess(pts, np.ones((4, 6), bool), 1, np.empty((4, 6), np.float32))
    with pytest.raises(TypeError, match="`out` must be float32"):
        native.turn_excess(pts, np.ones((4, 5), bool), 1, np.empty((4, 5)))


def _components_scipy(a, b, n):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    g = coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
    return connected_components(g, directed=False)[1]


def _same_partition(x, y):
    # equal up to renumbering, both ways
    pairs = set(zip(x.tolist(), y.tolist(), strict=True))
    return len(pairs) == len(set(x.tolist())) == len(set(y.tolist()))


@pytest.mark.parametrize("seed", range(4))
def test_label_components_match_scipy(seed):
    rng = np.random.default_rng(seed)
    n = 200
    m = int(rng.integers(0, 300))
    a = rng.integers(0, n, m)
    b = rng.integers(0, n, m)
    comp = label_components(a, b, n)
    ref = _components_scipy(a, b, n)
    assert _same_partition(comp, ref)
    # numbered by each component's smallest node, so in SciPy's order
    assert np.all(comp[comp] == comp) and np.all(comp <= np.arange(n))
    _, first = np.unique(comp, return_index=True)
    np.testing.assert_array_equal(ref[first], np.arange(len(first)))


def test_label_components_edges():
    assert label_components([], [], 0).shape == (0,)
    np.testing.assert_array_equal(label_components([], [], 3), [0, 1, 2])
    np.testing.assert_array_equal(label_components([0], [0], 1), [0])  # a loop
    np.testing.assert_array_equal(label_components([4, 3], [2, 4], 5), [0, 1, 2, 2, 2])
    with pytest.raises(IndexError, match="out of range"):
        label_components([0, 5], [1, 1], 5)
    with pytest.raises(IndexError, match="out of range"):
        label_components([-1], [1], 5)
    with pytest.raises(IndexError, match="out of range"):
        label_components([2**40], [1], 5)  # beyond any int32 label
    with pytest.raises(ValueError, match="one length"):
        label_components([0, 1], [1], 5)


def _depth_camera(kind, w, h, depth):
    from reshadow.camera import Camera

    if kind == "orthographic":
        w2n = np.zeros((4, 4))
        w2n[0, 0], w2n[1, 1], w2n[3, 0], w2n[3, 1], w2n[3, 3] = 0.1, -0.1, 0.5, 0.5, 1
        w2n[2, 2] = 1
        return Camera(np.eye(4), w2n, w, h, depth=depth)
    cam = Camera.look_at((1, 2, 5), (0, 0, 0), fov=50, width=w, height=h, depth=depth)
    if kind == "shifted":
        # float32 round-off of a header: the eye a hair off the origin
        c2n = cam.camera_to_ndc.astype(np.float32).astype(np.float64)
        cam = Camera(np.eye(4), c2n, w, h, depth=depth)
    return cam


@pytest.mark.parametrize("kind", ["pinhole", "shifted", "orthographic"])
@pytest.mark.parametrize("depth", ["planar", "ray"])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("shape", [(150, 47), (300, 230), (3, 5)])
def test_crease_pixels_of_depth_are_those_of_the_cameras_points(
    kind, depth, dtype, shape
):
    # The points made row by row (in bands of rows: 150 and 300 rows cross
    # several) from the depth and the camera's rays are Camera.points' bit
    # for bit: the numpy rays of a small image, the compiled terms of one of
    # 69 000 pixels; zero depth, +inf and NaN are no depth
    from segmentation._segment_kernels import crease_pixels_of_depth

    h, w = shape
    cam = _depth_camera(kind, w, h, depth)
    rng = np.random.default_rng(5)
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    z = (4 + 0.05 * np.abs(x - w / 3) + 0.5 * np.sin(y / 7)).astype(dtype)
    holes = rng.random((h, w))
    z[holes < 0.02] = 0
    z[(holes >= 0.02) & (holes < 0.03)] = np.inf
    z[(holes >= 0.03) & (holes < 0.04)] = np.nan
    usable = rng.random((h, w)) > 0.05
    want = np.where(np.isfinite(z) & (z > 0), z, np.inf)
    with np.errstate(invalid="ignore"):
        pts = cam.points(want)
    expected = crease_pixels(pts, usable, 5.0)
    assert expected.any() or h < 10  # a 3 x 5 image has no room for one
    got = crease_pixels_of_depth(z, cam, usable, 5.0)
    np.testing.assert_array_equal(got, expected)


def test_crease_pixels_of_depth_refuse_another_cameras_shape():
    from segmentation._segment_kernels import crease_pixels_of_depth

    cam = _depth_camera("pinhole", 8, 6, "planar")
    with pytest.raises(ValueError, match="expected"):
        crease_pixels_of_depth(np.ones((6, 9)), cam, np.ones((6, 9), bool), 20.0)
