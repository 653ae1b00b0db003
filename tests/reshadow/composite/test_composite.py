"""Depth compositing (reshadow.composite.zcomposite and friends)."""

from __future__ import annotations

import numpy as np
import pytest
from _tolerances import atol, rtol
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from reshadow import composite as C
from reshadow._constants import MIN_DEPTH_OFFSET, TIE_ATOL, TIE_RTOL
from reshadow.composite import _sparse, api

FILTERS = C.ZFILTERS
ENGINES = ["numpy", "numba", "sparse"]

# ---------------------------------------------------------------------------
# analytic ground truth: layers and the full scene from 16 x 16 sub-samples

SS = 16


def _rays(h, w, s=SS, f=None):
    """Camera-space ray directions (z = 1, so t is planar depth) per sub-sample."""
    f = f or 1.2 * w
    k = (np.arange(s) + 0.5) / s
    y = (np.arange(h)[:, None] + k).reshape(-1)
    x = (np.arange(w)[:, None] + k).reshape(-1)
    xx, yy = np.meshgrid(x, y)
    return np.stack([(xx - w / 2) / f, -(yy - h / 2) / f, np.ones_like(xx)], -1)


def _square(d, centre, u, v, half):
    """Planar depth of a square (centre, unit edges u, v, half size) or inf."""
    centre, u, v = (np.asarray(x, float) for x in (centre, u, v))
    n = np.cross(u, v)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (centre @ n) / (d @ n)
    q = t[..., None] * d - centre
    inside = (np.abs(q @ u) <= half) & (np.abs(q @ v) <= half) & (t > 0)
    return np.where(inside, t, np.inf)


def _layer(zs, colour, s=SS):
    """Sub-sample depths -> premultiplied RGBA, minimum depth (the contract)."""
    h, w = zs.shape[0] // s, zs.shape[1] // s
    cover = np.isfinite(zs).reshape(h, s, w, s).mean((1, 3))
    rgba = np.empty((h, w, 4), np.float32)
    rgba[..., :3] = cover[..., None] * np.asarray(colour)
    rgba[..., 3] = cover
    return rgba, zs.reshape(h, s, w, s).min((1, 3)).astype(np.float32)


def _truth(za, ca, zb, cb, s=SS):
    """The scene rendered at once: the nearer surface in every sub-sample."""
    h, w = za.shape[0] // s, za.shape[1] // s
    a_front = np.isfinite(za) & (za <= zb)
    b_front = np.isfinite(zb) & ~a_front
    col = a_front[..., None] * np.r_[ca, 1.0] + b_front[..., None] * np.r_[cb, 1.0]
    return col.reshape(h, s, w, s, 4).mean((1, 3)), a_front.reshape(h, s, w, s).mean(
        (1, 3)
    )


def crossing_squares(size=40, tilt=0.3, turn=np.pi / 4):
    """Two squares crossing at an angle (the thesis' fig. 3.7), antialiased."""
    d = _rays(size, size)
    c = np.array([0.0, 0.0, 10.0])
    za = _square(d, c, [1, 0, 0], [0, np.cos(tilt), np.sin(tilt)], 3.0)
    zb = _square(d, c + [0.3, 0.2, 0], [np.cos(turn), 0, np.sin(turn)], [0, 1, 0], 2.6)
    ca, cb = (0.9, 0.1, 0.1), (0.1, 0.2, 0.9)
    (a, az), (b, bz) = _layer(za, ca), _layer(zb, cb)
    truth, beta = _truth(za, ca, zb, cb)
    return a, az, b, bz, truth, beta


def edge_masks(a, b, beta):
    """Interpenetration pixels (both opaque, crossing within one pixel) and
    silhouette pixels (partly covered in either layer)."""
    from scipy.ndimage import binary_dilation

    opaque = (a[..., 3] >= 1) & (b[..., 3] >= 1)
    mixed = opaque & (beta > 0) & (beta < 1)
    inter = opaque & binary_dilation(mixed, np.ones((3, 3), bool))
    sil = ((a[..., 3] > 0) & (a[..., 3] < 1)) | ((b[..., 3] > 0) & (b[..., 3] < 1))
    return inter, sil


def _rmse(x, truth, m):
    return float(np.sqrt(np.mean((x[m] - truth[m]) ** 2)))


@pytest.fixture(scope="module")
def squares():
    return crossing_squares()


# ---------------------------------------------------------------------------
# helpers


def opaque_layer(rng, shape=(9, 11), colour=(1.0, 0.0, 0.0), alpha=None):
    """Premultiplied RGBA of one flat colour; alpha random in (0, 1] if None."""
    a = rng.uniform(0.05, 1, shape) if alpha is None else np.full(shape, alpha)
    rgba = np.empty((*shape, 4), np.float32)
    rgba[..., :3] = a[..., None] * np.asarray(colour)
    rgba[..., 3] = a
    return rgba


def random_pair(rng, shape=(9, 11), gap=1e-3):
    """Two premultiplied layers with depths that never tie."""
    a = opaque_layer(rng, shape, (0.9, 0.2, 0.1))
    b = opaque_layer(rng, shape, (0.1, 0.3, 0.8))
    a[rng.uniform(size=shape) < 0.3, 3] = 1.0
    b[rng.uniform(size=shape) < 0.3, 3] = 1.0
    a[..., :3] = np.minimum(a[..., :3], a[..., 3:])
    b[..., :3] = np.minimum(b[..., :3], b[..., 3:])
    za = rng.uniform(1, 10, shape).astype(np.float32)
    step = rng.choice([-1, 1], shape) * rng.uniform(gap, 1, shape)
    zb = (za * (1 + step)).astype(np.float32)
    return a, za, b, zb


