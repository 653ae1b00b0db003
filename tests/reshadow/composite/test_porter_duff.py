"""Porter–Duff operators of reshadow.composite (the thesis' figure 2.1)."""

from __future__ import annotations

import numpy as np
import pytest
from _tolerances import atol, rtol
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from reshadow import composite as C

# The figure's rows written out by hand (not from the module's table):
# out = F_A * A + F_B * B on premultiplied colour and alpha.
FIGURE_2_1 = {
    "clear": lambda aa, ab: (0.0, 0.0),
    "a": lambda aa, ab: (1.0, 0.0),
    "b": lambda aa, ab: (0.0, 1.0),
    "over": lambda aa, ab: (1.0, 1 - aa),
    "under": lambda aa, ab: (1 - ab, 1.0),
    "in": lambda aa, ab: (ab, 0.0),
    "mask": lambda aa, ab: (0.0, aa),
    "out": lambda aa, ab: (1 - ab, 0.0),
    "stencil": lambda aa, ab: (0.0, 1 - aa),
    "atop": lambda aa, ab: (ab, 1 - aa),
    "under_atop": lambda aa, ab: (1 - ab, aa),
    "xor": lambda aa, ab: (1 - ab, 1 - aa),
}

FUNCTIONS = {
    "clear": C.clear,
    "a": C.copy_a,
    "b": C.copy_b,
    "over": C.over,
    "under": C.under,
    "in": C.in_,
    "mask": C.mask,
    "out": C.out_,
    "stencil": C.stencil,
    "atop": C.atop,
    "under_atop": C.under_atop,
    "xor": C.xor,
}


def premultiplied(rng, shape=(5, 7), dtype=np.float64):
    """Random premultiplied RGBA: colour <= alpha, some alpha exactly 0 and 1."""
    alpha = rng.uniform(0, 1, shape)
    alpha.flat[::5] = 1.0
    alpha.flat[1::7] = 0.0
    rgba = np.empty((*shape, 4))
    rgba[..., :3] = rng.uniform(0, 1, (*shape, 3)) * alpha[..., None]
    rgba[..., 3] = alpha
    return rgba.astype(dtype)


def test_table_covers_the_figure():
    assert set(C.PORTER_DUFF_OPS) == set(FIGURE_2_1)
    assert len(C.PORTER_DUFF_OPS) == 12
    for alias, name in C.PORTER_DUFF_ALIASES.items():
        assert name in C.PORTER_DUFF, alias


@pytest.mark.parametrize("op", sorted(FIGURE_2_1))
def test_operator_matches_its_row(op, rng):
    a, b = premultiplied(rng), premultiplied(rng)
    fa, fb = FIGURE_2_1[op](a[..., 3:4], b[..., 3:4])
    expected = fa * a + fb * b
    got = C.porter_duff(op, a, b)
    np.testing.assert_allclose(
        got, expected, rtol=rtol(np.float64), atol=atol(np.float64)
    )
    np.testing.assert_allclose(FUNCTIONS[op](a, b), expected, rtol=rtol(np.float64))
    # the table's coefficients say the same
    (pa, qa), (pb, qb) = C.PORTER_DUFF[op]
    table = (pa + qa * b[..., 3:4]) * a + (pb + qb * a[..., 3:4]) * b
    np.testing.assert_allclose(table, expected, rtol=rtol(np.float64), atol=1e-15)


@given(
    st.sampled_from(sorted(FIGURE_2_1)),
    arrays(np.float32, (3, 4, 4), elements=st.floats(0, 1, width=32)),
    arrays(np.float32, (3, 4, 4), elements=st.floats(0, 1, width=32)),
)
@settings(max_examples=60, deadline=None)
def test_operator_matches_its_row_property(op, a, b):
    # premultiply: colour never exceeds alpha
    a[..., :3] *= a[..., 3:4]
    b[..., :3] *= b[..., 3:4]
    fa, fb = FIGURE_2_1[op](
        a[..., 3:4].astype(np.float64), b[..., 3:4].astype(np.float64)
    )
    expected = fa * a + fb * b
    got = C.porter_duff(op, a, b)
    assert got.dtype == np.float32
    np.testing.assert_allclose(
        got, expected, rtol=rtol(np.float32), atol=atol(np.float32)
    )
    # premultiplied inputs stay premultiplied, alpha stays in [0, 1]
    assert np.all(got[..., 3] <= 1 + 1e-6)
    assert np.all(got[..., :3] <= got[..., 3:4] + 1e-6)


def test_aliases(rng):
    a, b = premultiplied(rng), premultiplied(rng)
    np.testing.assert_array_equal(C.porter_duff("b_over_a", a, b), C.under(a, b))
    np.testing.assert_array_equal(C.porter_duff("b_in_a", a, b), C.mask(a, b))
    np.testing.assert_array_equal(C.porter_duff("copy", a, b), a)
    np.testing.assert_array_equal(C.porter_duff("b_out_a", a, b), C.stencil(a, b))


def test_over_known_value():
    red = np.array([[[0.5, 0.0, 0.0, 0.5]]])
    grey = np.array([[[0.2, 0.2, 0.2, 1.0]]])
    np.testing.assert_allclose(C.over(red, grey)[0, 0], [0.6, 0.1, 0.1, 1.0])
    np.testing.assert_allclose(C.under(red, grey)[0, 0], [0.2, 0.2, 0.2, 1.0])
    np.testing.assert_allclose(C.xor(red, grey)[0, 0], [0.1, 0.1, 0.1, 0.5])


def test_out_buffer_and_aliasing(rng):
    a, b = premultiplied(rng), premultiplied(rng)
    expected = C.atop(a, b)
    buf = np.empty_like(a)
    assert C.atop(a, b, out=buf) is buf
    np.testing.assert_array_equal(buf, expected)
    a2 = a.copy()
    C.atop(a2, b, out=a2)  # in place over an input
    np.testing.assert_allclose(a2, expected, rtol=rtol(np.float64))


@pytest.mark.parametrize("dtype", [np.uint16, np.float16, np.float32, np.float64])
def test_dtypes(dtype, rng):
    a, b = premultiplied(rng), premultiplied(rng)
    if dtype == np.uint16:
        scale = np.iinfo(np.uint16).max
        ai, bi = np.round(a * scale).astype(dtype), np.round(b * scale).astype(dtype)
        a, b = ai / scale, bi / scale  # the values the integers stand for
    else:
        ai, bi = a.astype(dtype), b.astype(dtype)
        a, b = ai.astype(np.float64), bi.astype(np.float64)
    got = C.over(ai, bi)
    assert got.dtype == (np.float64 if dtype == np.float64 else np.float32)
    np.testing.assert_allclose(got, C.over(a, b), rtol=1e-5, atol=1e-6)


def test_errors(rng):
    a = premultiplied(rng)
    with pytest.raises(ValueError, match="`op` must be one of"):
        C.porter_duff("plus", a, a)
    with pytest.raises(
        ValueError, match=r"`a` must be a non-empty array of shape \(M, N, 4\)"
    ):
        C.over(a[..., :3], a)
    with pytest.raises(ValueError, match="same shape"):
        C.over(a, a[:2])
    with pytest.raises(ValueError, match="`out` must be an ndarray of shape"):
        C.over(a, a, out=np.empty((1, 1, 4)))
    with pytest.raises(TypeError, match="must be numeric"):
        C.over(a.astype(bool), a)
