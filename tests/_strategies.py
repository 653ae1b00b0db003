"""Hypothesis strategies shared by the property tests.

Array elements for a float32 array must be values float32 holds exactly:
newer hypothesis rejects a Python float such as ``1e-30`` that rounds when
cast. The sentinels are therefore float32 scalars from the start.
"""

import numpy as np
from hypothesis import strategies as st


def float32_values(*values) -> st.SearchStrategy:
    """Sample from `values`, each rounded to float32 once, here."""
    return st.sampled_from(list(np.float32(values)))


# Depths that stress every rule: no depth (NaN), empty (inf), zero, a tiny
# positive, a subnormal and a value near float32's largest.
HARD_DEPTHS = float32_values(np.inf, np.nan, 0.0, 1e-30, 1e-40, 3e38)


def depths_with_sentinels(max_value: float) -> st.SearchStrategy:
    """Finite float32 depths in [0, `max_value`] mixed with `HARD_DEPTHS`."""
    return st.one_of(
        st.floats(0.0, max_value, width=32, allow_subnormal=True), HARD_DEPTHS
    )