# ---------------------------------------------------------------------------
# OIIO's zover


def _zover_oiio(a, za, b, zb, zeroisinf=False):
    oiio = pytest.importorskip("OpenImageIO")

    def buf(rgba, z):
        h, w = z.shape
        spec = oiio.ImageSpec(w, h, 5, oiio.FLOAT)
        spec.channelnames = ("R", "G", "B", "A", "Z")
        spec.alpha_channel = 3
        spec.z_channel = 4
        ib = oiio.ImageBuf(spec)
        ib.set_pixels(oiio.ROI(0, w, 0, h, 0, 1, 0, 5), np.dstack([rgba, z[..., None]]))
        return ib

    res = oiio.ImageBufAlgo.zover(buf(a, za), buf(b, zb), zeroisinf)
    assert not res.has_error, res.geterror()
    px = res.get_pixels(oiio.FLOAT)
    return px[..., :4], px[..., 4]


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("zeroisinf", [False, True])
def test_none_equals_oiio_zover(engine, zeroisinf, rng):
    a, za, b, zb = random_pair(rng, (17, 23))
    # no depth in places, on one side at a time, and some empty pixels
    za[2, :5] = np.inf
    zb[5, 3:9] = np.inf
    a[7, :, 3] = 0
    a[7, :, :3] = 0
    if zeroisinf:
        za[10, 4:8] = 0
        zb[12, 1:3] = 0
    # a pixel where neither layer covers is where the depth rules differ
    # (documented): keep covered ones only
    assert not np.any((a[..., 3] == 0) & (b[..., 3] == 0))
    want_rgba, want_z = _zover_oiio(a, za, b, zb, zeroisinf)
    rgba, z = C.zcomposite(
        a, za, b, zb, filter="none", zeroisinf=zeroisinf, engine=engine
    )
    np.testing.assert_allclose(rgba, want_rgba, rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(z, want_z)
    # and with A and B swapped
    want_rgba, want_z = _zover_oiio(b, zb, a, za, zeroisinf)
    rgba, z = C.zcomposite(
        b, zb, a, za, filter="none", zeroisinf=zeroisinf, engine=engine
    )
    np.testing.assert_allclose(rgba, want_rgba, rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(z, want_z)


def test_none_exact_ties_like_oiio(rng):
    a = opaque_layer(rng, alpha=1.0)
    b = opaque_layer(rng, colour=(0, 0, 1), alpha=1.0)
    z = rng.uniform(1, 5, a.shape[:2]).astype(np.float32)
    want, _ = _zover_oiio(a, z, b, z)
    got, _ = C.zcomposite(a, z, b, z, filter="none")
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(got, a)  # the first image wins


# ---------------------------------------------------------------------------
# numba kernel == numpy reference


@pytest.mark.parametrize("filt", FILTERS)
@pytest.mark.parametrize(
    "options",
    [{}, {"depth_rule": "point"}, {"depth_rule": "point", "sampling": "corner"}],
)
def test_numba_matches_numpy(filt, options, squares, rng):
    a, za, b, zb, _, _ = squares
    for args in ((a, za, b, zb), random_pair(rng, (13, 17), gap=1e-7)):
        r1, z1 = C.zcomposite(*args, filter=filt, engine="numba", **options)
        r2, z2 = C.zcomposite(*args, filter=filt, engine="numpy", **options)
        np.testing.assert_allclose(r1, r2, rtol=rtol(np.float32), atol=atol(np.float32))
        np.testing.assert_array_equal(z1, z2)
        b1 = C.zcoverage(*args, filter=filt, engine="numba", **options)
        b2 = C.zcoverage(*args, filter=filt, engine="numpy", **options)
        np.testing.assert_allclose(b1, b2, rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------------------
# accuracy on the analytic scene (the default filter's promise)


def test_auto_halves_zover_error_at_interpenetrations(squares):
    a, za, b, zb, truth, beta = squares
    inter, sil = edge_masks(a, b, beta)
    assert inter.sum() > 20 and sil.sum() > 50
    ref, _ = C.zcomposite(a, za, b, zb, filter="none")
    got, _ = C.zcomposite(a, za, b, zb)
    assert _rmse(got, truth, inter) <= 0.5 * _rmse(ref, truth, inter)
    assert _rmse(got, truth, sil) <= _rmse(ref, truth, sil) * (1 + 1e-9)


@pytest.mark.parametrize("tilt,turn", [(0.5, 0.6), (-0.2, 1.0), (0.9, 0.3)])
def test_auto_halves_zover_error_other_angles(tilt, turn):
    a, za, b, zb, truth, beta = crossing_squares(32, tilt, turn)
    inter, sil = edge_masks(a, b, beta)
    assert inter.sum() > 10
    ref, _ = C.zcomposite(a, za, b, zb, filter="none")
    got, _ = C.zcomposite(a, za, b, zb)
    assert _rmse(got, truth, inter) <= 0.5 * _rmse(ref, truth, inter)
    assert _rmse(got, truth, sil) <= _rmse(ref, truth, sil) * (1 + 1e-9)


def test_auto_beta_close_to_true_coverage(squares):
    a, za, b, zb, truth, beta = squares
    inter, _ = edge_masks(a, b, beta)
    est = C.zcoverage(a, za, b, zb)
    # flat surfaces: the linearised crossing is nearly exact
    assert np.abs(est - beta)[inter].max() < 0.1


def test_min_depth_correction_matters(squares):
    # reading the minima as centre depths shifts the crossing
    a, za, b, zb, truth, beta = squares
    inter, _ = edge_masks(a, b, beta)
    good = C.zcoverage(a, za, b, zb, depth_rule="min")
    bad = C.zcoverage(a, za, b, zb, depth_rule="point")
    assert np.abs(good - beta)[inter].mean() < 0.5 * np.abs(bad - beta)[inter].mean()


def test_supersample_hint(squares):
    # the layers hold minima over a 16 x 16 grid: 15/32 pixel from the centre
    a, za, b, zb, truth, beta = squares
    inter, _ = edge_masks(a, b, beta)
    told = C.zcoverage(a, za, b, zb, supersample=SS)
    plain = C.zcoverage(a, za, b, zb)
    assert np.abs(told - beta)[inter].mean() < np.abs(plain - beta)[inter].mean()
    one = C.zcoverage(a, za, b, zb, supersample=1)
    np.testing.assert_array_equal(one, C.zcoverage(a, za, b, zb, depth_rule="point"))
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="`supersample` must be an integer >= 1"):
            C.zcoverage(a, za, b, zb, supersample=bad)


def test_auto_known_crossing():
    # zA - zB = x (per pixel column, centre-sampled point depths): the crossing
    # runs through the middle column's centre: half of it is A's
    w = 5
    x = np.arange(w, dtype=float) - 2
    za = np.tile(10 + 0.5 * x, (4, 1))
    zb = np.tile(10 - 0.5 * x, (4, 1))
    a = np.zeros((4, w, 4))
    a[..., 0] = a[..., 3] = 1
    b = np.zeros((4, w, 4))
    b[..., 2] = b[..., 3] = 1
    beta = C.zcoverage(a, za, b, zb, depth_rule="point")
    np.testing.assert_allclose(beta[:, 2], 0.5)
    np.testing.assert_array_equal(beta[:, :2], 1)
    np.testing.assert_array_equal(beta[:, 3:], 0)
    rgba, z = C.zcomposite(a, za, b, zb, depth_rule="point")
    np.testing.assert_allclose(rgba[:, 2], [[0.5, 0, 0.5, 1]] * 4)
    np.testing.assert_allclose(z[:, 2], 10)
    # shifted by a quarter pixel: a quarter / three quarters
    beta = C.zcoverage(a, za + 0.25, b, zb, depth_rule="point")
    np.testing.assert_allclose(beta[:, 2], 0.25)
    # with corner sampling the footprint is half a pixel further on
    # (f = x - 0.25: a quarter of [0, 1], three quarters of [-1/2, 1/2])
    beta = C.zcoverage(a, za - 0.25, b, zb, depth_rule="point", sampling="corner")
    np.testing.assert_allclose(beta[:, 2], 0.25)
    beta = C.zcoverage(a, za - 0.25, b, zb, depth_rule="point")
    np.testing.assert_allclose(beta[:, 2], 0.75)


def test_corner_and_center_known_values():
    za = np.full((3, 3), 5.0)
    zb = np.full((3, 3), 6.0)
    zb[1, 1] = 4.0  # B nearer at the middle sample only
    a = np.ones((3, 3, 4))
    b = np.ones((3, 3, 4))
    center = C.zcoverage(a, za, b, zb, filter="center")
    np.testing.assert_allclose(center, 8 / 9)
    corner = C.zcoverage(a, za, b, zb, filter="corner")
    # pixels whose corners (own, right, below, diagonal) include (1, 1)
    np.testing.assert_allclose(corner, [[0.75, 0.75, 1], [0.75, 0.75, 1], [1, 1, 1]])
    none = C.zcoverage(a, za, b, zb, filter="none")
    assert none[1, 1] == 0 and none.sum() == 8


# ---------------------------------------------------------------------------
# properties

_depths = st.floats(width=32, allow_nan=True, allow_infinity=True).map(abs)


@st.composite
def layers(draw, shape=(4, 5)):
    """A premultiplied layer and a depth with NaN, inf, 0, subnormals, huge."""
    rgba = draw(arrays(np.float32, (*shape, 4), elements=st.floats(0, 1, width=32)))
    rgba[..., :3] *= rgba[..., 3:4]
    z = draw(arrays(np.float32, shape, elements=_depths))
    return rgba, z


@given(layers(), layers(), st.sampled_from(FILTERS), st.booleans())
@settings(max_examples=80, deadline=None)
def test_output_finite_and_alpha_bounded(la, lb, filt, zeroisinf):
    (a, za), (b, zb) = la, lb
    rgba, z = C.zcomposite(a, za, b, zb, filter=filt, zeroisinf=zeroisinf)
    assert np.all(np.isfinite(rgba))
    assert np.all(rgba[..., 3] <= 1 + 1e-6) and np.all(rgba >= 0)
    assert not np.any(np.isnan(z))
    beta = C.zcoverage(a, za, b, zb, filter=filt, zeroisinf=zeroisinf)
    assert np.all((beta >= 0) & (beta <= 1))


@given(layers(), layers(), st.sampled_from(FILTERS))
@settings(max_examples=60, deadline=None)
def test_numba_matches_numpy_property(la, lb, filt):
    (a, za), (b, zb) = la, lb
    r1, z1 = C.zcomposite(a, za, b, zb, filter=filt, engine="numba")
    r2, z2 = C.zcomposite(a, za, b, zb, filter=filt, engine="numpy")
    np.testing.assert_allclose(r1, r2, rtol=rtol(np.float32), atol=atol(np.float32))
    np.testing.assert_array_equal(z1, z2)


@given(
    st.integers(0, 2**32 - 1),
    st.sampled_from(FILTERS),
    st.sampled_from(["min", "point"]),
)
@settings(max_examples=60, deadline=None)
def test_order_independent_without_ties(seed, filt, depth_rule):
    a, za, b, zb = random_pair(np.random.RandomState(seed))
    r1, z1 = C.zcomposite(a, za, b, zb, filter=filt, depth_rule=depth_rule)
    r2, z2 = C.zcomposite(b, zb, a, za, filter=filt, depth_rule=depth_rule)
    np.testing.assert_allclose(r1, r2, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(z1, z2)


@given(layers(), st.sampled_from(FILTERS), st.booleans())
@settings(max_examples=60, deadline=None)
def test_empty_image_is_identity(la, filt, zeroisinf):
    a, za = la
    assume(not zeroisinf or np.all(za != 0))
    empty = np.zeros_like(a)
    none = np.full(za.shape, np.inf, np.float32)
    want_z = np.where(np.isnan(za), np.inf, za)
    for args in ((a, za, empty, none), (empty, none, a, za)):
        rgba, z = C.zcomposite(*args, filter=filt, zeroisinf=zeroisinf)
        np.testing.assert_array_equal(rgba, a)
        if zeroisinf:
            np.testing.assert_array_equal(z, np.where(np.isinf(want_z), 0, want_z))
        else:
            np.testing.assert_array_equal(z, want_z)


def test_order_independent_on_scene(squares):
    a, za, b, zb, _, _ = squares
    for filt in FILTERS:
        r1, _ = C.zcomposite(a, za, b, zb, filter=filt)
        r2, _ = C.zcomposite(b, zb, a, za, filter=filt)
        np.testing.assert_allclose(r1, r2, rtol=1e-6, atol=1e-6, err_msg=filt)


# ---------------------------------------------------------------------------
# ties, no depth, bad depth


@pytest.mark.parametrize("filt", FILTERS)
def test_ties_first_image_wins(filt, rng):
    a = opaque_layer(rng, alpha=1.0)
    b = opaque_layer(rng, colour=(0, 0, 1), alpha=1.0)
    z = rng.uniform(1, 5, a.shape[:2]).astype(np.float32)
    # equal within the relative tolerance, either way round
    zb = z * (1 + 0.5 * TIE_RTOL * rng.choice([-1, 1], z.shape))
    for zz in (z, zb):
        rgba, _ = C.zcomposite(a, z, b, zz, filter=filt)
        np.testing.assert_array_equal(rgba, a)
        rgba, _ = C.zcomposite(b, zz, a, z, filter=filt)
        np.testing.assert_array_equal(rgba, b)


def test_tie_tolerances():
    a = np.ones((1, 1, 4))
    b = np.zeros((1, 1, 4))
    b[..., 2:] = 1
    # absolute part near zero depth
    assert C.zcoverage(a, [[1e-10]], b, [[0.0]], filter="none")[0, 0] == 1
    assert C.zcoverage(a, [[1e-8]], b, [[0.0]], filter="none")[0, 0] == 0
    assert TIE_ATOL < 1e-8
    # a user epsilon (absolute, no relative part)
    assert C.zcoverage(a, [[5.01]], b, [[5.0]], filter="none", epsilon=0.02)[0, 0] == 1
    assert C.zcoverage(a, [[5.03]], b, [[5.0]], filter="none", epsilon=0.02)[0, 0] == 0
    assert (
        C.zcoverage(a, [[5.0 + 1e-6]], b, [[5.0]], filter="none", epsilon=0)[0, 0] == 0
    )
    with pytest.raises(ValueError, match="`epsilon` must be finite and >= 0"):
        C.zcomposite(a, [[1.0]], b, [[1.0]], epsilon=-1)


@pytest.mark.parametrize("filt", FILTERS)
def test_image_with_itself(filt, squares):
    a, za, _, _, _, _ = squares
    rgba, z = C.zcomposite(a, za, a, za, filter=filt)
    # A wins every tie: A over A, no blend of "two" layers
    np.testing.assert_allclose(rgba, C.over(a, a), rtol=rtol(np.float32))
    np.testing.assert_array_equal(z, za)
    # an opaque-or-empty image comes back as itself
    solid = a.copy()
    solid[solid[..., 3] > 0] = [0.9, 0.1, 0.1, 1.0]
    rgba, _ = C.zcomposite(solid, za, solid, za, filter=filt)
    np.testing.assert_array_equal(rgba, solid)


@pytest.mark.parametrize("filt", FILTERS)
@pytest.mark.parametrize("engine", ENGINES)
def test_nan_is_no_depth_on_either_side(filt, engine, rng):
    a, za, b, zb = random_pair(rng)
    za_nan, zb_nan = za.copy(), zb.copy()
    za_nan[1, 2:6] = np.nan
    zb_nan[3, 1:4] = np.nan
    za_nan[5, 5] = zb_nan[5, 5] = np.nan
    za_inf = np.where(np.isnan(za_nan), np.inf, za_nan)
    zb_inf = np.where(np.isnan(zb_nan), np.inf, zb_nan)
    kw = dict(filter=filt, engine=engine)
    want = C.zcomposite(a, za_inf, b, zb_inf, **kw)
    for za_, zb_ in ((za_nan, zb), (za, zb_nan), (za_nan, zb_nan)):
        za_i = np.where(np.isnan(za_), np.inf, za_)
        zb_i = np.where(np.isnan(zb_), np.inf, zb_)
        r1, z1 = C.zcomposite(a, za_, b, zb_, **kw)
        r2, z2 = C.zcomposite(a, za_i, b, zb_i, **kw)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(z1, z2)
        assert not np.any(np.isnan(z1))
        # swapped: same picture, but where neither has depth (a tie: A wins)
        r3, _ = C.zcomposite(b, zb_, a, za_, **kw)
        keep = ~(np.isinf(za_i) & np.isinf(zb_i))
        np.testing.assert_allclose(r1[keep], r3[keep], rtol=1e-6, atol=1e-6)
    assert want[0].shape == a.shape


@pytest.mark.parametrize("engine", ENGINES)
def test_negative_depth_raises_with_count(engine, rng):
    a, za, b, zb = random_pair(rng)
    za[0, :3] = -1.0
    with pytest.raises(ValueError, match=r"`a_z` has 3 pixel\(s\) with negative depth"):
        C.zcomposite(a, za, b, zb, engine=engine)
    za[0, :3] = 1.0
    zb[2, 2] = -np.inf
    with pytest.raises(ValueError, match=r"`b_z` has 1 pixel\(s\) with negative depth"):
        C.zcomposite(a, za, b, zb, engine=engine)
    zb[2, 2] = -0.0  # zero is a depth
    C.zcomposite(a, za, b, zb, engine=engine)


# ---------------------------------------------------------------------------
# dtypes, out buffers, validation


@pytest.mark.parametrize("dtype", [np.uint16, np.float16, np.float32, np.float64])
@pytest.mark.parametrize("filt", FILTERS)
def test_dtypes(dtype, filt, squares):
    a, za, b, zb, _, _ = squares
    if dtype == np.uint16:
        scale = np.iinfo(np.uint16).max
        ai, bi = (np.round(x * scale).astype(dtype) for x in (a, b))
        af, bf = ai / scale, bi / scale
        zai, zbi = (
            np.where(np.isinf(z), 65535, np.round(z * 1000)).astype(dtype)
            for z in (za, zb)
        )
        zaf, zbf = zai.astype(np.float64), zbi.astype(np.float64)
    else:
        ai, bi, zai, zbi = (x.astype(dtype) for x in (a, b, za, zb))
        af, bf, zaf, zbf = (x.astype(np.float64) for x in (ai, bi, zai, zbi))
    rgba, z = C.zcomposite(ai, zai, bi, zbi, filter=filt)
    want = np.float64 if dtype == np.float64 else np.float32
    assert rgba.dtype == want and z.dtype == want
    ref, refz = C.zcomposite(af, zaf, bf, zbf, filter=filt)
    np.testing.assert_allclose(rgba, ref, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(z, refz, rtol=1e-6)


@pytest.mark.parametrize("filt", FILTERS)
def test_out_buffers(filt, squares):
    a, za, b, zb, _, _ = squares
    want_rgba, want_z = C.zcomposite(a, za, b, zb, filter=filt)
    buf = (np.empty_like(a), np.empty_like(za))
    rgba, z = C.zcomposite(a, za, b, zb, filter=filt, out=buf)
    assert rgba is buf[0] and z is buf[1]
    np.testing.assert_array_equal(rgba, want_rgba)
    np.testing.assert_array_equal(z, want_z)
    # writing over an input (the neighbour filters read before they write)
    a2, za2 = a.copy(), za.copy()
    C.zcomposite(a2, za2, b, zb, filter=filt, out=(a2, za2))
    np.testing.assert_array_equal(a2, want_rgba)
    np.testing.assert_array_equal(za2, want_z)
    with pytest.raises(ValueError, match=r"`out\[0\]` must be an ndarray of shape"):
        C.zcomposite(a, za, b, zb, filter=filt, out=(np.empty((2, 2, 4)), None))
    with pytest.raises(ValueError, match=r"`out\[1\]` must be an ndarray"):
        C.zcomposite(a, za, b, zb, filter=filt, out=(None, za.astype(np.float64)))


def test_validation(rng):
    a, za, b, zb = random_pair(rng)
    with pytest.raises(ValueError, match="`filter` must be one of 'auto', 'none'"):
        C.zcomposite(a, za, b, zb, filter="gaussian")
    with pytest.raises(ValueError, match="`sampling` must be one of"):
        C.zcomposite(a, za, b, zb, sampling="edge")
    with pytest.raises(ValueError, match="`depth_rule` must be one of"):
        C.zcomposite(a, za, b, zb, depth_rule="mean")
    with pytest.raises(
        ValueError, match=r"`a_z` has shape \(9, 10\), expected \(9, 11\)"
    ):
        C.zcomposite(a, za[:, :10], b, zb)
    with pytest.raises(ValueError, match=r"`b_z` must be a non-empty 2-D array"):
        C.zcomposite(a, za, b, zb[None])
    with pytest.raises(
        ValueError, match="`a_rgba` and `b_rgba` must have the same shape"
    ):
        C.zcomposite(a, za, b[:3], zb)
    with pytest.raises(ValueError, match=r"`a_rgba` must be a non-empty array"):
        C.zcomposite(a[..., :3], za, b, zb)
    with pytest.raises(TypeError, match="must be numeric"):
        C.zcomposite(a, za.astype(str), b, zb)


# ---------------------------------------------------------------------------
# more than two layers


def test_many_folds_in_order(rng):
    a, za, b, zb = random_pair(rng)
    c = opaque_layer(rng, colour=(0.2, 0.9, 0.2))
    zc = rng.uniform(1, 12, za.shape).astype(np.float32)
    want = C.zcomposite(*C.zcomposite(a, za, b, zb), c, zc)
    got = C.zcomposite_many([(a, za), (b, zb), (c, zc)])
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    # ties go to the earliest layer
    solid = [opaque_layer(rng, colour=col, alpha=1.0) for col in np.eye(3)]
    rgba, _ = C.zcomposite_many([(s, za) for s in solid], filter="none")
    np.testing.assert_array_equal(rgba, solid[0])
    rgba, _ = C.zcomposite_many([(s, za) for s in solid[::-1]], filter="none")
    np.testing.assert_array_equal(rgba, solid[2])


def test_many_objects_single_and_empty(rng):
    class Layer:
        def __init__(self, rgba, z):
            self.rgba, self.z = rgba, z

    a, za, b, zb = random_pair(rng)
    got = C.zcomposite_many([Layer(a, za), Layer(b, zb)], filter="center")
    want = C.zcomposite(a, za, b, zb, filter="center")
    np.testing.assert_array_equal(got[0], want[0])
    rgba, z = C.zcomposite_many([(a, za)])
    np.testing.assert_array_equal(rgba, a)
    np.testing.assert_array_equal(z, za)
    with pytest.raises(ValueError, match="`layers` must hold at least one"):
        C.zcomposite_many([])


def test_import_is_light():
    import subprocess
    import sys

    code = "import sys, reshadow.composite; print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "False", out.stderr


# ---------------------------------------------------------------------------
# reference image (OIIO layout: tests/ref/<test-name>/)


def assert_images_close(
    actual, ref_path, failthresh=0.004, failpercent=0.02, hardfail=0.012
):
    """OIIO-style image comparison: few pixels over `failthresh`, none over
    `hardfail` (ImageBufAlgo.compare's nfail and maxerror)."""
    oiio = pytest.importorskip("OpenImageIO")
    ref = oiio.ImageBuf(str(ref_path))
    assert not ref.has_error, ref.geterror()
    h, w, nc = actual.shape
    spec = oiio.ImageSpec(w, h, nc, oiio.FLOAT)
    buf = oiio.ImageBuf(spec)
    buf.set_pixels(
        oiio.ROI(0, w, 0, h, 0, 1, 0, nc), np.ascontiguousarray(actual, np.float32)
    )
    cmp = oiio.ImageBufAlgo.compare(buf, ref, failthresh, failthresh)
    assert cmp.maxerror <= hardfail, (
        f"max error {cmp.maxerror} at {cmp.maxx},{cmp.maxy}"
    )
    assert cmp.nfail <= failpercent / 100 * w * h, (
        f"{cmp.nfail} pixels over {failthresh}"
    )


def test_auto_reference_image(ref_dir, squares):
    a, za, b, zb, _, _ = squares
    rgba, z = C.zcomposite(a, za, b, zb)
    out = np.dstack([rgba, np.where(np.isinf(z), 0, z)[..., None] / 20])
    assert_images_close(out, ref_dir / "squares_auto.exr")


# ---------------------------------------------------------------------------
# the sparse engine: the numba kernel's numbers, without numba


def _bits(x):
    """The array's bit patterns (NaN payloads and signed zeros included)."""
    x = np.ascontiguousarray(x)
    return x.view({4: np.uint32, 8: np.uint64}[x.dtype.itemsize])


def assert_bit_identical(one, two):
    for x, y in zip(one, two, strict=True):
        assert x.dtype == y.dtype and x.shape == y.shape
        np.testing.assert_array_equal(_bits(x), _bits(y))


def rough_layer(rng, shape, kind):
    """A layer with NaN, inf and 0 depths, ties, odd alphas (NaN, >1, <0)."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    if kind == "plane":
        z = 5 + rng.uniform(-1, 1) * xx * rng.choice([1e-3, 0.1, 1, 10])
        z = np.abs(z + rng.uniform(-1, 1) * yy * rng.choice([1e-3, 0.1, 1]))
    elif kind == "steps":
        z = np.round(rng.uniform(1, 4, shape) * 2) / 2  # many exact ties
    else:
        z = rng.uniform(0, 10, shape)
    z = z.astype(np.float32)
    m = rng.uniform(size=shape)
    z[m < 0.1] = np.inf
    z[(m > 0.1) & (m < 0.13)] = np.nan
    z[(m > 0.13) & (m < 0.16)] = 0
    rgba = rng.uniform(0, 1, (h, w, 4)).astype(np.float32)
    odd = rng.choice(
        np.array([0, 1, 0.5, 1 - 2**-11, 1.5, -0.2, np.nan], np.float32),
        size=shape,
        p=[0.2, 0.4, 0.1, 0.1, 0.05, 0.05, 0.1],
    )
    rgba[..., 3] = np.where(rng.uniform(size=shape) < 0.3, rgba[..., 3], odd)
    rgba[..., :3] *= np.nan_to_num(rgba[..., 3:4], nan=1)
    return rgba, z


SPARSE_OPTIONS = [
    {},
    {"filter": "none"},
    {"zeroisinf": True},
    {"depth_rule": "point"},
    {"depth_rule": "point", "sampling": "corner"},
    {"supersample": 3},
    {"epsilon": 0.01},
    {"epsilon": 0.0, "filter": "none"},
]


@pytest.mark.parametrize("options", SPARSE_OPTIONS)
def test_sparse_equals_numba_bit_for_bit(options, squares, rng):
    a, za, b, zb, _, _ = squares
    cases = [(a, za, b, zb), random_pair(rng, (13, 17), gap=1e-7)]
    rng = np.random.default_rng(7)
    for kind in ("plane", "steps", "noise"):
        shape = tuple(rng.integers(20, 70, 2))
        cases.append((*rough_layer(rng, shape, kind), *rough_layer(rng, shape, kind)))
    for args in cases:
        want = C.zcomposite(*args, engine="numba", **options)
        assert_bit_identical(C.zcomposite(*args, engine="sparse", **options), want)
        beta = C.zcoverage(*args, engine="sparse", **options)
        assert_bit_identical([beta], [C.zcoverage(*args, engine="numba", **options)])


@given(
    layers((9, 11)), layers((9, 11)), st.sampled_from(["auto", "none"]),
    st.booleans(), st.sampled_from([None, 1, 4]),
)  # fmt: skip
@settings(max_examples=80, deadline=None)
def test_sparse_equals_numba_property(la, lb, filt, zeroisinf, supersample):
    (a, za), (b, zb) = la, lb
    kw = dict(filter=filt, zeroisinf=zeroisinf, supersample=supersample)
    assert_bit_identical(
        C.zcomposite(a, za, b, zb, engine="sparse", **kw),
        C.zcomposite(a, za, b, zb, engine="numba", **kw),
    )


def test_sparse_views_float64_and_aliased_out():
    rng = np.random.default_rng(8)
    a, za = rough_layer(rng, (37, 53), "plane")
    b, zb = rough_layer(rng, (37, 53), "plane")
    big = np.dstack([b, zb[..., None]])  # views into interleaved pixels
    for args in (
        (a.astype(np.float64), za.astype(np.float64), b, zb),
        (a, za, big[..., :4], big[..., 4]),
    ):
        assert_bit_identical(
            C.zcomposite(*args, engine="sparse"), C.zcomposite(*args, engine="numba")
        )
    want = C.zcomposite(a, za, b, zb, engine="numba")
    a2, za2 = a.copy(), za.copy()
    got = C.zcomposite(a2, za2, b, zb, engine="sparse", out=(a2, za2))
    assert got[0] is a2 and got[1] is za2
    assert_bit_identical(got, want)


def test_sparse_culls_most_pixels():
    # two planes crossing along a line: only pixels near the line are refined
    yy, xx = np.mgrid[0:96, 0:128].astype(np.float32)
    a = np.ones((96, 128, 4), np.float32)
    b = np.ones((96, 128, 4), np.float32)
    za = 5 + 0.01 * xx
    zb = 5.64 - 0.004 * yy + 0 * xx
    from reshadow._instrument import counting

    with counting() as c:
        C.zcomposite(a, za, b, zb, engine="sparse")
    assert 0 < c["composite_exact_pixels"] < 0.15 * za.size


def test_sparse_negative_depth_message(rng):
    a, za, b, zb = random_pair(rng)
    za[0, 0] = -1
    with pytest.raises(ValueError, match="`a_z` has 1 pixel"):
        C.zcomposite(a, za, b, zb, engine="sparse")


def _zover_plus_fixes(a, za, b, zb, **kw):
    rgba, z = _zover_oiio(a, za, b, zb)
    idx, fix_rgba, fix_z = C.zover_fixes(
        a[..., 3], za, b[..., 3], zb,
        lambda i: (a.reshape(-1, 4)[i], b.reshape(-1, 4)[i]), **kw,
    )  # fmt: skip
    rgba = rgba.reshape(-1, 4).copy()
    z = z.reshape(-1).copy()
    rgba[idx], z[idx] = fix_rgba, fix_z
    return rgba.reshape(a.shape), z.reshape(za.shape)


@pytest.mark.parametrize("options", [o for o in SPARSE_OPTIONS if "zeroisinf" not in o])
def test_zover_fixes_make_zover_the_kernel(options, squares):
    a, za, b, zb, _, _ = squares
    cases = [(a, za, b, zb)]
    rng = np.random.default_rng(9)
    for kind in ("plane", "steps", "noise"):
        shape = tuple(rng.integers(20, 70, 2))
        cases.append((*rough_layer(rng, shape, kind), *rough_layer(rng, shape, kind)))
    for args in cases:
        want = C.zcomposite(*args, engine="numba", **options)
        assert_bit_identical(_zover_plus_fixes(*args, **options), want)


@pytest.mark.parametrize("opaque", ["a", "b", "both"])
@pytest.mark.parametrize("options", [{}, {"filter": "none"}])
def test_opaque_layers_skip_the_alpha_tests_bit_for_bit(opaque, options):
    # a layer with alpha >= 1 everywhere takes the candidate search's short
    # cut (no alpha tiles); NaN, inf and tied depths still count
    rng = np.random.default_rng(10)
    for kind in ("plane", "steps", "noise"):
        shape = tuple(rng.integers(20, 70, 2))
        (a, za), (b, zb) = rough_layer(rng, shape, kind), rough_layer(rng, shape, kind)
        for key, rgba in (("a", a), ("b", b)):
            if opaque in (key, "both"):
                rgba[..., 3] = rng.choice(np.array([1, 1.5], np.float32), shape)
        want = C.zcomposite(a, za, b, zb, engine="numba", **options)
        assert_bit_identical(
            C.zcomposite(a, za, b, zb, engine="sparse", **options), want
        )
        assert_bit_identical(_zover_plus_fixes(a, za, b, zb, **options), want)


def test_zover_fixes_validation(rng):
    a, za, b, zb = random_pair(rng)
    get = lambda i: (a.reshape(-1, 4)[i], b.reshape(-1, 4)[i])  # noqa: E731
    with pytest.raises(ValueError, match="'auto' or 'none'"):
        C.zover_fixes(a[..., 3], za, b[..., 3], zb, get, filter="center")
    with pytest.raises(ValueError, match="`b_z` must be a non-empty 2-D array"):
        C.zover_fixes(a[..., 3], za, b[..., 3], zb[:3], get)
    za[1, 1] = -2
    with pytest.raises(ValueError, match="`a_z` has 1 pixel"):
        C.zover_fixes(a[..., 3], za, b[..., 3], zb, get)


def test_auto_engine_rule(monkeypatch):
    import sys

    monkeypatch.setattr(api, "_state", {"uncompiled_pixels": 0})
    monkeypatch.delitem(sys.modules, "reshadow.composite._kernels", raising=False)
    assert api._auto_engine(3, 1000) == "sparse"
    assert api._auto_engine(0, 1000) == "sparse"
    assert api._auto_engine(2, 1000) == "numba"  # no sparse form of 'center'
    # once the pixels composited without numba would pay its start-up
    assert api._auto_engine(3, C.AUTO_SPARSE_PIXELS + 1) == "numba"
    api._state["uncompiled_pixels"] = C.AUTO_SPARSE_PIXELS
    assert api._auto_engine(3, 1) == "numba"
    monkeypatch.setitem(sys.modules, "reshadow.composite._kernels", object())
    api._state["uncompiled_pixels"] = 0
    assert api._auto_engine(3, 1) == "numba"  # compiled already


def test_auto_does_not_import_numba_for_one_frame():
    import subprocess
    import sys

    code = (
        "import sys, numpy as np; from reshadow.composite import zcomposite\n"
        "a = np.ones((64, 80, 4), np.float32); z = np.full((64, 80), 2.0)\n"
        "zcomposite(a, z, a, z + 1); print('numba' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "False", out.stderr


def _kernel_refines(za, zb, margin, rtol=TIE_RTOL, atol=TIE_ATOL):
    """Pixels the 'auto' kernel refines (its `near` test), by brute force:
    opaque layers, neighbours clamped at the border, in float64."""
    a = za.astype(np.float64)
    b = zb.astype(np.float64)

    def s(z):
        p = np.pad(z, 1, mode="edge")
        c = p[1:-1, 1:-1]
        return (
            np.abs(p[1:-1, 2:] - c) + np.abs(c - p[1:-1, :-2])
            + np.abs(p[2:, 1:-1] - c) + np.abs(c - p[:-2, 1:-1])
        )  # fmt: skip

    tol = np.maximum(atol, rtol * np.maximum(a, b))
    near = ~(np.abs(a - b) > tol + margin * (s(a) + s(b)))
    return near & np.isfinite(a) & np.isfinite(b)


@pytest.mark.parametrize("seed", range(4))
def test_candidates_keep_every_pixel_the_kernel_refines_at_steps_on_tile_edges(seed):
    # a depth step between two tiles that are flat each lies in neither
    # tile's range: the culling must still keep the pixels beside it, whose
    # neighbour difference across the edge makes the kernel refine them
    rng = np.random.default_rng(seed)
    h, w = 40, 48
    t = _sparse._TILE
    zb = np.full((h, w), 5.5, np.float32)
    zb[: t * int(rng.integers(1, 4))] = 4.0  # a step on a tile row edge
    zb[:, : t * int(rng.integers(1, 5))] += 0.7  # and one on a tile column edge
    yy, xx = np.mgrid[0:h, 0:w]
    za = (6.4 + 0.001 * rng.standard_normal() * xx + 0.0005 * yy).astype(np.float32)
    one = np.ones((h, w), np.float32)
    margin = MIN_DEPTH_OFFSET + 0.5
    idx, _ = _sparse._candidates(one, za, one, zb, 3, TIE_RTOL, TIE_ATOL, margin, False)
    kept = np.zeros(h * w, bool)
    kept[idx] = True
    want = _kernel_refines(za, zb, margin).ravel()
    assert want.any()
    assert not (want & ~kept).any(), np.flatnonzero(want & ~kept)[:10]


@pytest.mark.parametrize("shape", [(1, 1), (5, 17), (16, 8), (3, 1), (9, 23)])
@pytest.mark.parametrize("axis", [0, 1])
def test_block_max_is_reduceat(shape, axis):
    x = np.random.default_rng(sum(shape)).random(shape).astype(np.float32)
    x[0, -1] = np.nan  # propagates
    want = np.maximum.reduceat(x, np.arange(0, shape[axis], _sparse._TILE), axis=axis)
    np.testing.assert_array_equal(_sparse._block_max(x, _sparse._TILE, axis), want)


@pytest.mark.parametrize("zeroisinf", [False, True])
def test_compiled_point_blend_is_the_numpy_one_bit_for_bit(zeroisinf):
    # The sparse engine's point-test pass in C: the same float32 values as
    # its numpy form, for alphas out of 0 .. 1, NaN, -0, infinities, ties
    from reshadow.composite._native_kernels import blend
    from reshadow.composite._sparse import _point_blend

    rng = np.random.default_rng(7)
    h, w = 37, 53
    special = np.array([np.nan, np.inf, -np.inf, -0.0, 0.0, 1.0, -0.5, 1.5, 3e38],
                       np.float32)  # fmt: skip

    def layer():
        x = rng.uniform(-0.2, 1.2, (h, w, 4)).astype(np.float32)
        pick = rng.random((h, w, 4)) < 0.15
        x[pick] = rng.choice(special, pick.sum())
        return x

    def depth():
        z = rng.uniform(1, 3, (h, w)).astype(np.float32)
        pick = rng.random((h, w)) < 0.2
        z[pick] = rng.choice(np.array([np.nan, np.inf, 0.0, 2.0], np.float32),
                             pick.sum())  # fmt: skip
        return z

    A, B, za, zb = layer(), layer(), depth(), depth()
    zb[::3, ::4] = za[::3, ::4]  # ties
    f32 = np.dtype(np.float32)
    ref = np.empty_like(A), np.empty_like(za)
    with np.errstate(over="ignore"):  # 3e38 + 3e38: inf in both
        _point_blend(A, za, B, zb, zeroisinf, *ref, False, f32, f32)
    got = np.empty_like(A), np.empty_like(za)
    blend(A, za, B, zb, zeroisinf, *got)
    for x, y in zip(got, ref, strict=True):
        assert np.array_equal(x.view(np.uint32), y.view(np.uint32))
