"""The contract's quantized depth: within half a step."""

import numpy as np
import pytest

from reshadow.io import (
    dequantize_depth,
    quantize_depth,
)


@pytest.mark.parametrize("nbytes", [1, 2, 3, 4])
def test_quantize_error_at_most_one_step(nbytes, rng):
    z = rng.uniform(1.0, 50.0, (20, 20))
    z[3, 3] = np.nan
    z[4, 4] = np.inf
    v, lo, hi = quantize_depth(z, nbytes)
    assert v[3, 3] == v[4, 4] == 2 ** (8 * nbytes) - 1
    back = dequantize_depth(v, nbytes, lo, hi)
    step = (hi - lo) / (2 ** (8 * nbytes) - 2)
    ok = np.isfinite(z)
    # Half a step from rounding; float32 output adds ~1 ULP of 50
    assert np.abs(back[ok] - z[ok]).max() <= 0.5 * step + 50 * 2**-23
    assert np.isinf(back[~ok]).all()
